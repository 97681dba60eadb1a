"""Local refinement of a triangle mesh by newest-vertex bisection (docs/method.md section 17).

The material criterion reads the stress intensity factors from a solve on a copy of the sheet's
mesh refined around every crack tip: a constant-strain triangle is too stiff next to a tip, and
its solution under-estimates K by several percent when the tip's elements are as large as the
crack. The copy keeps every node of the sheet (same indices) and appends edge midpoints, so loads,
fixed DOFs and prescribed displacements carry over node by node.

Newest-vertex bisection (Mitchell 1991; Chen's closure algorithm): each triangle (v0, v1, v2)
has the refinement edge v1-v2 opposite its newest vertex v0, at first its longest edge. Bisecting
it at the midpoint p gives (p, v0, v1) and (p, v2, v0), whose refinement edges are the parent's
two other edges. Before bisecting, every triangle that has a marked edge marks its refinement edge
too (the closure), so the result is conforming, and the angles stay bounded whatever the number of
levels. Only triangles near the centres are refined; the refinement works on a patch of the mesh
and grows the patch where the closure would reach its rim.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["RefinedMesh", "refine_near"]


@dataclass(frozen=True)
class RefinedMesh:
    """A mesh refined near given points; its first ``old_node_count`` nodes are the input's.

    node_position: (N', 2) float64 [m]. tri_nodes: (M', 3) int32, counter-clockwise.
    node_source: (N' - N, 2) int64, the two nodes whose midpoint each appended node is (either may
    be an appended node listed before it).
    """

    node_position: np.ndarray
    tri_nodes: np.ndarray
    node_source: np.ndarray
    old_node_count: int

    def appended(self, node_values: np.ndarray, combine=None) -> np.ndarray:
        """Values of every node: ``node_values`` (N, ...) of the input's nodes, and for each appended
        node ``combine(a, b)`` of its two sources' values (their mean by default), in order."""
        n, k = self.old_node_count, self.node_source.shape[0]
        out = np.zeros((n + k,) + node_values.shape[1:], dtype=node_values.dtype)
        out[:n] = node_values
        a, b = self.node_source[:, 0], self.node_source[:, 1]
        done = np.zeros(n + k, dtype=bool)
        done[:n] = True
        pending = np.arange(k)
        while pending.size:  # a node is ready once its sources are: one vectorised pass per generation
            ready = pending[done[a[pending]] & done[b[pending]]]
            va, vb = out[a[ready]], out[b[ready]]
            out[n + ready] = 0.5 * (va + vb) if combine is None else combine(va, vb)
            done[n + ready] = True
            pending = pending[~done[n + pending]]
        return out


