"""The near-tip field: crack tips from the topology, their stress intensity factors K_I, K_II by
the interaction integral, and the maximum-tangential-stress direction (docs/method.md sections
16-18).

Plane stress, linear elastic, isotropic (E, nu): the constant-strain-triangle model.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..mesh.topology import boundary_half_edges

__all__ = ["TIP_ANGLE", "CrackTips", "find_tips", "node_material_angle", "williams_field", "interaction_integral",
           "mts_angle", "mts_equivalent"]

TIP_ANGLE = 1.5 * np.pi + 0.01
"""A boundary node around which the material turns by more than this [rad] is a crack tip: a slit
or crack end (2 pi), or a notch sharper than a right-angled re-entrant corner."""

REACH_FRACTION = 0.9
"""The integration domain stays within this fraction of the distance from the tip to the nearest
boundary that is not its own crack's faces, and to the nearest other tip."""


@dataclass(frozen=True)
class CrackTips:
    """The crack tips of a mesh.

    node: (K,) int64 tip nodes. axis: (K, 2) unit vectors from the crack into the material (the
    direction straight ahead, theta = 0 of the tip's local frame). reach: (K,) the largest radius
    [m] the integration domain may have (see REACH_FRACTION). size: (K,) mean rest length of the
    edges at the tip [m].
    """

    node: np.ndarray
    axis: np.ndarray
    reach: np.ndarray
    size: np.ndarray

    @property
    def count(self) -> int:
        return int(self.node.shape[0])


def node_material_angle(node_position: np.ndarray, tri_nodes: np.ndarray) -> np.ndarray:
    """(N,) the angle [rad] the material spans around each node: the sum of its triangles' angles."""
    x = node_position[tri_nodes]
    angle = np.zeros(node_position.shape[0])
    for k in range(3):
        a = x[:, (k + 1) % 3] - x[:, k]
        b = x[:, (k + 2) % 3] - x[:, k]
        np.add.at(angle, tri_nodes[:, k], np.arctan2(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0], np.sum(a * b, axis=1)))
    return angle


def find_tips(node_position: np.ndarray, tri_nodes: np.ndarray) -> CrackTips:
    """The tips of a mesh in rest coordinates: boundary nodes whose material spans more than
    TIP_ANGLE. The axis bisects the gap between the tip's two boundary edges; the reach excludes
    the tip's own crack faces, found by walking the boundary from the tip while the nodes have a
    coincident twin (the other side of a slit or crack)."""
    u, w = boundary_half_edges(tri_nodes)
    n = node_position.shape[0]
    on_boundary = np.zeros(n, dtype=bool)
    on_boundary[u] = True
    angle = node_material_angle(node_position, tri_nodes)
    tips = np.flatnonzero(on_boundary & (angle > TIP_ANGLE))
    if tips.size == 0:
        return CrackTips(np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros(0), np.zeros(0))
    after = np.full(n, -1, dtype=np.int64)
    before = np.full(n, -1, dtype=np.int64)
    after[u], before[w] = w, u
    twinned = _twinned(node_position, np.flatnonzero(on_boundary))
    boundary = np.flatnonzero(on_boundary)
    axis, reach, size = [], [], _node_edge_length(node_position, tri_nodes)[tips]
    for p in tips.tolist():
        d = node_position[[after[p], before[p]]] - node_position[p]
        back = d[0] / np.linalg.norm(d[0]) + d[1] / np.linalg.norm(d[1])
        axis.append(-back / np.linalg.norm(back))
        faces = _faces(p, after, twinned) | _faces(p, before, twinned)
        foreign = np.setdiff1d(boundary, np.fromiter(faces | {p}, dtype=np.int64))
        others = tips[tips != p]
        far = np.concatenate([foreign, others])
        dist = np.linalg.norm(node_position[far] - node_position[p], axis=1).min() if far.size else np.inf
        reach.append(REACH_FRACTION * dist)
    return CrackTips(tips.astype(np.int64), np.array(axis), np.array(reach), size)


def _twinned(node_position: np.ndarray, nodes: np.ndarray) -> np.ndarray:
    """(N,) bool: nodes among ``nodes`` that share their rest position with another of them."""
    extent = float(np.ptp(node_position, axis=0).max()) or 1.0
    key = np.round(node_position[nodes] / (1e-9 * extent)).astype(np.int64)
    _, inverse, count = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    out = np.zeros(node_position.shape[0], dtype=bool)
    out[nodes[count[inverse.reshape(-1)] > 1]] = True
    return out


