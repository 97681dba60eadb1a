"""Connected pieces of the sheet, followed through rebuilds without a global search.

A rebuild can only split a piece, never join two, and only where it cut. So after a rebuild
every new node takes its source's piece, and a breadth-first search from one node of the cut
checks that the other nodes it touched are still reachable: around a crack tip the two sides of a
cut meet within a few rings of triangles, so the search stops early. Only when it cannot reach
them all (the cut separated the piece) or grows past ``limit`` nodes are the pieces labelled anew
with a global connected-components pass.
"""

from __future__ import annotations

import numpy as np

__all__ = ["follow_rebuild"]


def follow_rebuild(labels: np.ndarray, node_source: np.ndarray, seeds: np.ndarray, tri_nodes: np.ndarray,
                   corner_count: np.ndarray, corner_table: np.ndarray, limit: int = 20000):
    """The (N,) piece labels after a rebuild, or None when they must be recomputed globally.

    labels: the (N_old,) labels before the rebuild; node_source: (K, 2) sources of the K appended
    nodes (warp_paper.model.NodeMap); seeds: every node whose triangles the rebuild changed;
    corner_count / corner_table: the node-to-corner table of the rebuilt mesh (warp_paper.mesh.corners).
    """
    n = corner_count.shape[0]
    new = labels[np.asarray(node_source, dtype=np.int64)[:, 0]] if len(node_source) else labels[:0]
    out = np.concatenate([labels, new]).astype(np.int32)
    if out.shape[0] != n:
        return None
    seeds = np.unique(np.asarray(seeds, dtype=np.int64))
    seeds = seeds[seeds < n]
    if seeds.size <= 1:
        return out
    visited = np.zeros(n, dtype=bool)
    frontier = seeds[:1]
    visited[frontier] = True
    seen = 1
    while frontier.size and seen <= limit:
        rows = corner_table[frontier]
        tris = rows[rows >= 0] // 3
        nbrs = np.unique(tri_nodes[tris].reshape(-1))
        frontier = nbrs[~visited[nbrs]]
        visited[frontier] = True
        seen += frontier.size
        if visited[seeds].all():
            return out
    return None
