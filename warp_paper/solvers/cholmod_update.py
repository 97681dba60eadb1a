"""CHOLMOD through scikit-sparse: one symbolic analysis per pattern, numeric refactorisation on it,
and rank updates for the rows a tear changes: the solver 'sksparse' (docs/method.md section 13.1).

The factor F is of the extended matrix [K_ff 0; 0 s I]: the reduced system followed by ``spare``
identity slots (s: the mean diagonal of K_ff). A rebuild numbers the DOFs it appends after the old
ones (StiffnessPattern.updated), so each lands on a spare slot, and the rows it changed (the DOFs
of the touched nodes and the appended ones, a set S) are brought into F by a rank update: the
change K[S, S] - F's matrix[S, S], split by its eigenvalues into C C' - D D', is added with
CHOLMOD's update and downdate (``Factor.update_inplace``), whose cost follows the factor's
elimination paths from S instead of the whole factor. A tear changes no entry outside S x S (an
entry changes only with a triangle, and a changed triangle's nodes are all touched), so in elastic
mode F stays the exact factor of K and the solve is direct: F^-1 b, checked by one matrix-free
product with K, and continued by CG only where its residual is above ``rtol``.

In paper mode K is assembled at the moved positions, so every entry drifts a little each step, and
the change at S holds that drift besides the tear: its eigenvalues fall into the tear's (at grid
100, 1 to 1e-2 of the largest) and the drift's (3e-4 and below), and the update leaves out those
below ``update_cut`` of the largest (recording the matrix F then holds), a third of the rank and a
pass of CHOLMOD's fewer. F then preconditions a conjugate-gradient solve to a relative residual
``rtol``, started from the best combination of the last solutions (:mod:`.history`). F is
refactored once CG takes more than ``refactor_after`` iterations; or, when ``adaptive`` (timed, so
the path depends on the machine's speed), when keeping it has cost more than refactoring would:
when the time of the CG iterations past those of the first solve on F (a fresh factor needs about
as many) adds up to the time F's factorisation, its solve and its first update took (the
ski-rental rule: the total is at most twice that of the best choice of refactorisation steps); and
when one solve on F cost a factorisation on its own (small systems, where updating and iterating
cost more than factoring), for a run of steps factored afresh that doubles each time F is tried
again and still loses. The refactorisation is numeric only while the pattern is the one analysed
(no tear since); a new pattern is analysed once, with the spare slots renewed. F is also
refactored when the DOFs it holds are no longer a prefix of the system's (a piece left the solve),
when the spare slots run out, and when CG does not converge.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import warp as wp

from ..blas import all_threads, one_thread
from ..errors import InputError, SingularSystemError
from ..fem.cholesky import cholmod, singular_pivots  # cholmod: None without the 'sksparse' extra
from ..fem.pattern import StiffnessPattern
from ..model import NodeMap
from .base import LinearSystem, SolveResult
from .cholmod import MATRIX_FREE_ABOVE, FactorStats
from .config import SolverConfig
from .history import SolutionHistory
from .lower_matrix import KEY, LowerMatrix

__all__ = ["CholmodUpdateSolver", "UpdateStats", "available", "MISSING"]

MISSING = ("solver 'sksparse' needs scikit-sparse: pip install 'warp-paper[sksparse]' "
           "(it builds against CHOLMOD: apt-get install libsuitesparse-dev)")
"""The error's text where scikit-sparse is not installed."""

MAX_FRESH_RUN = 64
"""The longest run of steps factored afresh before the kept factor is tried again."""

def available() -> bool:
    """Whether scikit-sparse's CHOLMOD binding can be imported."""
    return cholmod is not None


@dataclass
class UpdateStats(FactorStats):
    """A factoring solver's counters, with the symbolic analyses so far, the rank updates (and
    their total rank), and the seconds of the last solve's phases (factor, update, cg)."""

    analyses: int = 0
    updates: int = 0
    update_rank: int = 0
    last_phases: dict = field(default_factory=dict)