def _faces(p: int, step: np.ndarray, twinned: np.ndarray) -> set:
    """The nodes of one crack face: from tip p along the boundary (``step``: next node) while the
    nodes have a twin on the other face."""
    out, v = set(), int(step[p])
    while v >= 0 and twinned[v] and v not in out:
        out.add(v)
        v = int(step[v])
    return out


def _node_edge_length(node_position: np.ndarray, tri_nodes: np.ndarray) -> np.ndarray:
    """(N,) mean rest length of the edges at each node (each edge counted once per triangle)."""
    a = tri_nodes.reshape(-1)
    b = tri_nodes[:, [1, 2, 0]].reshape(-1)
    length = np.linalg.norm(node_position[a] - node_position[b], axis=1)
    total = np.bincount(a, length, node_position.shape[0]) + np.bincount(b, length, node_position.shape[0])
    count = np.bincount(a, minlength=node_position.shape[0]) + np.bincount(b, minlength=node_position.shape[0])
    return total / np.maximum(count, 1)


def williams_field(local: np.ndarray, mode: int, E: float, nu: float):
    """The plane-stress near-tip field of unit K_I (mode 1) or K_II (mode 2) at points ``local``
    (P, 2) of the tip's frame (x ahead of the tip, the crack along x < 0).

    Returns (displacement (P, 2) [m per Pa m^0.5], d displacement / d x (P, 2), stress (P, 2, 2)
    [1/m^0.5]). Williams (1957); the forms of Anderson, Fracture Mechanics, table 2.2, with
    kappa = (3 - nu) / (1 + nu)."""
    mu, kappa = E / (2.0 * (1.0 + nu)), (3.0 - nu) / (1.0 + nu)
    r = np.hypot(local[:, 0], local[:, 1])
    theta = np.arctan2(local[:, 1], local[:, 0])
    s, c = np.sin(theta / 2.0), np.cos(theta / 2.0)
    s3, c3 = np.sin(1.5 * theta), np.cos(1.5 * theta)
    if mode == 1:
        g = np.stack([c * (kappa - 1.0 + 2.0 * s * s), s * (kappa + 1.0 - 2.0 * c * c)], axis=1)
        dg = np.stack([-0.5 * s * (kappa - 1.0 + 2.0 * s * s) + 2.0 * s * c * c,
                       0.5 * c * (kappa + 1.0 - 2.0 * c * c) + 2.0 * s * s * c], axis=1)
        sxx, syy, sxy = c * (1.0 - s * s3), c * (1.0 + s * s3), s * c * c3
    elif mode == 2:
        g = np.stack([s * (kappa + 1.0 + 2.0 * c * c), -c * (kappa - 1.0 - 2.0 * s * s)], axis=1)
        dg = np.stack([0.5 * c * (kappa + 1.0 + 2.0 * c * c) - 2.0 * s * s * c,
                       0.5 * s * (kappa - 1.0 - 2.0 * s * s) + 2.0 * s * c * c], axis=1)
        sxx, syy, sxy = -s * (2.0 + c * c3), s * c * c3, c * (1.0 - s * s3)
    else:
        raise ValueError(f"mode must be 1 or 2, got {mode!r}")
    scale = 1.0 / (2.0 * mu * np.sqrt(2.0 * np.pi))
    root = np.sqrt(r)[:, None]
    displacement = scale * root * g
    # d/dx = cos(theta) d/dr - sin(theta) / r d/dtheta, with u = scale sqrt(r) g(theta).
    gradient = scale / root * (0.5 * np.cos(theta)[:, None] * g - np.sin(theta)[:, None] * dg)
    f = 1.0 / np.sqrt(2.0 * np.pi * r)
    stress = (f[:, None, None] * np.stack([np.stack([sxx, sxy], axis=1), np.stack([sxy, syy], axis=1)], axis=1))
    return displacement, gradient, stress


# A 6-point rule exact for polynomials of degree 4 on a triangle (Dunavant 1985): barycentric
# coordinates and weights (summing to 1).
_GAUSS_A = (0.445948490915965, 0.091576213509771)
_GAUSS_W = (0.223381589678011, 0.109951743655322)
GAUSS_POINTS = np.array([bc for a in _GAUSS_A for bc in ((a, a, 1 - 2 * a), (a, 1 - 2 * a, a), (1 - 2 * a, a, a))])
GAUSS_WEIGHTS = np.repeat(_GAUSS_W, 3)


