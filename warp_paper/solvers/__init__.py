"""Linear solvers for the reduced stiffness system K_ff u_f = b (docs/method.md section 13), one
module each, and the registry that makes one by name.

cholmod: CHOLMOD's sparse Cholesky through cholespy (CPU default), its factor kept and corrected
after rebuilds. scipy (``spsolve``): scipy.sparse.linalg.spsolve (a reference and a peer).
warp-cg: Warp's Jacobi-preconditioned CG on the device. warp-amg (``amg``): CG on the device with
a multigrid preconditioner and a matrix-free fine level (the GPU path).
"""

from __future__ import annotations

from .cholmod import CholmodSolver
from .spsolve import ScipySolver
from .warp_cg import WarpCGSolver

__all__ = ["SOLVERS", "make_solver", "CholmodSolver", "ScipySolver", "WarpCGSolver"]


SOLVERS = ("cholmod", "scipy", "warp-cg", "warp-amg")


def make_solver(name: str, device: str = "cpu", analysis=None):
    """The solver called ``name`` (one of :data:`SOLVERS`); warp-amg runs on ``analysis``' device."""
    if name == "cholmod":
        return CholmodSolver()
    if name == "scipy":
        return ScipySolver()
    if name == "warp-cg":
        return WarpCGSolver(device=device)
    if name == "warp-amg":
        from .amg import WarpAMGSolver
        from ..fracture.analysis import FractureAnalysis

        return WarpAMGSolver(analysis if analysis is not None else FractureAnalysis(device))
    raise ValueError(f"solver must be one of {', '.join(SOLVERS)}; got {name!r}")
