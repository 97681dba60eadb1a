"""The reduced stiffness system K_ff u_f = F_f - K_fp u_p (PAPER.md section 2).

A :class:`StiffnessPattern` is computed once per topology and constraint set: which DOFs are
solved for, the COO (row, col) of every kept entry of the lower triangle of K_ff, and the slot of
each triangle's entries in that COO list. The kernel then writes values straight into their slots,
so a step with unchanged topology does no host-side index work. Duplicate (row, col) pairs (an
edge shared by two triangles) are summed by the solver, as the paper's double-counted bars are.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from warp_paper.kernels.stiffness import BLOCK_PAIRS

__all__ = ["StiffnessPattern"]


@dataclass(eq=False)
class StiffnessPattern:
    """COO pattern of the reduced stiffness matrix.

    node_count: N. dof_free: (2N,) int64, the reduced index of each DOF or -1 when eliminated
    (fixed, or a node of a piece removed from the solve). free_count: reduced system size.
    rows, cols: (nnz,) int32 reduced indices with rows >= cols. slot: (M, 24) int32 COO index of
    entry (r, c) of block b at column 4 b + 2 r + c, -1 when dropped.
    """

    node_count: int
    dof_free: np.ndarray
    free_count: int
    rows: np.ndarray
    cols: np.ndarray
    slot: np.ndarray

    @classmethod
    def build(cls, tri_nodes: np.ndarray, node_solved: np.ndarray) -> "StiffnessPattern":
        """Pattern for triangles (M, 3) and the (N,) bool mask of nodes whose DOFs are solved for."""
        n = node_solved.shape[0]
        dof_solved = np.repeat(node_solved, 2)
        dof_free = np.full(2 * n, -1, dtype=np.int64)
        dof_free[dof_solved] = np.arange(int(dof_solved.sum()))
        r = np.array([0, 0, 1, 1])
        c = np.array([0, 1, 0, 1])
        ni = tri_nodes[:, BLOCK_PAIRS[:, 0]]  # (M, 6) node of the block's row
        nj = tri_nodes[:, BLOCK_PAIRS[:, 1]]
        grow = dof_free[2 * ni[:, :, None] + r]  # (M, 6, 4)
        gcol = dof_free[2 * nj[:, :, None] + c]
        diagonal = (BLOCK_PAIRS[:, 0] == BLOCK_PAIRS[:, 1])[None, :, None]
        keep = (grow >= 0) & (gcol >= 0) & ~(diagonal & (r < c)[None, None, :])
        keep = keep.reshape(len(tri_nodes), 24)
        grow, gcol = grow.reshape(-1, 24), gcol.reshape(-1, 24)
        slot = np.full(keep.shape, -1, dtype=np.int32)
        slot[keep] = np.arange(int(keep.sum()), dtype=np.int32)
        lo, hi = np.minimum(grow[keep], gcol[keep]), np.maximum(grow[keep], gcol[keep])
        return cls(n, dof_free, int(dof_solved.sum()), hi.astype(np.int32), lo.astype(np.int32), slot)

    @property
    def nnz(self) -> int:
        return int(self.rows.shape[0])

    def reduce(self, node_vector: np.ndarray) -> np.ndarray:
        """(N, 2) per-node vector -> (free_count,) reduced vector."""
        flat = node_vector.reshape(-1)
        out = np.zeros(self.free_count, dtype=flat.dtype)
        m = self.dof_free >= 0
        out[self.dof_free[m]] = flat[m]
        return out

    def expand(self, reduced: np.ndarray, fill: np.ndarray | None = None) -> np.ndarray:
        """(free_count,) reduced vector -> (N, 2), eliminated DOFs taken from ``fill`` (or 0)."""
        flat = np.zeros(2 * self.node_count) if fill is None else fill.reshape(-1).astype(np.float64).copy()
        m = self.dof_free >= 0
        flat[m] = reduced[self.dof_free[m]]
        return flat.reshape(-1, 2)

    @functools.cached_property
    def _csr_map(self):
        """Once per pattern: where each COO value lands in a CSR of the full symmetric matrix
        (duplicates kept as separate entries, which a product sums)."""
        off = np.flatnonzero(self.rows != self.cols)
        rows = np.concatenate([self.rows, self.cols[off]])
        cols = np.concatenate([self.cols, self.rows[off]])
        source = np.concatenate([np.arange(self.nnz), off])
        order = np.argsort(rows, kind="stable")  # a radix sort; column order within a row is free
        indptr = np.zeros(self.free_count + 1, dtype=np.int64)
        np.cumsum(np.bincount(rows, minlength=self.free_count), out=indptr[1:])
        return source[order], cols[order].astype(np.int32), indptr

    def to_scipy(self, values: np.ndarray):
        """The full symmetric reduced matrix as scipy CSR (for products, checks, the scipy solver).

        The CSR object is kept per pattern and refilled, so a call costs one gather of the values.
        """
        import scipy.sparse as sp

        source, indices, indptr = self._csr_map
        if getattr(self, "_csr", None) is None:
            n = self.free_count
            self._csr = sp.csr_matrix((values[source], indices, indptr), shape=(n, n))
        else:
            np.take(values, source, out=self._csr.data)
        return self._csr
