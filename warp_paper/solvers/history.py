"""The last few solutions of a run, followed through rebuilds, and CG's start made of them
(docs/method.md section 13.4).

Between two steps of paper mode the load and the positions change a little, so the new
displacement is close to a smooth continuation of the last ones. CG's start is the combination
of the last ``depth`` solutions that is best in K's energy norm: x0 = V c with V' K V c = V' b
(the Galerkin projection of the new system onto their span). It is never worse in that norm
than the last solution alone, which the span holds, and where the displacement follows the load
smoothly (a sheet that does not tear) it leaves CG little to do.

A rebuild appends nodes; each takes its sources' interpolated value in the newest solution
(:func:`appended_dof_map`), so both sides of a new crack start where the cut node was, and CG
starts from it alone until two solutions are kept again.
"""

from __future__ import annotations

from typing import Callable, Optional

import numpy as np
import scipy.sparse as sp

from ..model import NodeMap

__all__ = ["SolutionHistory", "appended_dof_map", "projected", "DEPTH"]

DEPTH = 3
"""Solutions kept: three span a displacement that follows the load linearly or quadratically."""
CUT = 1e-12
"""Directions of the Jacobi-scaled V' K V below this fraction of its largest eigenvalue are left
out. Successive solutions are nearly parallel: the eigenvalues are the squared relative sizes of
their differences (at grid 100, about 1e-3 for the first and 1e-10 for the second), above the
matrix's rounding (about 1e-15)."""


def appended_dof_map(node_map: NodeMap) -> sp.csr_matrix:
    """(2k, 2 N_old) CSR: the values of the 2k DOFs a rebuild appended (node-major, x then y) as
    combinations of the old DOFs: (1 - w) times the DOF of the same axis of the node's first
    source plus w times that of its second."""
    src, w = node_map.node_source, node_map.node_weight
    axis = np.array([0, 1])
    first, second = (2 * src[:, :1] + axis).reshape(-1), (2 * src[:, 1:] + axis).reshape(-1)
    rows = np.repeat(np.arange(first.shape[0]), 2)
    cols = np.stack([first, second], axis=1).reshape(-1)
    vals = np.stack([1.0 - np.repeat(w, 2), np.repeat(w, 2)], axis=1).reshape(-1)
    return sp.csr_matrix((vals, (rows, cols)), shape=(first.shape[0], 2 * node_map.old_node_count))


class SolutionHistory:
    """Up to ``depth`` solutions over every DOF of the mesh (2N, eliminated DOFs 0), newest last.

    A solver records each solution it returns (:meth:`record`), passes on each rebuild
    (:meth:`follow`) and asks for CG's start (:meth:`start`).
    """

    def __init__(self, depth: int = DEPTH):
        if depth < 1:
            raise ValueError(f"a solution history keeps at least one solution, not {depth}")
        self.depth = depth
        self.solutions: list[np.ndarray] = []

    def record(self, solved: np.ndarray, x: np.ndarray) -> None:
        """Keep the solution ``x`` of the DOFs flagged in ``solved`` (2N,) bool, dropping the oldest."""
        full = np.zeros(solved.shape[0])
        full[solved] = x
        self.solutions = [*self.solutions[1 - self.depth:], full] if self.depth > 1 else [full]

    def follow(self, node_map: NodeMap) -> None:
        """Carry the newest solution onto a rebuild's numbering: old DOFs keep their values, the
        appended ones take their sources' interpolated values. The older ones are dropped: a
        tear releases stress that no past solution holds, so after a rebuild the projection
        would cost its products for no iteration saved (docs/method.md section 13.4). So is a
        solution of another node count than the rebuild's old one (a rebuild missed)."""
        n_old = 2 * node_map.old_node_count
        kept = [h for h in self.solutions if h.shape[0] == n_old][-1:]
        if node_map.node_source.shape[0] and kept:
            # appended_dof_map(node_map) @ h bit for bit without building it: the sparse product's
            # sum starts from 0.0, which only turns a -0.0 into 0.0 (a copy's two entries are merged
            # into one, 1.0 h, and 1.0 h + 0.0 h is h)
            kept = [np.concatenate([h, 0.0 + node_map.appended(h.reshape(-1, 2)).reshape(-1)]) for h in kept]
        self.solutions = kept

    def start(self, solved: np.ndarray, matvec: Callable, rhs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """CG's start for K x = rhs over the DOFs ``solved`` flags (``matvec``: x -> K x): the
        K-optimal combination x0 of the kept solutions, and its residual rhs - K x0 (the products
        are the projection's, so CG needs no product of its own to begin). Zero without a kept
        solution of this mesh's size."""
        V = [h[solved] for h in self.solutions if h.shape[0] == solved.shape[0]]
        V = [v for v in V if np.any(v)]
        if not V:
            return np.zeros_like(rhs), rhs.copy()
        V = np.column_stack(V)
        KV = np.column_stack([matvec(V[:, j]) for j in range(V.shape[1])])
        c = projected(V.T @ KV, V.T @ rhs)
        if c is None:  # rounding left no usable direction: the last solution alone
            x = V[:, -1].copy()
            return x, rhs - KV[:, -1]
        return V @ c, rhs - KV @ c


def projected(G: np.ndarray, g: np.ndarray) -> Optional[np.ndarray]:
    """c with G c = g for the small symmetric positive (semi)definite G, over the directions of
    the Jacobi-scaled G above CUT of its largest eigenvalue; None when none is (or G is not finite)."""
    G = 0.5 * (G + G.T)
    if not (np.all(np.isfinite(G)) and np.all(np.diag(G) > 0)):  # K not positive definite on the span
        return None
    d = np.sqrt(np.diag(G))
    w, Q = np.linalg.eigh(G / np.outer(d, d))
    keep = w > CUT * w.max()
    if not keep.any():
        return None
    Q = Q[:, keep]
    return (Q @ ((Q.T @ (g / d)) / w[keep])) / d