def _edge_key(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    lo, hi = np.minimum(a, b).astype(np.int64), np.maximum(a, b).astype(np.int64)
    return (hi << 32) | lo


def _label(position: np.ndarray, tri: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """Rotate each triangle so that its refinement edge (v1, v2) is its longest edge. Ties (an
    equilateral lattice) go to the edge nearest a centre, then to the edge with the higher
    midpoint, then to the edge farther from the centres' centroid, so that the mirror image of a
    mesh and its centres about a vertical line is refined as the mirror image."""
    x = position[tri]
    length = np.stack([np.linalg.norm(x[:, (k + 2) % 3] - x[:, (k + 1) % 3], axis=1) for k in range(3)], axis=1)
    mid = np.stack([0.5 * (x[:, (k + 1) % 3] + x[:, (k + 2) % 3]) for k in range(3)], axis=1)  # (M, 3, 2)
    near = np.min(np.linalg.norm(mid[:, :, None, :] - centre[None, None, :, :], axis=3), axis=2)
    # An edge pair symmetric about a vertical line through its centre ties in both: the one
    # farther from the centres' centroid wins (the centroid lies on the mirror line of a mirrored pair).
    far = np.linalg.norm(mid - centre.mean(axis=0), axis=2)
    tol = 1e-9 * length.max(axis=1)
    best = np.zeros(len(tri), dtype=np.int64)
    rows = np.arange(len(tri))
    for k in (1, 2):
        keys = [(length[:, k] - length[rows, best]), -(near[:, k] - near[rows, best]),
                mid[:, k, 1] - mid[rows, best, 1], far[:, k] - far[rows, best]]
        better, undecided = np.zeros(len(tri), bool), np.ones(len(tri), bool)
        for key in keys:  # lexicographic: the first key that differs decides
            better |= undecided & (key > tol)
            undecided &= np.abs(key) <= tol
        best = np.where(better, k, best)
    order = (np.arange(3)[None, :] + best[:, None]) % 3
    return np.take_along_axis(tri, order, axis=1)


def _bisect(position: np.ndarray, tri: np.ndarray, marked: np.ndarray, source: list):
    """One newest-vertex bisection of the triangles ``marked`` (with closure). Returns (positions
    with the new nodes appended, the new triangles); appends the new nodes' sources to ``source``."""
    base = _edge_key(tri[:, 1], tri[:, 2])
    e01, e20 = _edge_key(tri[:, 0], tri[:, 1]), _edge_key(tri[:, 2], tri[:, 0])
    mark = np.unique(base[marked])
    while True:  # closure: a triangle with a marked edge marks its refinement edge
        need = (np.isin(e01, mark) | np.isin(e20, mark)) & ~np.isin(base, mark)
        if not need.any():
            break
        mark = np.union1d(mark, base[need])
    known, midpoint = np.zeros(0, np.int64), np.zeros(0, np.int64)  # edges split so far, their midpoints
    while True:
        base = _edge_key(tri[:, 1], tri[:, 2])
        split = np.flatnonzero(np.isin(base, mark))
        if split.size == 0:
            return position, tri
        keys, first = np.unique(base[split], return_index=True)
        new = ~np.isin(keys, known)
        v1, v2 = tri[split[first[new]], 1], tri[split[first[new]], 2]
        start = position.shape[0]
        position = np.concatenate([position, 0.5 * (position[v1] + position[v2])])
        source.extend(zip(v1.tolist(), v2.tolist()))
        known = np.concatenate([known, keys[new]])
        midpoint = np.concatenate([midpoint, np.arange(start, position.shape[0])])
        order = np.argsort(known)
        p = midpoint[order][np.searchsorted(known[order], base[split])].astype(tri.dtype)
        v0, v1, v2 = tri[split, 0], tri[split, 1], tri[split, 2]
        tri = tri.copy()
        tri[split] = np.column_stack([p, v0, v1])
        tri = np.vstack([tri, np.column_stack([p, v2, v0])])


def refine_near(node_position: np.ndarray, tri_nodes: np.ndarray, centre: np.ndarray, radius: np.ndarray,
                levels: int | None = None) -> RefinedMesh:
    """Refine around each centre (K, 2). At level k the triangles with a node within radius[:, k]
    of a centre are bisected twice (halving their size); a radius of 0 skips that centre's level.
    radius: (K, L) [m]; or (K,) with ``levels``, meaning radius * 2^-k for k < levels."""
    centre = np.asarray(centre, dtype=np.float64).reshape(-1, 2)
    radius = np.asarray(radius, dtype=np.float64)
    if radius.ndim == 1:
        radius = radius[:, None] * 0.5 ** np.arange(levels or 0)[None, :]
    n = node_position.shape[0]
    if centre.shape[0] == 0 or radius.shape[1] == 0:
        return RefinedMesh(node_position, tri_nodes, np.zeros((0, 2), np.int64), n)
    patch_radius = 2.5 * radius.max(axis=1)
    while True:
        result = _refine_patch(node_position, tri_nodes, centre, radius, patch_radius)
        if result is not None:
            return result
        patch_radius = 2.0 * patch_radius


def _tri_distance(node_position: np.ndarray, tri_nodes: np.ndarray, centre: np.ndarray, radius: np.ndarray):
    """(M,) bool triangles with a node within ``radius`` of its centre, for any centre. A node at
    the radius to rounding counts as within, so that mirror images are marked alike."""
    d = np.linalg.norm(node_position[tri_nodes][:, :, None, :] - centre[None, None, :, :], axis=3)  # (M, 3, K)
    return (d < radius[None, None, :] * (1.0 + 1e-9)).any(axis=(1, 2))


def _refine_patch(node_position, tri_nodes, centre, radius, patch_radius):
    """The refinement done on the patch of triangles within ``patch_radius``, or None where the
    closure would bisect an edge the patch shares with the rest of the mesh."""
    inside = _tri_distance(node_position, tri_nodes, centre, patch_radius)
    patch = tri_nodes[inside].astype(np.int64)
    rest = tri_nodes[~inside]
    rest_edges = np.unique(np.concatenate([_edge_key(rest[:, k], rest[:, (k + 1) % 3]) for k in range(3)]))
    position = np.asarray(node_position, dtype=np.float64)
    source: list = []
    tri = _label(node_position, patch, centre)
    edges = lambda t: np.concatenate([_edge_key(t[:, k], t[:, (k + 1) % 3]) for k in range(3)])  # noqa: E731
    for k in range(radius.shape[1]):
        for _ in range(2):
            marked = _tri_distance(position, tri, centre, radius[:, k])
            if not marked.any():
                continue
            before = edges(tri)
            position, tri = _bisect(position, tri, marked, source)
            if np.isin(np.setdiff1d(before, edges(tri)), rest_edges).any():
                return None  # a rim edge was split: refine a larger patch
    out = np.vstack([rest.astype(np.int64), tri]).astype(np.int32)
    return RefinedMesh(position, out, np.array(source, dtype=np.int64).reshape(-1, 2), node_position.shape[0])
