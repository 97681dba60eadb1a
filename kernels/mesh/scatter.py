"""Row scatters that bring a device copy of a mesh table up to date after a rebuild: only the
rows the rebuild changed are uploaded and written in place, so the update costs the change, not
the mesh."""

import numpy as np
import warp as wp

__all__ = ["scatter_tri_rows", "scatter_corner_rows"]


@wp.kernel
def _scatter_rows(rows: wp.array(dtype=wp.int32), values: wp.array2d(dtype=wp.int32), out: wp.array2d(dtype=wp.int32)):
    i = wp.tid()
    for k in range(3):
        out[rows[i], k] = values[i, k]


@wp.kernel
def _scatter_table_rows(rows: wp.array(dtype=wp.int32), table_rows: wp.array2d(dtype=wp.int32),
                        row_counts: wp.array(dtype=wp.int32), table: wp.array2d(dtype=wp.int32),
                        count: wp.array(dtype=wp.int32)):
    i = wp.tid()
    r = rows[i]
    for c in range(table.shape[1]):
        table[r, c] = table_rows[i, c]
    count[r] = row_counts[i]


def scatter_tri_rows(rows: np.ndarray, tri_rows: np.ndarray, out: wp.array) -> None:
    """out[rows[i]] = tri_rows[i] for the (k, 3) int32 host rows ``tri_rows``; ``out``: a device
    (capacity, 3) int32 triangle list."""
    device = out.device
    wp.launch(_scatter_rows, dim=len(rows), device=device,
              inputs=[wp.array(rows, dtype=wp.int32, device=device),
                      wp.array(np.ascontiguousarray(tri_rows, dtype=np.int32), dtype=wp.int32, device=device), out])


def scatter_corner_rows(nodes: np.ndarray, block: np.ndarray, counts: np.ndarray, table: wp.array,
                        count: wp.array) -> None:
    """table[nodes[i]] = block[i] and count[nodes[i]] = counts[i] on the device (the node-to-corner
    table's rows of the nodes a rebuild touched)."""
    device = table.device
    wp.launch(_scatter_table_rows, dim=nodes.size, device=device,
              inputs=[wp.array(nodes.astype(np.int32), dtype=wp.int32, device=device),
                      wp.array(block, dtype=wp.int32, device=device),
                      wp.array(counts, dtype=wp.int32, device=device), table, count])