def interaction_integral(node_position: np.ndarray, tri_nodes: np.ndarray, node_displacement: np.ndarray,
                         E: float, nu: float, tip: np.ndarray, axis: np.ndarray, r_in: float,
                         r_out: float) -> np.ndarray:
    """(K_I, K_II) [Pa m^0.5] of the tip at ``tip`` (2,) with unit ``axis`` (2,) by the domain form
    of the interaction integral (Yau, Wang & Corten 1980; Moran & Shih 1987) over the triangles
    where the weight q = clip((r_out - r) / (r_out - r_in), 0, 1), interpolated linearly from the
    nodes, is not constant. The displacement is the CST solution (piecewise linear); the auxiliary
    Williams fields are integrated with a 6-point rule. K = E M / 2 (plane stress)."""
    e1 = np.asarray(axis, dtype=np.float64)
    frame = np.array([e1, [-e1[1], e1[0]]])  # rows: the tip's x and y axes
    local = (node_position - tip) @ frame.T
    q = np.clip((r_out - np.hypot(local[:, 0], local[:, 1])) / max(r_out - r_in, 1e-300), 0.0, 1.0)
    qt = q[tri_nodes]
    active = np.flatnonzero(qt.max(axis=1) > qt.min(axis=1))
    if active.size == 0:
        return np.zeros(2)
    tri = tri_nodes[active]
    x = local[tri]  # (A, 3, 2) in the tip's frame
    d1, d2 = x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]
    det = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    grad = np.empty((tri.shape[0], 3, 2))  # shape-function gradients in the tip's frame
    grad[:, 1] = np.column_stack([d2[:, 1], -d2[:, 0]]) / det[:, None]
    grad[:, 2] = np.column_stack([-d1[:, 1], d1[:, 0]]) / det[:, None]
    grad[:, 0] = -grad[:, 1] - grad[:, 2]
    u = node_displacement[tri] @ frame.T  # (A, 3, 2) local components
    grad_u = np.einsum("aki,akj->aij", u, grad)  # du_i / dx_j
    eps = 0.5 * (grad_u + np.swapaxes(grad_u, 1, 2))
    lam, mu = E * nu / (1.0 - nu * nu), E / (2.0 * (1.0 + nu))
    sigma = 2.0 * mu * eps + lam * np.trace(eps, axis1=1, axis2=2)[:, None, None] * np.eye(2)
    grad_q = np.einsum("ak,akj->aj", qt[active], grad)
    area = 0.5 * det
    out = np.zeros(2)
    for bc, weight in zip(GAUSS_POINTS, GAUSS_WEIGHTS):
        point = np.einsum("k,akj->aj", bc, x)
        for mode in (1, 2):
            _, aux_grad, aux_sigma = williams_field(point, mode, E, nu)
            aux_eps = ((1.0 + nu) * aux_sigma - nu * np.trace(aux_sigma, axis1=1, axis2=2)[:, None, None]
                       * np.eye(2)) / E
            mutual = np.einsum("aij,aij->a", sigma, aux_eps)
            integrand = (np.einsum("aij,ai,aj->a", sigma, aux_grad, grad_q)
                         + np.einsum("aij,ai,aj->a", aux_sigma, grad_u[:, :, 0], grad_q) - mutual * grad_q[:, 0])
            out[mode - 1] += weight * np.sum(area * integrand)
    return 0.5 * E * out


def mts_angle(k_one, k_two):
    """The maximum-tangential-stress kink angle [rad] (Erdogan & Sih 1963),
    theta = 2 atan((K_I - sqrt(K_I^2 + 8 K_II^2)) / (4 K_II)), 0 for pure mode I; negative where
    K_II > 0. Arrays or scalars."""
    k1, k2 = np.asarray(k_one, dtype=np.float64), np.asarray(k_two, dtype=np.float64)
    root = np.sqrt(k1 * k1 + 8.0 * k2 * k2)
    # The same root written without cancellation: (K_I - root) / (4 K_II) = -2 K_II / (K_I + root).
    # K_I + root is 0 only where K_II = 0 and K_I <= 0 (a closing crack): no kink then.
    ratio = np.divide(-2.0 * k2, k1 + root, out=np.zeros_like(root), where=(k1 + root) > 0)
    return 2.0 * np.arctan(ratio)


def mts_equivalent(k_one, k_two, theta):
    """K_eq = cos(theta / 2) (K_I cos^2(theta / 2) - 3/2 K_II sin(theta)): the tangential stress
    sigma_theta sqrt(2 pi r) in the direction theta, which the MTS criterion compares with K_Ic."""
    c = np.cos(np.asarray(theta) / 2.0)
    return c * (np.asarray(k_one) * c * c - 1.5 * np.asarray(k_two) * np.sin(theta))
