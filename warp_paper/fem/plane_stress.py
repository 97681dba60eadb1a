"""Plane-stress constant-strain triangles in float64 NumPy, for solves outside the step's own
system: the copy of the sheet refined around its crack tips (docs/method.md section 17), and the
stresses the material criterion reads from it (docs/method.md section 15).

The step assembles its stiffness with Warp kernels (:mod:`warp_paper.fem.assembly`); these
functions are their NumPy counterparts on a whole mesh (DOFs 2 i, 2 i + 1 = x, y of node i).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..model import Material

__all__ = ["cst_stiffness", "cst_stress", "principal_stress"]


def _gradients(node_position: np.ndarray, tri_nodes: np.ndarray):
    """((M, 3, 2) shape-function gradients, (M,) twice the areas) of counter-clockwise triangles."""
    x = node_position[tri_nodes]
    d1, d2 = x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]
    det = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    g = np.empty((tri_nodes.shape[0], 3, 2))
    g[:, 1] = np.column_stack([d2[:, 1], -d2[:, 0]]) / det[:, None]
    g[:, 2] = np.column_stack([-d1[:, 1], d1[:, 0]]) / det[:, None]
    g[:, 0] = -g[:, 1] - g[:, 2]
    return g, det


def cst_stress(node_position: np.ndarray, tri_nodes: np.ndarray, node_displacement: np.ndarray,
               material: Material):
    """((M, 2, 2) plane-stress CST stress [Pa], (M,) areas [m^2]) of the triangles ``tri_nodes``."""
    g, det = _gradients(node_position, tri_nodes)
    grad_u = np.einsum("mki,mkj->mij", node_displacement[tri_nodes], g)
    eps = 0.5 * (grad_u + np.swapaxes(grad_u, 1, 2))
    E, nu = material.E, material.nu
    lam, mu = E * nu / (1.0 - nu * nu), E / (2.0 * (1.0 + nu))
    return 2.0 * mu * eps + lam * np.trace(eps, axis1=1, axis2=2)[:, None, None] * np.eye(2), 0.5 * det


def cst_stiffness(node_position: np.ndarray, tri_nodes: np.ndarray, material: Material) -> sp.csr_matrix:
    """The (2N, 2N) plane-stress CST stiffness [N/m] of a mesh (DOFs 2 i, 2 i + 1 = x, y of node i)."""
    g, det = _gradients(node_position, tri_nodes)
    B = np.zeros((tri_nodes.shape[0], 3, 6))
    B[:, 0, 0::2], B[:, 1, 1::2] = g[:, :, 0], g[:, :, 1]
    B[:, 2, 0::2], B[:, 2, 1::2] = g[:, :, 1], g[:, :, 0]
    E, nu = material.E, material.nu
    D = E / (1.0 - nu * nu) * np.array([[1.0, nu, 0.0], [nu, 1.0, 0.0], [0.0, 0.0, 0.5 * (1.0 - nu)]])
    ke = (np.swapaxes(B, 1, 2) @ (D @ B)) * (0.5 * det * material.t)[:, None, None]  # B' D B, batched
    dofs = np.stack([2 * tri_nodes, 2 * tri_nodes + 1], axis=2).reshape(-1, 6).astype(np.int64)
    rows, cols = np.repeat(dofs, 6, axis=1).reshape(-1), np.tile(dofs, (1, 6)).reshape(-1)
    n = 2 * node_position.shape[0]
    return sp.csr_matrix((ke.reshape(-1), (rows, cols)), shape=(n, n))


def principal_stress(stress: np.ndarray):
    """((N,) largest principal value, (N, 2) its unit direction) of symmetric (N, 2, 2) tensors."""
    a, b, c = stress[:, 0, 0], stress[:, 1, 1], stress[:, 0, 1]
    half, mean = 0.5 * (a - b), 0.5 * (a + b)
    root = np.hypot(half, c)
    angle = 0.5 * np.arctan2(2.0 * c, a - b)  # the direction of the largest principal stress
    return mean + root, np.column_stack([np.cos(angle), np.sin(angle)])
