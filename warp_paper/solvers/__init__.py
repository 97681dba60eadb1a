"""Linear solvers for the reduced stiffness system K_ff u_f = b (docs/method.md section 13), one
module each behind one interface (:mod:`.base`: a :class:`LinearSystem` in, a
:class:`SolveResult` out), and the registry that makes one by name.

cholmod: CHOLMOD's sparse Cholesky through cholespy (CPU default), its factor kept and corrected
after rebuilds. scipy (``spsolve``): scipy.sparse.linalg.spsolve (a reference and a peer).
warp-cg: Warp's Jacobi-preconditioned CG on the device. warp-amg (``amg``): CG on the device with
a multigrid preconditioner and a matrix-free fine level (the GPU path).

A new solver is one module implementing :class:`LinearSolver` (made as ``cls(device, config)``),
one line in :data:`SOLVERS`, and its options as fields of :class:`SolverConfig`.
"""

from __future__ import annotations

import warp as wp

from .amg import WarpAMGSolver
from .base import LinearSolver, LinearSystem, SolveResult, SolveStats
from .cholmod import CholmodSolver
from .config import SolverConfig
from .spsolve import ScipySolver
from .warp_cg import WarpCGSolver

__all__ = ["SOLVERS", "make_solver", "SolverConfig", "LinearSolver", "LinearSystem", "SolveResult", "SolveStats",
           "CholmodSolver", "ScipySolver", "WarpCGSolver", "WarpAMGSolver"]

SOLVERS = {
    "cholmod": CholmodSolver,
    "scipy": ScipySolver,
    "warp-cg": WarpCGSolver,
    "warp-amg": WarpAMGSolver,
}
"""Solver name (``run.solver``) -> its class, made as ``cls(device, config)``."""


def make_solver(name: str, device: wp.Device, config: SolverConfig = SolverConfig()) -> LinearSolver:
    """The solver called ``name`` (a key of :data:`SOLVERS`) on ``device``, with the options of
    ``config`` (the [solver] table)."""
    if name not in SOLVERS:
        raise ValueError(f"solver must be one of {', '.join(SOLVERS)}; got {name!r}")
    return SOLVERS[name](device, config)
