"""warp-cg: Warp's Jacobi-preconditioned conjugate gradient on the Warp device
(docs/method.md section 13)."""

from __future__ import annotations

import numpy as np
import warp as wp

from ..errors import SingularSystemError
from ..model import NodeMap
from .base import LinearSystem, SolveResult, SolveStats
from .config import SolverConfig

__all__ = ["WarpCGSolver"]


class WarpCGSolver:
    """Jacobi-preconditioned conjugate gradient in Warp, on the solver's device, warm-started
    from the previous solution when the size is unchanged."""

    name = "warp-cg"

    def __init__(self, device: wp.Device, config: SolverConfig = SolverConfig()):
        self.device = device
        self.rtol = config.cg_rtol
        self.max_iterations = config.cg_max_iterations
        self.stats = SolveStats()
        self._previous = None

    def notify_topology_changed(self, node_map: NodeMap, touched_nodes: np.ndarray) -> None:
        """Nothing to follow: the warm start is used only while the system keeps its size."""

    def solve(self, system: LinearSystem) -> SolveResult:
        return SolveResult(system.expand(self._solve_reduced(system)))

    def _solve_reduced(self, system: LinearSystem) -> np.ndarray:
        import warp.sparse as wps
        from warp.optim.linear import cg, preconditioner

        pattern = system.pattern
        n = pattern.free_count
        if n == 0:
            return np.zeros(0)
        values, rhs = system.values, system.rhs
        off = pattern.rows != pattern.cols
        rows = np.concatenate([pattern.rows, pattern.cols[off]])
        cols = np.concatenate([pattern.cols, pattern.rows[off]])
        vals = np.concatenate([values, values[off]]).astype(np.float64)
        A = wps.bsr_from_triplets(n, n, wp.array(rows, dtype=wp.int32, device=self.device),
                                  wp.array(cols, dtype=wp.int32, device=self.device),
                                  wp.array(vals, dtype=wp.float64, device=self.device))
        b = wp.array(rhs, dtype=wp.float64, device=self.device)
        start = self._previous if self._previous is not None and self._previous.shape[0] == n else np.zeros(n)
        x = wp.array(start, dtype=wp.float64, device=self.device)
        M = preconditioner(A, "diag")
        iters, residual, atol = cg(A, b, x, tol=self.rtol, maxiter=self.max_iterations, M=M, use_cuda_graph=False)
        x_host = x.numpy()
        if not np.all(np.isfinite(x_host)):
            raise SingularSystemError("CG diverged: the stiffness matrix is singular or indefinite")
        iters, residual, atol = (_scalar(v) for v in (iters, residual, atol))
        self.stats.last_iterations = int(iters)
        if residual > atol:
            raise SingularSystemError(f"warp-cg did not converge: residual {residual:.3g} > {atol:.3g} after "
                                      f"{int(iters)} iterations (raise solver.cg_max_iterations or use "
                                      "--solver cholmod)")
        self._previous = x_host
        return x_host


def _scalar(value) -> float:
    """A float of what warp.optim.linear.cg returns: a one-item device array, or a number."""
    return float(value.numpy()[0]) if isinstance(value, wp.array) else float(value)
