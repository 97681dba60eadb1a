"""The reduced stiffness system K_ff u_f = F_f - K_fp u_p (docs/method.md section 2).

Layout: every triangle owns 24 consecutive COO entries, entry 24 t + 4 b + 2 r + c holding
(r, c) of its block b (:data:`~warp_paper.kernels.fem.stiffness.BLOCK_PAIRS`), stored in the lower
triangle (row >= col) of K_ff. An entry that is dropped (an eliminated DOF, or the upper half of
a diagonal block) points at (0, 0) and the kernel writes 0 there. Duplicate (row, col) pairs
(an edge shared by two triangles) are summed by the solver, as the paper's double-counted bars
are. Because a triangle's entries depend only on its own nodes, a rebuild that keeps the reduced
numbering of the old DOFs updates just the triangles it changed or appended (:meth:`updated`).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Optional

import numpy as np

from warp_paper.kernels.fem.stiffness import BLOCK_PAIRS

if TYPE_CHECKING:
    from scipy.sparse import csr_matrix

__all__ = ["StiffnessPattern", "PatternBuffers", "ENTRIES_PER_TRI"]

ENTRIES_PER_TRI = 24
FILL_CHUNK = 65536
"""Triangles whose entries StiffnessPattern writes in one pass (its temporaries' bound)."""
_R = np.array([0, 0, 1, 1])
_C = np.array([0, 1, 0, 1])
_UPPER_OF_DIAGONAL = ((BLOCK_PAIRS[:, 0] == BLOCK_PAIRS[:, 1])[:, None] & (_R < _C)[None, :]).reshape(-1)
_SERIALS = itertools.count()


@dataclass(eq=False)
class PatternBuffers:
    """The arrays a pattern's rows, cols, dof_free and solved are views of, with spare capacity."""

    rows: np.ndarray
    cols: np.ndarray
    dof_free: np.ndarray
    solved: np.ndarray


@dataclass(eq=False)
class StiffnessPattern:
    """COO pattern of the reduced stiffness matrix.

    node_count: N. dof_free: (2N,) int32, the reduced index of each DOF or -1 when eliminated
    (fixed, or a node of a piece removed from the solve). free_count: reduced system size.
    rows, cols: (24 M,) int32 reduced indices, rows >= cols ((0, 0) for dropped entries).
    solved: (2N,) bool, dof_free >= 0; the reduced indices ascend with the full ones, so the
    reduced vector is the full one at these DOFs, in order. All four are views of buffers with
    spare capacity, so :meth:`updated` appends without copying.

    serial: a number no other pattern of the process has. parent, rewritten: for a pattern made by
    :meth:`updated`, its predecessor's serial and the entries below the predecessor's nnz that it
    wrote anew (those of the changed triangles; every other entry of that range is the
    predecessor's), so that a follower of the predecessor finds the change without comparing
    every entry; None for a pattern built afresh.
    """

    node_count: int
    dof_free: np.ndarray
    free_count: int
    rows: np.ndarray
    cols: np.ndarray
    buffers: Optional[PatternBuffers] = field(default=None, repr=False)
    solved: np.ndarray = field(default=None, repr=False)
    _csr: Optional[csr_matrix] = field(default=None, init=False, repr=False)  # scipy CSR of the pattern, made once
    _csr_source: Optional[np.ndarray] = field(default=None, init=False, repr=False)  # its entries' COO index
    serial: int = field(default_factory=lambda: next(_SERIALS), init=False, repr=False)
    parent: Optional[int] = field(default=None, init=False, repr=False)
    rewritten: Optional[np.ndarray] = field(default=None, init=False, repr=False)

    def __post_init__(self):
        if self.solved is None:
            self.solved = self.dof_free >= 0

    @staticmethod
    def _dofs(dof_solved: np.ndarray, capacity: int):
        """(dof_free, solved) buffers of ``capacity`` DOFs with the first 2N filled, and the free count."""
        n = dof_solved.shape[0]
        solved = np.zeros(capacity, dtype=bool)
        solved[:n] = dof_solved
        free = int(np.count_nonzero(solved[:n]))
        dof_free = np.full(capacity, -1, dtype=np.int32)
        dof_free[:n][solved[:n]] = np.arange(free, dtype=np.int32)
        return dof_free, solved, free

    @classmethod
    def build(cls, tri_nodes: np.ndarray, node_solved: np.ndarray) -> "StiffnessPattern":
        """Pattern for triangles (M, 3) and the mask of what is solved for: (N,) bool per node
        (both DOFs), or (N, 2) bool per DOF (a roller solves one of its node's two DOFs)."""
        dof_solved = _dof_mask(node_solved)
        n_dofs = dof_solved.shape[0]
        dof_free, solved, free = cls._dofs(dof_solved, max(16, n_dofs * 5 // 4))
        capacity = max(16, len(tri_nodes) * 5 // 4) * ENTRIES_PER_TRI
        rows, cols = np.zeros(capacity, np.int32), np.zeros(capacity, np.int32)
        n = len(tri_nodes) * ENTRIES_PER_TRI
        pattern = cls(n_dofs // 2, dof_free[:n_dofs], free, rows[:n], cols[:n],
                      PatternBuffers(rows, cols, dof_free, solved),
                      solved[:n_dofs])
        pattern._fill(tri_nodes, np.arange(len(tri_nodes)))
        return pattern

    def updated(self, tri_nodes: np.ndarray, node_solved: np.ndarray, changed: np.ndarray,
                appended_only: bool = False) -> "StiffnessPattern":
        """The pattern after a rebuild that changed or appended the triangles ``changed``
        (``node_solved`` as in :meth:`build`; with ``appended_only``, the flags of the nodes
        appended since this pattern alone, the caller vouching that the old nodes keep theirs).

        Incremental (the cost of the change) when every old node keeps its solved flag, as when a
        rebuild only appends nodes: the old DOFs keep their reduced indices and the appended ones
        number on from free_count. A full build otherwise. This pattern's buffers are reused (a
        pattern has one successor).
        """
        dof_solved = _dof_mask(node_solved)
        n_old = self.node_count
        if appended_only:
            n_new, tail = n_old + dof_solved.shape[0] // 2, dof_solved
        else:
            n_new, tail = dof_solved.shape[0] // 2, dof_solved[2 * n_old:]
            if n_new < n_old or not np.array_equal(dof_solved[: 2 * n_old], self.solved[: 2 * n_old]):
                return self.build(tri_nodes, dof_solved.reshape(-1, 2))
        held = self.buffers
        rows, cols, dof_buf, solved_buf = held.rows, held.cols, held.dof_free, held.solved
        if dof_buf.shape[0] < 2 * n_new:
            grow = max(2 * n_new, dof_buf.shape[0] * 3 // 2)
            dof_buf, solved_buf = np.resize(dof_buf, grow), np.resize(solved_buf, grow)
        k = int(np.count_nonzero(tail))
        solved_buf[2 * n_old: 2 * n_new] = tail
        dof_buf[2 * n_old: 2 * n_new] = -1
        dof_buf[2 * n_old: 2 * n_new][tail] = np.arange(self.free_count, self.free_count + k, dtype=np.int32)
        n = len(tri_nodes) * ENTRIES_PER_TRI
        if rows.shape[0] < n:
            grow = max(n, rows.shape[0] * 3 // 2)
            rows, cols = np.resize(rows, grow), np.resize(cols, grow)
        pattern = StiffnessPattern(n_new, dof_buf[: 2 * n_new], self.free_count + k, rows[:n], cols[:n],
                                   PatternBuffers(rows, cols, dof_buf, solved_buf), solved_buf[: 2 * n_new])
        changed = np.asarray(changed, dtype=np.int64)
        pattern._fill(tri_nodes, changed)
        old = changed[changed < self.nnz // ENTRIES_PER_TRI]
        pattern.parent = self.serial
        pattern.rewritten = (old[:, None] * ENTRIES_PER_TRI + np.arange(ENTRIES_PER_TRI)).reshape(-1)
        return pattern

    def _fill(self, tri_nodes: np.ndarray, tris: np.ndarray) -> None:
        """Write the entries of the triangles ``tris``, FILL_CHUNK triangles at a time: the index
        arithmetic's temporaries (about 700 B a triangle) then stay a few tens of MB, where a
        whole 1e6-triangle sheet at once peaked 0.64 GB above the pattern it was building."""
        for start in range(0, tris.size, FILL_CHUNK):
            self._fill_chunk(tri_nodes, tris[start:start + FILL_CHUNK])

    def _fill_chunk(self, tri_nodes: np.ndarray, tris: np.ndarray) -> None:
        t = tri_nodes[tris]
        ni, nj = t[:, BLOCK_PAIRS[:, 0]], t[:, BLOCK_PAIRS[:, 1]]  # (k, 6)
        grow = self.dof_free[2 * ni[:, :, None] + _R].reshape(-1, ENTRIES_PER_TRI)
        gcol = self.dof_free[2 * nj[:, :, None] + _C].reshape(-1, ENTRIES_PER_TRI)
        keep = (grow >= 0) & (gcol >= 0) & ~_UPPER_OF_DIAGONAL
        at = (tris[:, None] * ENTRIES_PER_TRI + np.arange(ENTRIES_PER_TRI)).reshape(-1)
        self.rows[at] = np.where(keep, np.maximum(grow, gcol), 0).reshape(-1)
        self.cols[at] = np.where(keep, np.minimum(grow, gcol), 0).reshape(-1)

    @property
    def nnz(self) -> int:
        return int(self.rows.shape[0])

    def reduce(self, node_vector: np.ndarray) -> np.ndarray:
        """(N, 2) per-node vector -> (free_count,) reduced vector (a copy)."""
        return node_vector.reshape(-1)[self.solved]

    def expand(self, reduced: np.ndarray, fill: np.ndarray | None = None) -> np.ndarray:
        """(free_count,) reduced vector -> (N, 2), eliminated DOFs taken from ``fill`` (or 0)."""
        flat = np.zeros(2 * self.node_count) if fill is None else fill.reshape(-1).astype(np.float64)
        flat[self.solved] = reduced
        return flat.reshape(-1, 2)

    def submatrix(self, values: np.ndarray, dofs: np.ndarray, tris: np.ndarray | None = None,
                  values_of_tris: bool = False) -> np.ndarray:
        """Dense symmetric K_ff[dofs, dofs] for a small index set: one pass over the entries, or
        over the entries of ``tris`` alone when given (they must hold every triangle of the dofs'
        nodes, e.g. LinearSystem.triangles_changed_since). With ``values_of_tris``, ``values`` holds the
        entries of ``tris`` alone, in their order (LinearSystem.triangle_values), not every entry."""
        rows, cols, vals = self.rows, self.cols, values
        if tris is not None:
            at = (np.asarray(tris, dtype=np.int64)[:, None] * ENTRIES_PER_TRI + np.arange(ENTRIES_PER_TRI)).reshape(-1)
            rows, cols = rows[at], cols[at]
            vals = values if values_of_tris else values[at]
        elif values_of_tris:
            raise ValueError("values_of_tris needs the triangles (tris)")
        where = np.full(self.free_count, -1, dtype=np.int64)
        where[dofs] = np.arange(len(dofs))
        r, c = where[rows], where[cols]
        m = (r >= 0) & (c >= 0)
        out = np.zeros((len(dofs), len(dofs)))
        np.add.at(out, (r[m], c[m]), vals[m])
        off = m & (rows != cols)
        np.add.at(out, (c[off], r[off]), vals[off])
        return out

    def to_scipy(self, values: np.ndarray):
        """The full symmetric reduced matrix as scipy CSR (duplicates kept as separate entries,
        which products and ``toarray`` sum). The CSR structure is computed once per pattern, so
        a later call costs one gather of the values."""
        import scipy.sparse as sp

        if self._csr is None:
            off = np.flatnonzero(self.rows != self.cols)
            rows = np.concatenate([self.rows, self.cols[off]])
            order = np.argsort(rows, kind="stable")  # a radix sort; column order within a row is free
            self._csr_source = np.concatenate([np.arange(self.nnz), off])[order]
            indices = np.concatenate([self.cols, self.rows[off]])[order]
            indptr = np.zeros(self.free_count + 1, dtype=np.int64)
            np.cumsum(np.bincount(rows, minlength=self.free_count), out=indptr[1:])
            n = self.free_count
            self._csr = sp.csr_matrix((values[self._csr_source], indices, indptr), shape=(n, n))
        else:
            np.take(values, self._csr_source, out=self._csr.data)
        return self._csr

    def summed(self, values: np.ndarray):
        """The full symmetric reduced matrix as scipy CSR with its duplicates summed, built afresh
        and not kept (the multigrid set-up's matrix). It never holds more than the COO entries
        once, where :meth:`to_scipy`'s cached structure holds them with their mirror images: at
        1e6 triangles 0.36 GB at the peak instead of 1.8 GB, and 0.1 GB kept instead of 0.9."""
        import scipy.sparse as sp

        n = self.free_count
        stored = sp.coo_matrix((values, (self.rows, self.cols)), shape=(n, n)).tocsr()  # sums duplicates
        full = (stored + stored.T).tocsr()  # each pair once from either orientation, the diagonal twice
        full.setdiag(full.diagonal() - stored.diagonal())  # 2 d - d is d exactly
        full.sort_indices()
        # The sum's arrays are views of buffers sized for both operands' entries (scipy trims them
        # only below half): copies of the entries alone, 75 MiB less at 1e6 triangles
        return sp.csr_matrix((full.data.copy(), full.indices.copy(), full.indptr.copy()), shape=full.shape)


def _dof_mask(solved: np.ndarray) -> np.ndarray:
    """(2N,) bool DOF mask of a (N,) node mask (both DOFs) or a (N, 2) DOF mask (rollers)."""
    solved = np.asarray(solved, dtype=bool)
    return np.repeat(solved, 2) if solved.ndim == 1 else solved.reshape(-1)
