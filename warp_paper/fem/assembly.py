"""The stiffness matrix on a :class:`~warp_paper.fem.device_mesh.DeviceMesh` (docs/method.md
section 2): its reduced COO values in the pattern's layout, and K u without forming K."""

from __future__ import annotations

import numpy as np

from warp_paper.kernels.fem import stiffness

from ..model import Material
from .device_mesh import DeviceMesh
from .pattern import StiffnessPattern

__all__ = ["stiffness_values", "apply_stiffness"]


def stiffness_values(mesh: DeviceMesh, node_position: np.ndarray, tri_nodes: np.ndarray, material: Material,
                     element: str, pattern: StiffnessPattern) -> np.ndarray:
    """The reduced COO values of K at ``node_position``, float64 (nnz,) [N/m]."""
    x = mesh.positions(node_position)
    tri = mesh.triangles(tri_nodes)
    values = mesh.buffers.get("k_values", pattern.nnz, mesh.scalar)
    stiffness.eval_tri_stiffness(x, tri, mesh.params(material, element), mesh.dof_free(pattern), values)
    return values.numpy().astype(np.float64)  # a copy: the device buffer is reused next call


def apply_stiffness(mesh: DeviceMesh, node_position: np.ndarray, tri_nodes: np.ndarray, material: Material,
                    element: str, node_vector: np.ndarray) -> np.ndarray:
    """K u for the full (N, 2) vector ``node_vector`` (reactions, prescribed displacements)."""
    x = mesh.positions(node_position)
    tri = mesh.triangles(tri_nodes)
    u = mesh.buffers.upload("u_apply", node_vector, mesh.vec2)
    out = mesh.buffers.get("k_times_u", len(node_position), mesh.vec2)
    out.zero_()
    stiffness.apply_stiffness(x, tri, mesh.params(material, element), u, out)
    return out.numpy().astype(np.float64)  # a copy (astype copies): the buffer is reused
