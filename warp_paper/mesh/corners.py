"""Each node's triangle corners, kept between rebuilds: the lists the per-node gathers walk (the
fixed-order force sums, the solver's matrix-free K v).

A corner is 3 t + k, corner k of triangle t. The lists are a padded table (ELL): row v holds the
``count[v]`` corners of node v in ascending order, then -1. A rebuild changes a few triangles and
appends nodes and triangles, so only the rows of the nodes it touched are recomputed (from their
old triangles and the changed ones) and only those rows are uploaded; the table is rebuilt whole
(one radix sort) the first time, when a row outgrows the width, and when rows run out.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from warp_paper.kernels.mesh.scatter import scatter_corner_rows

__all__ = ["NodeCorners"]


class NodeCorners:
    """The corner table of one mesh on ``device``; :meth:`arrays` gives the device (count, table).

    count: host (capacity,) int32 corners per node; table: host (capacity, width) int32, row v
    the corners of node v then -1 (both None until :meth:`build`)."""

    def __init__(self, device: wp.Device):
        self.device = device
        self.node_count = 0
        self.count = None
        self.table = None
        self._dev = None  # device (count, table) with the host's capacity
        self.full_builds = 0

    @property
    def width(self) -> int:
        return 0 if self.table is None else self.table.shape[1]

    def build(self, tri_nodes: np.ndarray, node_count: int) -> None:
        """All rows from scratch (a stable sort of the corners by node)."""
        flat = np.asarray(tri_nodes, dtype=np.int64).reshape(-1)
        counts = np.bincount(flat, minlength=node_count).astype(np.int32)
        width = max(8, int(counts.max(initial=0)) + 4)
        capacity = max(16, node_count * 5 // 4)
        order = np.argsort(flat, kind="stable")  # ascending corner id within each node
        node = flat[order]
        start = np.zeros(node_count + 1, dtype=np.int64)
        np.cumsum(counts, out=start[1:])
        rank = np.arange(order.shape[0]) - start[node]
        self.table = np.full((capacity, width), -1, dtype=np.int32)
        self.table[node, rank] = order
        self.count = np.zeros(capacity, dtype=np.int32)
        self.count[:node_count] = counts
        self.node_count = node_count
        self.full_builds += 1
        self._upload_all()

    def update(self, tri_nodes: np.ndarray, node_count: int, changed_tris: np.ndarray,
               touched_nodes: np.ndarray) -> None:
        """Follow a rebuild that changed or appended ``changed_tris``; ``touched_nodes`` must hold
        every node whose triangles changed (the nodes of the changed triangles and the nodes the
        rebuild cut or split, which a renamed corner leaves)."""
        if self.table is None or node_count > self.table.shape[0]:
            self.build(tri_nodes, node_count)
            return
        changed = np.unique(np.asarray(changed_tris, dtype=np.int64))
        tri = tri_nodes  # indexed, never converted whole: an update costs the change, not the mesh
        rows_changed = tri[changed].astype(np.int64)
        nodes = np.unique(np.concatenate([rows_changed.reshape(-1), np.asarray(touched_nodes, dtype=np.int64)]))
        nodes = nodes[nodes < node_count]
        self.count[self.node_count:node_count] = 0
        self.node_count = node_count
        if nodes.size == 0:
            return
        # candidate (node, triangle) pairs: each node's old triangles and the changed triangles
        old = self.table[nodes]
        keep = old >= 0
        v_old = np.broadcast_to(nodes[:, None], old.shape)[keep]
        t_old = old[keep].astype(np.int64) // 3
        v_new, t_new = rows_changed.reshape(-1), np.repeat(changed, 3)
        inside = np.isin(v_new, nodes)
        v = np.concatenate([v_old, v_new[inside]])
        t = np.concatenate([t_old, t_new[inside]])
        key = np.unique(v * (tri.shape[0] + 1) + t)
        v, t = key // (tri.shape[0] + 1), key % (tri.shape[0] + 1)
        hit = tri[t].astype(np.int64) == v[:, None]
        on = hit.any(axis=1)  # a triangle that no longer has the node drops out
        v, corner = v[on], 3 * t[on] + np.argmax(hit[on], axis=1)
        order = np.lexsort((corner, v))
        v, corner = v[order], corner[order]
        row = np.searchsorted(nodes, v)
        counts = np.bincount(row, minlength=nodes.size).astype(np.int32)
        if counts.max(initial=0) > self.width:
            self.build(tri_nodes, node_count)
            return
        start = np.zeros(nodes.size + 1, dtype=np.int64)
        np.cumsum(counts, out=start[1:])
        block = np.full((nodes.size, self.width), -1, dtype=np.int32)
        block[row, np.arange(v.size) - start[row]] = corner
        self.table[nodes] = block
        self.count[nodes] = counts
        self._upload_rows(nodes, block, counts)

    def triangles_at(self, nodes: np.ndarray) -> np.ndarray:
        """The triangles with a corner at one of ``nodes``, ascending: those nodes' rows alone."""
        rows = self.table[np.asarray(nodes, dtype=np.int64)]
        return np.unique(rows[rows >= 0] // 3).astype(np.int64)

    # -- device mirror ------------------------------------------------------------------------
    def _upload_all(self) -> None:
        copy = not self.device.is_cpu  # on the CPU the device arrays wrap the host tables
        self._dev = (wp.array(self.count, dtype=wp.int32, device=self.device, copy=copy),
                     wp.array(self.table, dtype=wp.int32, device=self.device, copy=copy))

    def _upload_rows(self, nodes, block, counts) -> None:
        if self.device.is_cpu:  # the device arrays are the host tables
            return
        scatter_corner_rows(nodes, block, counts, self._dev[1], self._dev[0])

    def arrays(self) -> tuple:
        """Device (count (N,), table (N, width)) views of the current nodes."""
        n = self.node_count
        return self._dev[0][:n], self._dev[1][:n]

    def lists(self) -> list:
        """Host copy of every node's corner list (for checks)."""
        return [self.table[v, : self.count[v]].tolist() for v in range(self.node_count)]
