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

    The factor of an earlier matrix is kept. A solve with the same ``key`` reuses it directly
    (elastic mode between rebuilds); any other solve runs CG on the new matrix preconditioned by
    the kept factor, which converges in a few iterations while the matrix is close to the
    factored one (paper mode moves the nodes by small steps; a rebuild changes a few rows).
    The matrix is refactored when CG needs more than ``refactor_after`` iterations, when the
    kept factor's DOFs are not a prefix of the new system's, or below ``refactor_below`` DOFs.
    """

    name = "cholmod"

    def __init__(self, refactor_below: int = 256, refactor_after: int = 12, max_iterations: int = 60,
                 rtol: float = 1e-10):
        self.refactor_below = refactor_below
        self.refactor_after = refactor_after
        self.max_iterations = max_iterations
        self.rtol = rtol
        self.stats = SolveStats()
        self._factor = None
        self._factor_dofs = None
        self._factor_key = None
        self._previous = None  # the last solution: CG's starting guess for the next system

    @property
    def _factor_size(self) -> int:
        return 0 if self._factor_dofs is None else int((self._factor_dofs >= 0).sum())

    def solve(self, pattern: StiffnessPattern, values: np.ndarray, rhs: np.ndarray, key=None) -> np.ndarray:
        """Solve for the reduced DOFs. ``key`` identifies the matrix: equal keys mean equal values."""
        if pattern.free_count == 0 or not np.any(rhs):
            return np.zeros(pattern.free_count)
        compatible = self._factor is not None and self._is_prefix(pattern)
        if compatible and key is not None and key == self._factor_key and pattern.free_count == self._factor_size:
            self.stats.last_iterations, self.stats.last_factored = 0, False
            return self._apply_factor(rhs)
        if not compatible or pattern.free_count < self.refactor_below:
            return self._factor_and_solve(pattern, values, rhs, key)
        x, iters, ok = self._stale_cg(pattern, values, rhs)
        self.stats.last_iterations, self.stats.last_factored = iters, False
        if not ok:
            return self._factor_and_solve(pattern, values, rhs, key)
        if iters > self.refactor_after:
            self._factor = None  # the next solve refactors: CG has drifted too far from the factor
        return x

    def _is_prefix(self, pattern: StiffnessPattern) -> bool:
        """True when the factored DOFs keep their reduced index in the new pattern."""
        old = self._factor_dofs
        return old.shape[0] <= pattern.dof_free.shape[0] and np.array_equal(old, pattern.dof_free[: old.shape[0]])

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
        self._factor_dofs, self._factor_key = pattern.dof_free.copy(), key
        self._previous = self._apply_factor(rhs)
        return self._previous

    def _apply_factor(self, rhs):
        n = self._factor_size
        x = np.empty(n)
        self._factor.solve(np.ascontiguousarray(rhs[:n], dtype=np.float64), x)
        return x

    def _stale_cg(self, pattern, values, rhs):
        """CG on the new matrix, preconditioned by the kept factor (Jacobi on DOFs added since)."""
        A = pattern.to_scipy(values)
        n_old = self._factor_size
        inv_diag = 1.0 / A.diagonal()[n_old:]

        def precondition(r):
            z = np.empty_like(r)
            z[:n_old] = self._apply_factor(r)
            z[n_old:] = r[n_old:] * inv_diag
            return z

        x0 = self._previous
        x = x0.copy() if x0 is not None and x0.shape == rhs.shape else np.zeros_like(rhs)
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
                self._previous = x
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