class _Factor:
    """A CHOLMOD factor of the extended matrix, and the matrix it factors: the lower CSC it was
    made of (its sorted (col, row) keys and values) with the entries the updates rewrote.

    ``keys``: the sorted keys of the CSC's first ``covered`` columns (the LowerMatrix's own array,
    which it replaces rather than changes, so that it is held once); the spare columns past them
    hold their diagonals alone, the CSC's last entries."""

    def __init__(self, symbolic, lower_ext, covered: int, keys: np.ndarray):
        self.factor = symbolic.copy()
        self.factor.cholesky_inplace(lower_ext)
        singular = singular_pivots(self.factor)
        if singular is not None:
            raise cholmod.CholmodNotPositiveDefiniteError(singular)
        self.size = lower_ext.shape[0]
        self.covered = covered  # DOFs whose real rows F holds; the slots past them are spare
        if lower_ext.nnz != keys.size + self.size - covered:
            raise ValueError(f"the CSC has {lower_ext.nnz} entries, its keys and spare diagonals "
                             f"{keys.size + self.size - covered}")
        self._keys, self._real = keys, covered  # the columns the keys cover
        self._values = lower_ext.data.copy()  # rewritten in place by updates
        self._added_keys = np.zeros(0, dtype=np.int64)  # entries updates gave F outside that CSC
        self._added_values = np.zeros(0)
        self.updates = 0

    def _locate(self, keys: np.ndarray):
        """(found, index into the CSC's values) of each of ``keys``: among the real columns' keys,
        or a spare column's diagonal."""
        found, at = _find(self._keys, keys)
        col = keys // KEY
        spare = (col >= self._real) & (col < self.size) & (keys % KEY == col)
        return found | spare, np.where(spare, self._keys.size + col - self._real, at)

    def solve(self, r: np.ndarray) -> np.ndarray:
        """F^-1 r for r over the first len(r) DOFs (the rest of the extension is zero)."""
        padded = np.zeros(self.size)
        padded[: r.shape[0]] = r
        with one_thread():
            return self.factor.solve_A(padded)[: r.shape[0]]

    def matrix_block(self, dofs: np.ndarray) -> np.ndarray:
        """Dense [dofs, dofs] block of the matrix F factors (``dofs`` ascending)."""
        keys = _pair_keys(dofs)
        held, at = self._locate(keys)
        value = np.where(held, self._values[at], 0.0)
        if self._added_keys.size:
            added, added_at = _find(self._added_keys, keys)
            value = np.where(added, self._added_values[added_at], value)
        return value.reshape(dofs.size, dofs.size)  # (i, j) and (j, i) read the same entry

    def update(self, dofs: np.ndarray, block: np.ndarray, cut: float = 0.0) -> int:
        """Make F's [dofs, dofs] block (``dofs`` ascending) equal ``block``, or, with ``cut`` > 0,
        add the change's eigen-directions above ``cut`` times its largest eigenvalue alone (F's
        block then is the old one plus those, which is what is recorded); returns the rank
        applied."""
        old = self.matrix_block(dofs)
        change = block - old
        w, v = np.linalg.eigh(0.5 * (change + change.T))
        largest = np.abs(w).max()
        bound = max(1e-14 * max(np.abs(np.diag(block)).max(), largest), cut * largest)
        rank, applied = 0, np.zeros_like(change) if cut > 0 else None
        for part, subtract in ((w > bound, False), (w < -bound, True)):  # add first: F stays definite
            if part.any():
                columns = v[:, part] * np.sqrt(np.abs(w[part]))
                k = columns.shape[1]
                c = sp.csc_matrix((columns.T.ravel(), np.tile(dofs, k), np.arange(k + 1) * dofs.size),
                                  shape=(self.size, k))
                with one_thread():
                    self.factor.update_inplace(c, subtract=subtract)
                if applied is not None:
                    applied += (columns @ columns.T) * (-1.0 if subtract else 1.0)
                rank += k
        self.updates += 1
        self._record(_pair_keys(dofs), (block if applied is None else old + applied).ravel())
        return rank

    def _record(self, keys: np.ndarray, value: np.ndarray) -> None:
        """F's entries at ``keys`` are ``value`` now: in the CSC's values where it has the entry,
        else among the added ones (kept sorted, a later value replacing an earlier one)."""
        held, at = self._locate(keys)
        self._values[at[held]] = value[held]
        keys, value = keys[~held], value[~held]
        if keys.size:
            keys = np.concatenate([keys, self._added_keys])
            value = np.concatenate([value, self._added_values])
            self._added_keys, first = np.unique(keys, return_index=True)  # the first: the newest
            self._added_values = value[first]


