"""Plane geometry of triangle lists, shared by every layer: signed areas, orientation, edges.

The bottom of the package (it imports only NumPy), so that the model, the meshes and the
rebuild use one definition of each.
"""

from __future__ import annotations

import numpy as np

__all__ = ["signed_areas", "orientation", "orient_ccw", "edge_key", "directed_edges", "unique_edges",
           "node_edge_length", "node_edge_length_at"]


def signed_areas(node_position: np.ndarray, tri_nodes: np.ndarray) -> np.ndarray:
    """Signed area of each triangle (positive when counter-clockwise), shape (M,)."""
    a, b, c = (node_position[tri_nodes[:, k]] for k in range(3))
    return 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


def edge_key(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Order-independent int64 key of the undirected edges (a, b)."""
    lo = np.minimum(a, b).astype(np.int64)
    hi = np.maximum(a, b).astype(np.int64)
    return (hi << 32) | lo


def unique_edges(tri_nodes: np.ndarray) -> np.ndarray:
    """(E, 2) int32 undirected edges of a triangle list, each once: sorted pairs (lo, hi) in
    lexicographic order."""
    a, b = directed_edges(np.asarray(tri_nodes))
    lo = np.minimum(a, b).astype(np.int64)
    hi = np.maximum(a, b).astype(np.int64)
    key = np.unique((lo << 32) | hi)
    return np.stack([key >> 32, key & 0xFFFFFFFF], axis=1).astype(np.int32)


def directed_edges(tri_nodes: np.ndarray):
    """(a, b): the directed edges a -> b of every triangle, three per triangle in triangle order."""
    a = tri_nodes.reshape(-1)
    b = tri_nodes[:, [1, 2, 0]].reshape(-1)
    return a, b


def orientation(p: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """The sign of the turn p -> q -> r (1 counter-clockwise, -1 clockwise, 0 collinear) of
    points in the last axis (..., 2)."""
    cross = (q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1]) - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0])
    return np.sign(cross)


def orient_ccw(pos: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """A copy of the triangles ``tri`` with each clockwise one reversed (counter-clockwise at ``pos``)."""
    tri = np.array(tri, dtype=np.int32)
    neg = signed_areas(pos, tri) < 0
    tri[neg] = tri[neg][:, [0, 2, 1]]
    return tri


def node_edge_length(node_position: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """(N,) mean length of the undirected ``edges`` (E, 2) incident to each node [m] (0 for a node
    on none)."""
    n = node_position.shape[0]
    length = np.linalg.norm(node_position[edges[:, 0]] - node_position[edges[:, 1]], axis=1)
    total = np.bincount(edges.ravel(), weights=np.repeat(length, 2), minlength=n)
    count = np.bincount(edges.ravel(), minlength=n)
    return total / np.maximum(count, 1)


def node_edge_length_at(node_position: np.ndarray, tri_nodes: np.ndarray, corner_table: np.ndarray,
                        nodes: np.ndarray) -> np.ndarray:
    """:func:`node_edge_length` of ``nodes`` alone, bit for bit, from their triangles:
    ``corner_table`` (N, W) lists each node's corners 3 t + k, then -1 (the mesh's NodeCorners
    table). Costs the nodes' triangles, not the mesh's: their edges hold every edge at the nodes,
    once each and in the order :func:`unique_edges` gives the whole mesh's, so the same sums run in
    the same order (on the positions of the edges' ends alone)."""
    nodes = np.asarray(nodes, dtype=np.int64)
    rows = corner_table[nodes]
    edges = unique_edges(np.asarray(tri_nodes)[np.unique(rows[rows >= 0] // 3)])
    ends, local = np.unique(edges, return_inverse=True)
    return node_edge_length(node_position[ends], local.reshape(edges.shape))[np.searchsorted(ends, nodes)]
