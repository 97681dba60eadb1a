"""The stiffness matrix on a :class:`~warp_paper.fem.device_mesh.DeviceMesh` (docs/method.md
section 2): its reduced COO values in the pattern's layout, and K u without forming K."""

from __future__ import annotations

import numpy as np
import warp as wp

from warp_paper.kernels import parallel
from warp_paper.kernels.fem import stiffness

from ..model import Material
from .device_mesh import DeviceMesh
from .pattern import ENTRIES_PER_TRI, StiffnessPattern

__all__ = ["stiffness_values", "apply_stiffness"]


def stiffness_values(mesh: DeviceMesh, node_position: np.ndarray, tri_nodes: np.ndarray, material: Material,
                     element: str, pattern: StiffnessPattern, tris: np.ndarray | None = None) -> np.ndarray:
    """The reduced COO values of K at ``node_position``, float64 (nnz,) [N/m]; with ``tris``, the
    entries of those triangles alone, (ENTRIES_PER_TRI len(tris),) in their order (the same bits as
    the whole assembly's at those entries: the kernel computes each triangle on its own).

    A float64 mesh on the CPU writes straight into the returned array; elsewhere the kernel writes
    a device buffer (kept for the next call) and the result is its host copy."""
    x = mesh.positions(node_position)
    if tris is None:
        tri, count, name = mesh.triangles(tri_nodes), pattern.nnz, "k_values"
    else:
        part = np.ascontiguousarray(tri_nodes[np.asarray(tris, dtype=np.int64)], dtype=np.int32)
        tri, count, name = wp.array(part, dtype=wp.int32, device=mesh.device), part.shape[0] * ENTRIES_PER_TRI, None
    params, dof_free = mesh.params(material, element), mesh.dof_free(pattern)
    if count == 0:
        return np.zeros(0)
    if mesh.device.is_cpu and mesh.scalar == wp.float64:
        out = np.empty(count)
        stiffness.eval_tri_stiffness(x, tri, params, dof_free, wp.array(out, dtype=wp.float64, device=mesh.device,
                                                                         copy=False))
        return out
    values = mesh.buffers.get(name, count, mesh.scalar) if name else wp.empty(count, dtype=mesh.scalar,
                                                                               device=mesh.device)
    stiffness.eval_tri_stiffness(x, tri, params, dof_free, values)
    return values.numpy().astype(np.float64)  # a copy: the device buffer is reused next call


def apply_stiffness(mesh: DeviceMesh, node_position: np.ndarray, tri_nodes: np.ndarray, material: Material,
                    element: str, node_vector: np.ndarray) -> np.ndarray:
    """K u for the full (N, 2) vector ``node_vector`` (reactions, prescribed displacements)."""
    x = mesh.positions(node_position)
    tri = mesh.triangles(tri_nodes)
    u = mesh.buffers.upload("u_apply", node_vector, mesh.vec2)
    n = len(node_position)
    out = mesh.buffers.room("k_times_u", n, mesh.vec2)
    out.zero_()
    parts = len(parallel.ranges(mesh.device, len(tri_nodes)))
    scratch = mesh.buffers.room("k_times_u_parts", (parts - 1) * n, mesh.vec2) if parts > 1 else None
    stiffness.apply_stiffness(x, tri, mesh.params(material, element), u, out, scratch)
    return out.numpy().astype(np.float64)  # a copy (astype copies): the buffer is reused
