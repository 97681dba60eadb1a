"""Linear solvers for the reduced system K_ff u_f = b.

cholmod: CHOLMOD's sparse Cholesky through cholespy (CPU default). The factor is kept; while the
matrix is unchanged it is reused as is, and after a change the stale factor preconditions a
conjugate-gradient solve of the new system (new DOFs appended by a rebuild get a Jacobi block),
refactoring only when CG would take too long. scipy: scipy.sparse.linalg.spsolve (a reference
and a peer). warp-cg: Warp's preconditioned CG on the device (the GPU path).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .assembly import StiffnessPattern

__all__ = ["SingularSystemError", "SolveStats", "CholmodSolver", "ScipySolver", "WarpCGSolver", "make_solver"]


class SingularSystemError(ValueError):
    """The stiffness system cannot be solved (a piece is not held, or K is not positive definite)."""


@dataclass
class SolveStats:
    """What the last solve did: factorizations so far, CG iterations, seconds spent factoring."""

    factorizations: int = 0
    last_iterations: int = 0
    last_factored: bool = False
    factor_seconds: float = 0.0
    history: list = field(default_factory=list)


class CholmodSolver:
    """Sparse Cholesky (CHOLMOD via cholespy) with factor reuse.

    refactor_below: systems smaller than this many DOFs are refactored on every change (cheaper
    than CG there). max_iterations / rtol: the stale-factor CG; past max_iterations the matrix is
    refactored.
    """

    name = "cholmod"

    def __init__(self, refactor_below: int = 20000, max_iterations: int = 40, rtol: float = 1e-10):
        self.refactor_below = refactor_below
        self.max_iterations = max_iterations
        self.rtol = rtol
        self.stats = SolveStats()
        self._factor = None
        self._factor_size = 0
        self._factor_key = None

    def solve(self, pattern: StiffnessPattern, values: np.ndarray, rhs: np.ndarray, key=None) -> np.ndarray:
        """Solve for the reduced DOFs. ``key`` identifies the matrix: equal keys mean equal values."""
        n = pattern.free_count
        if n == 0:
            return np.zeros(0)
        if self._factor is not None and key is not None and key == self._factor_key and n == self._factor_size:
            self.stats.last_iterations, self.stats.last_factored = 0, False
            return self._apply_factor(rhs)
        if self._factor is None or n < self.refactor_below or n < self._factor_size:
            return self._factor_and_solve(pattern, values, rhs, key)
        x, iters, ok = self._stale_cg(pattern, values, rhs)
        if not ok:
            return self._factor_and_solve(pattern, values, rhs, key)
        self.stats.last_iterations, self.stats.last_factored = iters, False
        return x

    def _factor_and_solve(self, pattern, values, rhs, key):
        from cholespy import CholeskySolverD, MatrixType

        t0 = time.perf_counter()
        try:
            self._factor = CholeskySolverD(pattern.free_count, pattern.rows, pattern.cols,
                                           np.ascontiguousarray(values, dtype=np.float64), MatrixType.COO)
        except (RuntimeError, ValueError) as exc:
            self._factor = None
            raise SingularSystemError(f"stiffness matrix is not positive definite ({exc}); "
                                      "is every piece held by at least two fixed nodes?") from exc
        self.stats.factor_seconds += time.perf_counter() - t0
        self.stats.factorizations += 1
        self.stats.last_iterations, self.stats.last_factored = 0, True
        self._factor_size, self._factor_key = pattern.free_count, key
        return self._apply_factor(rhs)

    def _apply_factor(self, rhs):
        x = np.zeros(self._factor_size)
        self._factor.solve(np.ascontiguousarray(rhs[: self._factor_size], dtype=np.float64), x)
        return x

    def _stale_cg(self, pattern, values, rhs):
        """CG on the new matrix, preconditioned by the stale factor (plus Jacobi on new DOFs)."""
        A = pattern.to_scipy(values)
        n_old = self._factor_size
        diag = A.diagonal()

        def precondition(r):
            z = np.empty_like(r)
            z[:n_old] = self._apply_factor(r)
            z[n_old:] = r[n_old:] / diag[n_old:]
            return z

        x = np.zeros_like(rhs)
        r = rhs - A @ x
        z = precondition(r)
        p = z.copy()
        rz = r @ z
        bnorm = np.linalg.norm(rhs) or 1.0
        for it in range(1, self.max_iterations + 1):
            Ap = A @ p
            alpha = rz / (p @ Ap)
            x += alpha * p
            r -= alpha * Ap
            if np.linalg.norm(r) <= self.rtol * bnorm:
                return x, it, True
            z = precondition(r)
            rz_new = r @ z
            p = z + (rz_new / rz) * p
            rz = rz_new
        return x, self.max_iterations, False


class ScipySolver:
    """scipy.sparse.linalg.spsolve on the full symmetric matrix, fresh every call."""

    name = "scipy"

    def __init__(self):
        self.stats = SolveStats()

    def solve(self, pattern: StiffnessPattern, values: np.ndarray, rhs: np.ndarray, key=None) -> np.ndarray:
        from scipy.sparse.linalg import spsolve

        if pattern.free_count == 0:
            return np.zeros(0)
        x = spsolve(pattern.to_scipy(values).tocsc(), rhs)
        if not np.all(np.isfinite(x)):
            raise SingularSystemError("stiffness matrix is singular (spsolve returned non-finite values)")
        self.stats.factorizations += 1
        return x


class WarpCGSolver:
    """Jacobi-preconditioned conjugate gradient in Warp, on the solver's device, warm-started
    from the previous solution when the size is unchanged."""

    name = "warp-cg"

    def __init__(self, device: str = "cuda", rtol: float = 1e-10, max_iterations: int = 20000):
        self.device = device
        self.rtol = rtol
        self.max_iterations = max_iterations
        self.stats = SolveStats()
        self._previous = None

    def solve(self, pattern: StiffnessPattern, values: np.ndarray, rhs: np.ndarray, key=None) -> np.ndarray:
        import warp as wp
        import warp.sparse as wps
        from warp.optim.linear import cg, preconditioner

        n = pattern.free_count
        if n == 0:
            return np.zeros(0)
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
        self.stats.last_iterations = int(iters.numpy()[0]) if hasattr(iters, "numpy") else int(iters)
        self._previous = x_host
        return x_host


def make_solver(name: str, device: str = "cpu"):
    """The solver called ``name``: 'cholmod', 'scipy' or 'warp-cg'."""
    if name == "cholmod":
        return CholmodSolver()
    if name == "scipy":
        return ScipySolver()
    if name == "warp-cg":
        return WarpCGSolver(device=device)
    raise ValueError(f"solver must be one of cholmod, scipy, warp-cg; got {name!r}")
