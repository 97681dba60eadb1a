"""cholmod: CHOLMOD's sparse Cholesky through cholespy, the CPU default (docs/method.md section 13).

The factor is kept; while the matrix is unchanged it is reused as is, and after a change the stale
factor preconditions a conjugate-gradient solve of the new system (new DOFs appended by a rebuild
get a Jacobi block), refactoring only when CG would take too long.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import warp as wp

from ..errors import SingularSystemError
from ..fem.pattern import StiffnessPattern
from ..model import NodeMap
from .base import LinearSystem, SolveResult, SolveStats
from .config import SolverConfig

__all__ = ["CholmodSolver", "FactorStats", "MATRIX_FREE_ABOVE"]

MATRIX_FREE_ABOVE = 50000
"""Reduced systems of this many DOFs or more multiply by K matrix-free in CG (no CSR per rebuild)."""

MAX_ITERATIONS = 60
"""Stale-factor CG iterations after which the solve gives up on the factor and refactors."""


@dataclass
class FactorStats(SolveStats):
    """A factoring solver's counters: factorizations so far, whether the last solve factored, and
    the seconds spent factoring."""

    factorizations: int = 0
    last_factored: bool = False
    factor_seconds: float = 0.0


class CholmodSolver:
    """Sparse Cholesky (CHOLMOD via cholespy) that keeps its factor across steps and rebuilds.

    The factor F of a reference matrix K_ref is kept. A solve of a system with the factored
    system's version reuses it directly (elastic mode between rebuilds). Any other solve runs CG
    on the new matrix K with a preconditioner built from F: the rows rebuilds changed since the
    factor (their touched nodes) and the DOFs they added form a small set S, and
    M = blockdiag(K_ref, diag) + U E U^T with E = (K - blockdiag(K_ref, diag))[S, S] is inverted
    exactly through the Woodbury identity, with W = M_0^-1 U cached per DOF. M equals K on every
    changed row, so in elastic mode CG converges at once after a rebuild, and in paper mode (nodes
    moved by small steps) in a few iterations.

    The matrix is refactored when CG needs more than ``cholmod_refactor_after`` iterations (or
    MAX_ITERATIONS without reaching ``cholmod_rtol``), when S outgrows ``cholmod_max_rank``, when
    the factor's DOFs are not a prefix of the new system's (a piece was removed from the solve),
    for systems below ``cholmod_refactor_below`` DOFs, and after a rebuild of a system below
    ``cholmod_refactor_after_rebuild_below`` DOFs, where CHOLMOD refactors faster than the
    correction is built (``config``: a SolverConfig). ``device``: the step's Warp device (CHOLMOD
    runs on the host).
    """

    name = "cholmod"

    def __init__(self, device: wp.Device, config: SolverConfig = SolverConfig()):
        self.refactor_below = config.cholmod_refactor_below
        self.refactor_after_rebuild_below = config.cholmod_refactor_after_rebuild_below
        self.refactor_after = config.cholmod_refactor_after
        self.max_iterations = MAX_ITERATIONS
        self.rtol = config.cholmod_rtol
        self.max_rank = config.cholmod_max_rank
        self.stats = FactorStats()
        self._factor = None
        self._factor_dofs = None  # dof_free of the factored pattern
        self._factor_version = None
        self._ref = None  # K_ref as scipy CSR
        self._touched_nodes: set = set()  # nodes whose rows changed since the factor
        self._columns: dict = {}  # reduced DOF d -> its column in _W
        self._W = None  # (factor size, capacity) Fortran-ordered columns F^-1 e_d, each solved once
        self._W_count = 0
        self._previous = None  # the last solution: CG's starting guess

    @property
    def _factor_size(self) -> int:
        return 0 if self._factor_dofs is None else int((self._factor_dofs >= 0).sum())

    def notify_topology_changed(self, node_map: NodeMap, touched_nodes: np.ndarray) -> None:
        """Remember the nodes whose rows changed since the factor (the low-rank set grows by them)."""
        if self._factor is not None:
            self._touched_nodes.update(int(v) for v in touched_nodes)

    def solve(self, system: LinearSystem) -> SolveResult:
        """The reduced DOFs by the kept factor, CG preconditioned by it, or a new factor (class
        docstring); systems of MATRIX_FREE_ABOVE DOFs or more multiply matrix-free in CG."""
        return SolveResult(system.expand(self._solve_reduced(system)))

    def _solve_reduced(self, system: LinearSystem) -> np.ndarray:
        pattern, rhs = system.pattern, system.rhs
        if pattern.free_count == 0 or not np.any(rhs):
            return np.zeros(pattern.free_count)
        compatible = self._factor is not None and self._is_prefix(pattern)
        same = (compatible and system.version is not None and system.version == self._factor_version
                and not self._touched_nodes)
        if same and pattern.free_count == self._factor_size:
            self.stats.last_iterations, self.stats.last_factored = 0, False
            return self._apply_factor(rhs)
        changed = bool(self._touched_nodes) or pattern.free_count != self._factor_size
        if not compatible or pattern.free_count < self.refactor_below or (
                changed and pattern.free_count < self.refactor_after_rebuild_below):
            return self._factor_and_solve(system)
        precondition = self._preconditioner(system)
        if precondition is None:
            return self._factor_and_solve(system)
        matvec = system.apply if pattern.free_count >= MATRIX_FREE_ABOVE else system.matrix().__matmul__
        x, iters, ok = self._cg(matvec, rhs, precondition)
        self.stats.last_iterations, self.stats.last_factored = iters, False
        if not ok:
            return self._factor_and_solve(system)
        if iters > self.refactor_after:
            self._factor = None  # the next solve refactors: K has drifted too far from K_ref
        return x

    def _is_prefix(self, pattern: StiffnessPattern) -> bool:
        """True when the factored DOFs keep their reduced index in the new pattern."""
        old = self._factor_dofs
        return old.shape[0] <= pattern.dof_free.shape[0] and np.array_equal(old, pattern.dof_free[: old.shape[0]])

    def _factor_and_solve(self, system: LinearSystem) -> np.ndarray:
        from cholespy import CholeskySolverD, MatrixType

        pattern, values = system.pattern, system.values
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
        self._factor_dofs, self._factor_version = pattern.dof_free.copy(), system.version
        # K_ref is only needed by the low-rank correction, used for systems that do not refactor.
        self._ref = (pattern.to_scipy(values).copy() if pattern.free_count >= self.refactor_after_rebuild_below
                     else None)
        self._touched_nodes, self._columns, self._W, self._W_count = set(), {}, None, 0
        self._previous = self._apply_factor(system.rhs)
        return self._previous

    def _apply_factor(self, rhs):
        n = self._factor_size
        x = np.empty(rhs[:n].shape)
        self._factor.solve(np.ascontiguousarray(rhs[:n], dtype=np.float64), x)
        return x

    def _low_rank_set(self, pattern: StiffnessPattern) -> np.ndarray:
        """S: reduced DOFs of the touched nodes that the factor covers (new DOFs come apart)."""
        n_old = self._factor_size
        nodes = np.fromiter(self._touched_nodes, dtype=np.int64, count=len(self._touched_nodes))
        nodes = nodes[nodes < pattern.node_count]
        dofs = pattern.dof_free[np.concatenate([2 * nodes, 2 * nodes + 1])] if nodes.size else np.zeros(0, np.int64)
        return np.unique(dofs[(dofs >= 0) & (dofs < n_old)])

    def _w_columns(self, dofs: np.ndarray) -> np.ndarray:
        """The columns of ``_W`` holding F^-1 e_d for each d of ``dofs``; the missing ones are
        solved in one batch and appended (the set only grows until the next factorization, so
        columns are stored once and never gathered into a copy)."""
        missing = [int(d) for d in dofs if int(d) not in self._columns]
        if missing:
            n, count = self._factor_size, self._W_count
            if self._W is None or self._W.shape[1] < count + len(missing):
                grown = np.empty((n, max(count + len(missing), 2 * count, 16)), order="F")
                if count:
                    grown[:, :count] = self._W[:, :count]
                self._W = grown
            B = np.zeros((n, len(missing)))
            B[missing, np.arange(len(missing))] = 1.0
            X = np.empty_like(B)
            self._factor.solve(B, X)
            self._W[:, count:count + len(missing)] = X
            self._columns.update((d, count + k) for k, d in enumerate(missing))
            self._W_count = count + len(missing)
        return np.array([self._columns[int(d)] for d in dofs], dtype=np.int64)

    def _preconditioner(self, system: LinearSystem):
        """M^-1 as a function, or None when the changed set is too large (refactor instead). The
        entries of the changed set are read from the triangles at its nodes alone."""
        import scipy.linalg as la

        pattern = system.pattern
        n_old, n = self._factor_size, pattern.free_count
        S_o = self._low_rank_set(pattern)
        new = np.arange(n_old, n)
        if S_o.size + new.size > self.max_rank or (self._ref is None and S_o.size):
            return None
        S = np.concatenate([S_o, new])
        if S.size == 0:
            return self._apply_factor_block(np.zeros(0))
        touched = np.fromiter(self._touched_nodes, dtype=np.int64, count=len(self._touched_nodes))
        tris = system.triangles_changed_since(touched, self._factor_dofs.shape[0] // 2)
        K_S = pattern.submatrix(system.values, S, tris)
        diag_new = np.diag(K_S)[S_o.size:].copy()
        ext = np.zeros((S.size, S.size))
        ext[: S_o.size, : S_o.size] = self._ref[S_o][:, S_o].toarray()
        ext[S_o.size:, S_o.size:] = np.diag(diag_new)
        E = K_S - ext
        cols = self._w_columns(S_o)
        W, stored = self._W, self._W_count
        WS = np.zeros_like(ext)
        WS[: S_o.size, : S_o.size] = W[np.ix_(S_o, cols)] if S_o.size else 0.0
        WS[S_o.size:, S_o.size:] = np.diag(1.0 / diag_new)
        G = la.lu_factor(np.eye(S.size) + WS @ E, check_finite=False)
        base = self._apply_factor_block(diag_new)
        k_o = S_o.size

        def precondition(r):
            y = base(r)
            c = E @ la.lu_solve(G, y[S], check_finite=False)
            if k_o:
                coef = np.zeros(stored)
                coef[cols] = c[:k_o]
                y[:n_old] -= W[:, :stored] @ coef
            y[n_old:] -= c[k_o:] / diag_new
            return y

        return precondition

    def _apply_factor_block(self, diag_new):
        n_old = self._factor_size

        def apply(r):
            y = np.empty_like(r)
            y[:n_old] = self._apply_factor(r)
            y[n_old:] = r[n_old:] / diag_new
            return y

        return apply

    def _cg(self, matvec, rhs, precondition):
        """Preconditioned CG from the last solution (padded with zeros for new DOFs)."""
        x = np.zeros_like(rhs)
        if self._previous is not None:
            k = min(len(self._previous), len(rhs))
            x[:k] = self._previous[:k]
        r = rhs - matvec(x)
        bnorm = np.linalg.norm(rhs) or 1.0
        if np.linalg.norm(r) <= self.rtol * bnorm:
            return x, 0, True
        z = precondition(r)
        p = z.copy()
        rz = r @ z
        for it in range(1, self.max_iterations + 1):
            Ap = matvec(p)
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


