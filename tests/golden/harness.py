"""How this version of the code runs a case of tests/golden/presets.py that tunes CHOLMOD: the
part of the bitwise test that follows the code's interfaces (the digests do not change with it)."""

from __future__ import annotations

import contextlib


@contextlib.contextmanager
def cholmod_options(options: dict):
    """CHOLMOD with ``options``: the Simulator's solver factory, wrapped for the block."""
    from warp_paper.simulation import simulator
    from warp_paper.solvers import CholmodSolver

    made = simulator.make_solver

    def make(name, device, **kwargs):
        return CholmodSolver(device, **options) if name == "cholmod" else made(name, device, **kwargs)

    simulator.make_solver = make
    try:
        yield
    finally:
        simulator.make_solver = made
