"""The :class:`Mesh` value object: rest positions and counter-clockwise triangles, validated on
construction by :func:`check_mesh` (docs/method.md section 2)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import MeshError
from ..geometry import directed_edges, edge_key, signed_areas

__all__ = ["Mesh", "check_mesh", "MAX_COORDINATE"]


MAX_COORDINATE = 1.0e6
"""Largest |coordinate| of a sheet [m]. Far inside float64's range, so that products of
coordinates (areas, the Triangle library's predicates) never overflow; beyond it a mesh is refused
by name instead of failing later as a degenerate triangle."""


@dataclass(frozen=True, eq=False)
class Mesh:
    """A validated 2D triangle mesh.

    node_position: (N, 2) float64, rest positions [m].
    tri_nodes: (M, 3) int32, counter-clockwise node indices.
    """

    node_position: np.ndarray
    tri_nodes: np.ndarray

    def __post_init__(self):
        pos = np.ascontiguousarray(self.node_position, dtype=np.float64)
        tri = np.asarray(self.tri_nodes)
        if pos.ndim != 2 or pos.shape[1] != 2:
            raise MeshError(f"node_position must have shape (N, 2), got {pos.shape}")
        if tri.ndim != 2 or tri.shape[1] != 3 or tri.shape[0] == 0:
            raise MeshError(f"tri_nodes must have shape (M, 3) with M > 0, got {tri.shape}")
        if not np.issubdtype(tri.dtype, np.integer):
            raise MeshError(f"tri_nodes must be integers, got dtype {tri.dtype}")
        tri = np.ascontiguousarray(tri, dtype=np.int32)
        object.__setattr__(self, "node_position", pos)
        object.__setattr__(self, "tri_nodes", tri)
        check_mesh(pos, tri)

    @property
    def node_count(self) -> int:
        return self.node_position.shape[0]

    @property
    def tri_count(self) -> int:
        return self.tri_nodes.shape[0]

    def boundary_edges(self) -> tuple[np.ndarray, np.ndarray]:
        """(a, b) int32 node arrays of the directed triangle edges a -> b used by one triangle only
        (outer boundary, holes, slits), in triangle order."""
        a, b = directed_edges(self.tri_nodes)
        _, inverse, counts = np.unique(edge_key(a, b), return_inverse=True, return_counts=True)
        once = counts[inverse] == 1
        return a[once], b[once]

    def boundary_nodes(self) -> np.ndarray:
        """Indices of the nodes on a boundary edge (outer boundary, holes, slits)."""
        a, b = self.boundary_edges()
        return np.unique(np.concatenate([a, b]))

    def transformed(self, matrix: np.ndarray, offset=(0.0, 0.0)) -> "Mesh":
        """A new mesh with positions x -> matrix @ x + offset (orientation-preserving only)."""
        matrix = np.asarray(matrix, dtype=np.float64)
        if np.linalg.det(matrix) <= 0:
            raise MeshError("transform must preserve orientation (det > 0)")
        return Mesh(self.node_position @ matrix.T + np.asarray(offset), self.tri_nodes)


def check_mesh(node_position: np.ndarray, tri_nodes: np.ndarray) -> None:
    """Raise :class:`MeshError` naming the first problem found, or return None."""
    n = node_position.shape[0]
    if not np.all(np.isfinite(node_position)):
        bad = int(np.flatnonzero(~np.isfinite(node_position).all(axis=1))[0])
        raise MeshError(f"node {bad} has a non-finite position {node_position[bad].tolist()}")
    far = np.flatnonzero(np.abs(node_position).max(axis=1) > MAX_COORDINATE)
    if far.size:
        raise MeshError(f"node {int(far[0])} lies at {node_position[far[0]].tolist()}, beyond the "
                        f"+-{MAX_COORDINATE:g} m a sheet may span")
    if tri_nodes.min() < 0 or tri_nodes.max() >= n:
        raise MeshError(f"tri_nodes index out of range [0, {n}): min {tri_nodes.min()}, max {tri_nodes.max()}")
    t = np.sort(tri_nodes, axis=1)
    rep = np.flatnonzero((t[:, 0] == t[:, 1]) | (t[:, 1] == t[:, 2]))
    if rep.size:
        raise MeshError(f"triangle {int(rep[0])} repeats a node: {tri_nodes[rep[0]].tolist()}")
    area = signed_areas(node_position, tri_nodes)
    scale = np.ptp(node_position, axis=0).max() ** 2
    tiny = np.flatnonzero(np.abs(area) <= 1e-14 * scale)
    if tiny.size:
        raise MeshError(f"triangle {int(tiny[0])} is degenerate (area {area[tiny[0]]:.3g})")
    inv = np.flatnonzero(area < 0)
    if inv.size:
        raise MeshError(f"triangle {int(inv[0])} is inverted (clockwise, area {area[inv[0]]:.3g})")
    _, first, counts = np.unique(t, axis=0, return_index=True, return_counts=True)
    if (counts > 1).any():
        raise MeshError(f"triangle {int(first[counts > 1][0])} appears more than once")
    a, b = directed_edges(tri_nodes)
    directed = (a.astype(np.int64) << 32) | b
    _, dcount = np.unique(directed, return_counts=True)
    if (dcount > 1).any():
        raise MeshError("non-manifold mesh: an edge is used twice in the same direction "
                        "(more than two triangles on an edge, or inconsistent orientation)")
    used = np.zeros(n, dtype=bool)
    used[tri_nodes.reshape(-1)] = True
    if not used.all():
        raise MeshError(f"node {int(np.flatnonzero(~used)[0])} belongs to no triangle")
    _check_vertex_fans(tri_nodes, n)


def _check_vertex_fans(tri_nodes: np.ndarray, n: int) -> None:
    """Each node's triangles must form one fan (no bow-tie vertices)."""
    m = tri_nodes.shape[0]
    corner_node = tri_nodes.reshape(-1)
    # Around node v, the corner of triangle t links to the corner of the triangle across edge (v, next).
    nxt = tri_nodes[:, [1, 2, 0]].reshape(-1)
    prv = tri_nodes[:, [2, 0, 1]].reshape(-1)
    out_key = (corner_node.astype(np.int64) << 32) | nxt
    # The triangle across edge (v, nxt) of t sees that edge as (prv, v): match (v, nxt) with (v, prv).
    in_key = (corner_node.astype(np.int64) << 32) | prv
    order = np.argsort(in_key)
    pos = np.searchsorted(in_key[order], out_key)
    pos = np.minimum(pos, in_key.size - 1)
    hit = in_key[order][pos] == out_key
    # Union corners around each node: each node's corners form chains; count components per node.
    parent = np.arange(3 * m)
    src = np.flatnonzero(hit)
    dst = order[pos[hit]]
    parent = _union_find(parent, src, dst)
    roots = parent[np.arange(3 * m)]
    comps = np.unique(np.stack([corner_node, roots], axis=1), axis=0)[:, 0]
    count = np.bincount(comps, minlength=n)
    bad = np.flatnonzero(count > 1)
    if bad.size:
        raise MeshError(f"node {int(bad[0])} joins {int(count[bad[0]])} separate fans of triangles "
                        "(a bow-tie vertex); split it or remove a triangle")


def _union_find(parent: np.ndarray, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Vectorised union-find by repeated min-label propagation; returns each item's root label."""
    label = parent.copy()
    while True:
        lo = np.minimum(label[src], label[dst])
        changed = False
        for idx in (src, dst):
            before = label[idx]
            np.minimum.at(label, idx, lo)
            changed |= bool((label[idx] != before).any())
        label = label[label]  # pointer jumping
        if not changed:
            return label