def _find(sorted_keys: np.ndarray, keys: np.ndarray):
    """(found, index): where each of ``keys`` is in the non-empty ``sorted_keys``."""
    at = np.minimum(np.searchsorted(sorted_keys, keys), sorted_keys.size - 1)
    return sorted_keys[at] == keys, at


def _pair_keys(dofs: np.ndarray) -> np.ndarray:
    """(col, row) keys of the lower entries of the [dofs, dofs] block, row-major over (i, j):
    the entry (dofs[i], dofs[j]) is stored as (col = min, row = max)."""
    i, j = np.meshgrid(dofs, dofs, indexing="ij")
    return (np.minimum(i, j).astype(np.int64) * KEY + np.maximum(i, j)).ravel()


class CholmodUpdateSolver:
    """Sparse Cholesky (CHOLMOD via scikit-sparse) kept across steps, tears and drift (module
    docstring).

    Options (``config``, the [solver] table's ``sksparse_`` keys): rtol, CG's relative residual
    ||K u - b|| <= rtol ||b||; max_iterations, CG's limit before the factor is rebuilt;
    spare_min and spare_fraction, the spare slots of a new analysis (at least spare_min, and
    spare_fraction of the DOFs); simplicial_below, systems of fewer DOFs get a simplicial factor
    (faster to solve with, and to make up to about 1e5 DOFs), larger ones a supernodal one (BLAS
    on dense blocks; the first update turns it simplicial, as updates need); update_cut, in paper
    mode a rank update leaves out the change's directions below that fraction of its largest
    (drift, not the tear); adaptive, refactor when keeping the factor has cost more than
    refactoring (timed), or, when False, once CG took more than refactor_after iterations and
    where it must (a new prefix, no spare slot left, CG not converging), which makes the solver's
    path, and so a run's every bit, independent of the machine's speed. ``device``: the step's
    Warp device (CHOLMOD runs on the host). InputError where scikit-sparse is not installed.
    """

    name = "sksparse"

    def __init__(self, device: wp.Device, config: SolverConfig = SolverConfig()):
        if cholmod is None:
            raise InputError(MISSING)
        self.rtol, self.max_iterations = config.sksparse_rtol, config.sksparse_max_iterations
        self.spare_min, self.spare_fraction = config.sksparse_spare_min, config.sksparse_spare_fraction
        self.simplicial_below, self.adaptive = config.sksparse_simplicial_below, config.sksparse_adaptive
        self.refactor_after = config.sksparse_refactor_after
        self.update_cut = config.sksparse_update_cut
        self.start_over()

    def start_over(self) -> None:
        """Forget the factor and every count: the state of a solver that has solved nothing yet."""
        self.stats = UpdateStats()
        self._factor: _Factor | None = None
        self._symbolic = None  # CHOLMOD's analysis of _analysed (no numeric values)
        self._supernodal = False  # the analysis's kind
        self._analysed = None  # the pattern analysed
        self._covered_dofs = None  # dof_free when F last took the system's rows
        self._covered_serial = None  # the serial of that pattern
        self._lower: LowerMatrix | None = None
        self._touched: set = set()
        self._key = None  # the version of the matrix F factors exactly, None when it is not exact
        self._factor_cost = 0.0  # seconds the factorization and its first update took
        self._excess = 0.0  # seconds of CG iterations since then past the cycle's first solve's count
        self._base_iterations = None  # CG iterations of the first solve on this factor
        self._due = False
        self._backoff = 0  # factor afresh for this many steps before trying the stale factor again
        self._fresh_left = 0
        self.history = SolutionHistory()  # CG's start (docs/method.md section 13.4)

    def notify_topology_changed(self, node_map: NodeMap, touched_nodes: np.ndarray) -> None:
        """Remember the nodes whose rows changed since the factor (the next solve's update set);
        carry the kept solutions onto the new numbering."""
        self.history.follow(node_map)
        if self._factor is not None:
            self._touched.update(int(v) for v in touched_nodes)

    def solve(self, system: LinearSystem) -> SolveResult:
        """The displacements of ``system``: by the kept factor (exact while the version holds and
        no tear came since, and in elastic mode after a rank update, checked), CG preconditioned
        by it after a rank update, or a new factor (class docstring); systems of
        MATRIX_FREE_ABOVE DOFs or more multiply matrix-free in CG."""
        self.stats.last_phases = {}
        pattern, rhs = system.pattern, system.rhs
        if pattern.free_count == 0 or not np.any(rhs):
            self.stats.last_iterations, self.stats.last_factored = 0, False
            return SolveResult(system.expand(np.zeros(pattern.free_count)))
        x = self._solve_reduced(system)
        self.history.record(pattern.solved, x)
        return SolveResult(system.expand(x))

    def _solve_reduced(self, system: LinearSystem) -> np.ndarray:
        t0 = time.perf_counter()
        pattern, rhs, key = system.pattern, system.rhs, system.version
        reason = self._refactor_reason(pattern)
        if reason is not None:
            return self._factor_and_solve(system, analyse=reason == "pattern")
        if key is not None and key == self._key and not self._touched and pattern.free_count == self._factor.covered:
            self.stats.last_iterations, self.stats.last_factored = 0, False
            return self._factor.solve(rhs)
        # Matrix-free, CG multiplies with the kernel and the update reads the entries of the
        # triangles it touches alone: no assembly of the whole K (nor its COO values held)
        matrix_free = pattern.free_count >= MATRIX_FREE_ABOVE
        try:
            self._update(system)
        except cholmod.CholmodError:  # the updated matrix is not definite: factor K itself
            return self._factor_and_solve(system, analyse=True)
        if key is not None:  # elastic mode: the update left no direction out, F factors K
            x = self._direct(system, rhs)
            if x is not None:
                self._key = key
                return x
        values = None if matrix_free else system.values  # the product's (the update read its part)
        t_cg = time.perf_counter()
        if matrix_free:
            matvec = system.apply
        else:
            self._follow(pattern)
            matvec = self._lower.product(values, pattern.free_count)
        x, iterations, converged = self._cg(matvec, rhs, pattern.solved)
        cg_seconds = time.perf_counter() - t_cg
        self.stats.last_iterations, self.stats.last_factored = iterations, False
        self.stats.last_phases.update(cg=cg_seconds)
        if not converged:
            return self._factor_and_solve(system, analyse=pattern is not self._analysed)
        self._key = key if iterations <= 1 else None
        self._charge(iterations, cg_seconds, time.perf_counter() - t0)
        return x

    def _direct(self, system: LinearSystem, rhs: np.ndarray):
        """F^-1 rhs, where the update made F the factor of K (elastic mode), kept when one
        matrix-free product with K shows its residual within ``rtol`` (rounding of the updates
        since the factorization could leave it above); None then, and CG runs. Neither K's CSC
        nor its COO values are made for it."""
        t0 = time.perf_counter()
        x = self._factor.solve(rhs)
        residual = np.linalg.norm(rhs - system.apply(x))
        self.stats.last_phases.update(direct=time.perf_counter() - t0)
        if not residual <= self.rtol * np.linalg.norm(rhs):
            return None
        self.stats.last_iterations, self.stats.last_factored = 0, False
        return x

    def _charge(self, iterations: int, cg_seconds: float, step_seconds: float) -> None:
        """Account for a solve on the kept factor. Its CG iterations past those of the first solve
        on it (a fresh factor would need about as many) are the factor's staleness: refactor once
        they have cost a factorization. A solve that cost a factorization on its own (small
        systems, where updating and iterating cost more than factoring) means factoring every
        step, for a number of steps that doubles each time the kept factor is tried again. Not
        adaptive: refactor once a solve took more than ``refactor_after`` iterations."""
        if not self.adaptive:
            self._due = iterations > self.refactor_after
            return
        if self._base_iterations is None:
            self._base_iterations = iterations
        self._excess += cg_seconds * max(iterations - self._base_iterations, 0) / max(iterations, 1)
        self._due = self._excess >= self._factor_cost
        if step_seconds >= self._factor_cost:
            self._backoff = min(2 * self._backoff or 1, MAX_FRESH_RUN)
            self._fresh_left, self._due = self._backoff, True
        else:
            self._backoff = 0

    def _refactor_reason(self, pattern: StiffnessPattern):
        """'pattern' (analyse and factor), 'values' (factor on the kept analysis) or None."""
        f = self._factor
        if f is None or pattern.free_count > f.size or not self._is_prefix(pattern):
            return "pattern"
        if self._fresh_left:
            self._fresh_left -= 1
        elif not self._due:
            return None
        return "values" if pattern is self._analysed and not self._touched else "pattern"

    def _is_prefix(self, pattern: StiffnessPattern) -> bool:
        """True when the DOFs F holds keep their reduced index in ``pattern``: by construction for
        the pattern F took last and its incremental successor (StiffnessPattern.updated keeps the
        old DOFs' indices), else compared."""
        if pattern.serial == self._covered_serial or pattern.parent == self._covered_serial:
            return True
        old = self._covered_dofs
        return old.shape[0] <= pattern.dof_free.shape[0] and np.array_equal(old, pattern.dof_free[: old.shape[0]])

    def _cover(self, pattern: StiffnessPattern) -> None:
        """F holds the rows of ``pattern``'s DOFs: its dof_free is kept (not copied: a successor
        writes only past it, a new build makes new arrays) for later patterns to be compared with."""
        self._covered_dofs, self._covered_serial = pattern.dof_free, pattern.serial

    def _factor_and_solve(self, system: LinearSystem, analyse: bool) -> np.ndarray:
        """Factor K of ``system`` (analysing its pattern first when ``analyse``) and solve directly."""
        t0 = time.perf_counter()
        pattern, values = system.pattern, system.values
        n = pattern.free_count
        self._follow(pattern)
        self._lower.merge(n)
        spare = max(self.spare_min, int(self.spare_fraction * n))
        lower_ext = self._lower.csc(values, n + spare, spare_diagonal=1.0)
        lower_ext.data[-spare:] = lower_ext.diagonal()[:n].mean()  # spare slots at K's scale
        self._factor = self._new_factor(pattern, lower_ext, n, analyse or self._analysed is None)
        self._cover(pattern)
        self._touched, self._key = set(), system.version
        x = self._factor.solve(system.rhs)
        seconds = time.perf_counter() - t0
        self.stats.factor_seconds += seconds
        self.stats.factorizations += 1
        self.stats.last_iterations, self.stats.last_factored = 0, True
        self.stats.last_phases.update(factor=seconds)
        self._factor_cost, self._excess, self._due, self._base_iterations = seconds, 0.0, False, None
        return x

    def _new_factor(self, pattern: StiffnessPattern, lower_ext, n: int, analyse: bool):
        """F of the extended lower CSC ``lower_ext`` (its first ``n`` DOFs real), on a new symbolic
        analysis of it when ``analyse`` (``pattern`` is then the one analysed), else on the kept one.
        SingularSystemError when the matrix is not positive definite."""
        try:
            if analyse:
                self._supernodal = n >= self.simplicial_below
                self._symbolic = cholmod.analyze(lower_ext, mode="supernodal" if self._supernodal else "simplicial")
                self._analysed = pattern
                self.stats.analyses += 1
            with all_threads():  # a supernodal factor's dense blocks pay for threads (a simplicial one calls no BLAS)
                return _Factor(self._symbolic, lower_ext, n, self._lower.keys)
        except cholmod.CholmodNotPositiveDefiniteError as exc:
            self._factor = None
            raise SingularSystemError(f"stiffness matrix is not positive definite ({exc}); "
                                      "is every piece held by at least two fixed nodes?") from exc

    def _update(self, system: LinearSystem) -> None:
        """Bring the touched rows and the appended DOFs into F (from the entries of the triangles
        at those DOFs alone). The first update of a supernodal factor also converts it to the
        simplicial form updates need: a cost of the factor's."""
        f, pattern = self._factor, system.pattern
        n = pattern.free_count
        if not self._touched and n == f.covered:
            return
        t0 = time.perf_counter()
        nodes = np.fromiter(self._touched, dtype=np.int64, count=len(self._touched))
        nodes = nodes[nodes < pattern.node_count]
        dofs = pattern.dof_free[np.concatenate([2 * nodes, 2 * nodes + 1])]
        dofs = np.unique(dofs[(dofs >= 0) & (dofs < f.covered)]).astype(np.int64)
        dofs = np.concatenate([dofs, np.arange(f.covered, n)])
        # Their triangles from the mesh's corner table (kept up to date through the rebuilds)
        tris = system.triangles_changed_since(nodes, self._covered_dofs.shape[0] // 2)
        # Paper mode's K moves with the nodes: the change's smallest directions are the drift since
        # F, no better than the drift everywhere else, which CG absorbs (elastic mode: F exact)
        cut = self.update_cut if system.version is None else 0.0
        block = pattern.submatrix(system.triangle_values(tris), dofs, tris, values_of_tris=True)
        rank = f.update(dofs, block, cut)
        f.covered = n
        self._cover(pattern)
        self._touched = set()
        self.stats.updates += 1
        self.stats.update_rank += rank
        seconds = time.perf_counter() - t0
        self.stats.last_phases.update(update=seconds)
        if f.updates == 1 and self._supernodal:  # its conversion to simplicial, once per factor
            self._factor_cost += seconds

    def _follow(self, pattern: StiffnessPattern) -> None:
        """Follow ``pattern`` with the lower CSC: incrementally from the last one, sorted afresh
        only for the first pattern or one that is no successor (fewer entries)."""
        if self._lower is not None:
            try:
                self._lower.follow(pattern)
                return
            except ValueError:
                pass
        self._lower = LowerMatrix(pattern)

    def _cg(self, matvec, rhs, solved):
        """Conjugate gradient preconditioned by F, from the kept solutions' best combination
        (:meth:`SolutionHistory.start`; ``solved``: the pattern's solved-DOF flags)."""
        x, r = self.history.start(solved, matvec, rhs)
        bound = self.rtol * (np.linalg.norm(rhs) or 1.0)
        if np.linalg.norm(r) <= bound:
            return x, 0, True
        z = self._factor.solve(r)
        p = z.copy()
        rz = r @ z
        if not rz > 0:  # the updated factor is no longer definite
            return x, 0, False
        for it in range(1, self.max_iterations + 1):
            kp = matvec(p)
            curvature = p @ kp
            if not curvature > 0:  # K is not positive definite (or the preconditioner is not)
                return x, it, False
            alpha = rz / curvature
            x += alpha * p
            r -= alpha * kp
            if np.linalg.norm(r) <= bound:
                return x, it, True
            z = self._factor.solve(r)
            rz_new = r @ z
            p = z + (rz_new / rz) * p
            rz = rz_new
        return x, self.max_iterations, False
