"""Linear solvers for the reduced stiffness system K_ff u_f = b (docs/method.md section 13), one
module each behind one interface (:mod:`.base`: a :class:`LinearSystem` in, a
:class:`SolveResult` out), and the registry that makes one by name.

cholmod: CHOLMOD's sparse Cholesky through cholespy (CPU default), its factor kept and corrected
after rebuilds. sksparse (``cholmod_update``): CHOLMOD through scikit-sparse (the optional
'sksparse' extra), one symbolic analysis per pattern and rank updates for the rows a tear changes.
cudss: NVIDIA's cuDSS on a CUDA GPU through nvmath-python (the optional 'cudss' extra), its
factor kept as sksparse keeps CHOLMOD's, CG on it after tears. scipy (``spsolve``):
scipy.sparse.linalg.spsolve (a reference and a peer). warp-cg: Warp's
Jacobi-preconditioned CG on the device. warp-amg (``amg``): CG on the device with a multigrid
preconditioner and a matrix-free fine level (the GPU path).

A new solver is one module implementing :class:`LinearSolver` (made as ``cls(device, config)``),
one line in :data:`SOLVERS`, and its options as fields of :class:`SolverConfig`.
"""

from __future__ import annotations

import warp as wp

from ..errors import InputError
from . import cholmod_update, cudss
from .amg import WarpAMGSolver
from .base import LinearSolver, LinearSystem, SolveResult, SolveStats
from .cholmod import CholmodSolver
from .cholmod_update import CholmodUpdateSolver
from .config import SolverConfig
from .cudss import CudssSolver
from .spsolve import ScipySolver
from .warp_cg import WarpCGSolver

__all__ = ["SOLVERS", "make_solver", "check_installed", "SolverConfig", "LinearSolver", "LinearSystem",
           "SolveResult", "SolveStats", "CholmodSolver", "CholmodUpdateSolver", "CudssSolver", "ScipySolver",
           "WarpCGSolver", "WarpAMGSolver"]

SOLVERS = {
    "cholmod": CholmodSolver,
    "sksparse": CholmodUpdateSolver,
    "cudss": CudssSolver,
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


def check_installed(where: str, name: str) -> str:
    """``name`` when solver ``name`` can be made here, else InputError naming ``where`` and the
    package to install (a solver of an optional extra whose package is missing)."""
    if name == CholmodUpdateSolver.name and not cholmod_update.available():
        raise InputError(f"{where}: {cholmod_update.MISSING}")
    if name == CudssSolver.name and (why := cudss.unavailable()) is not None:
        raise InputError(f"{where}: {why}")
    return name
