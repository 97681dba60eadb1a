"""The material criterion: a sheet fails at its strength away from cracks and at its toughness at
a crack tip (docs/method.md section 15).

Inputs: material.strength sigma_c [Pa] and material.toughness K_Ic [Pa m^0.5]; the material length
l = (K_Ic / sigma_c)^2 / (2 pi) is the point-method critical distance of the theory of critical
distances. Each node gets a score, the criterion's ratio (fracture where it exceeds 1), and a crack
normal:

- at a crack tip (:func:`~warp_paper.fracture.tipfield.find_tips`): K_eq / K_Ic, with K_I, K_II from the
  interaction integral on the sheet's mesh refined around its tips, K_eq the tangential stress
  intensity in the maximum-tangential-stress direction theta_c, and the crack growing along
  theta_c;
- elsewhere: sigma_1 / sigma_c, with sigma_1 the largest principal stress of the stress averaged
  over the triangles whose centroids lie within R = max(l, h) of the node (h the node's mean edge
  length; the node's own triangles always count), and the crack normal along sigma_1. A node within
  max(TIP_ZONE_L * l, TIP_ZONE_H * R) of a tip scores 0: the tip's field governs there. Near a
  tip the largest principal stress can exceed the hoop stress the tip's MTS score reads: on the
  crack flank of a mixed-mode tip the face-parallel stress 2 K_II / sqrt(2 pi r) + T (T the
  T-stress) reaches the strength at about the tip's critical load out to some 3 l for a slit at
  30 degrees to the load, so the zone reaches TIP_ZONE_L material lengths; on a mesh coarser than
  l the singular field is not resolved beyond the tip's own elements, and TIP_ZONE_H radii suffice.

Every score is linear in the solved displacement, hence proportional to the load in elastic mode.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..errors import InputError
from ..fem.plane_stress import principal_stress
from ..geometry import node_edge_length
from ..model import Model
from .hotspots import hot_schedule, hot_spots, refined_strength
from .tipfield import CrackTips, find_tips, interaction_integral, mts_angle, mts_equivalent
from .tipsolve import RefinedSolver, tip_schedule

__all__ = ["MaterialCriterion", "MaterialScores", "TIP_ZONE_L", "TIP_ZONE_H", "patch_average_operator"]

TIP_ZONE_L = 5.0
"""Nodes within this many material lengths of a crack tip take no strength score..."""

TIP_ZONE_H = 1.5
"""... nor those within this many averaging radii."""

DOMAIN = (2.0, 3.0)
"""The interaction integral's weight falls from 1 to 0 between these radii, in units of the tip's
mean edge length, within the tip's reach."""


@dataclass(frozen=True)
class MaterialScores:
    """One evaluation of the material criterion.

    node_score: (N,) the ratio, fracture where > 1 (0 where not eligible). node_normal: (N, 2) unit
    crack normals. tips: the crack tips; tip_k: (K, 2) K_I, K_II [Pa m^0.5]; tip_angle: (K,) the
    MTS kink angle [rad] from each tip's axis (positive counter-clockwise).
    """

    node_score: np.ndarray
    node_normal: np.ndarray
    tips: CrackTips
    tip_k: np.ndarray
    tip_angle: np.ndarray


@dataclass(frozen=True)
class MaterialCriterion:
    """Strength away from cracks, toughness at their tips (see the module docstring)."""

    name = "material"

    @classmethod
    def from_settings(cls, settings) -> "MaterialCriterion":
        """The criterion of a RunConfig, which has checked that the run is elastic CST."""
        return cls()

    @staticmethod
    def check(material) -> None:
        """InputError unless the material has a strength and a toughness (its two inputs)."""
        missing = [name for name in ("strength", "toughness") if getattr(material, name) is None]
        if missing:
            raise InputError(f"run.criterion = 'material' needs {' and '.join('material.' + m for m in missing)} "
                             "(the tensile strength [Pa] and the fracture toughness [Pa m^0.5])")

    @staticmethod
    def material_length(model: Model) -> float:
        """l = (K_Ic / sigma_c)^2 / (2 pi) [m]."""
        return (model.material.toughness / model.material.strength) ** 2 / (2.0 * np.pi)

    def node_toughness(self, model: Model) -> np.ndarray:
        """The paper's tau at every node: the scale of the separation-tensor glyphs (a reported
        quantity under this criterion)."""
        return np.full(model.node_count, model.material.tau)

    def geometry(self, model: Model):
        """The topology-derived data of an evaluation, kept by the caller until the next rebuild:
        (tips, averaging operator (N, M), radius (N,), h (N,), edges, the refined solver)."""
        h = node_edge_length(model.node_rest_position, model.edges())
        radius = np.maximum(self.material_length(model), h)
        tips = find_tips(model.node_rest_position, model.tri_nodes)
        average = patch_average_operator(model.node_rest_position, model.tri_nodes, radius)
        return tips, average, radius, h, model.edges(), (RefinedSolver(), RefinedSolver())

    def evaluate(self, model: Model, geometry, tri_stress: np.ndarray, node_load: np.ndarray, traction,
                 dof_fixed: np.ndarray, dof_value: np.ndarray, node_eligible: np.ndarray) -> MaterialScores:
        """Scores of a solved step. tri_stress: (M, 2, 2) [Pa]; node_load (N, 2) [N], traction
        (S, 6) (its edge-traction part, or None), dof_fixed (N, 2) bool and dof_value (N, 2) [m]:
        the step's load and eliminated DOFs, for the refined solve; node_eligible: (N,) bool nodes
        that may fracture."""
        tips, average, radius, h, edges, refined = geometry
        stress = (average @ tri_stress.reshape(-1, 4)).reshape(-1, 2, 2)
        sigma_1, normal = principal_stress(stress)
        score = np.where(node_eligible, sigma_1 / model.material.strength, 0.0)
        position, length = model.node_rest_position, self.material_length(model)
        if tips.count:
            near = np.linalg.norm(position[:, None, :] - position[tips.node][None, :, :], axis=2)
            zone = np.maximum(TIP_ZONE_L * length, TIP_ZONE_H * radius)
            score[(near < zone[:, None] * (1.0 + 1e-9)).any(axis=1)] = 0.0  # rounding: mirror images alike
        solve = lambda solver, centre, schedule: solver.solve(  # noqa: E731  the solve refined around centres
            position, model.tri_nodes, model.material, node_load, traction, dof_fixed, dof_value, centre, schedule)
        tip_k, tip_angle, tip_score = np.zeros((0, 2)), np.zeros(0), np.zeros(0)
        if tips.count:
            mesh, u = solve(refined[0], position[tips.node], tip_schedule(tips.size))
            tip_k = self._tip_k(model, tips, mesh, u)
            tip_angle = mts_angle(tip_k[:, 0], tip_k[:, 1])
            tip_score = mts_equivalent(tip_k[:, 0], tip_k[:, 1], tip_angle) / model.material.toughness
        # A peak is resolved only where it could be the best candidate: its resolved score stays
        # below its coarse one over HOT_FRACTION.
        eligible_tips = tip_score[node_eligible[tips.node]] if tips.count else tip_score
        hot = hot_spots(position, edges, score, h, length, node_eligible,
                        float(eligible_tips.max()) if eligible_tips.size else 0.0)
        if hot.size:
            schedule = _joined(tip_schedule(tips.size), hot_schedule(h[hot], length))
            mesh, u = solve(refined[1], np.concatenate([position[tips.node], position[hot]]), schedule)
            value, direction = refined_strength(mesh, u, model.material, position[hot], h[hot], length)
            score[hot], normal[hot] = value / model.material.strength, direction
        if tips.count:
            score[tips.node] = tip_score
            normal[tips.node] = _growth_normal(tips.axis, tip_angle)
        score = np.where(node_eligible, score, 0.0)
        return MaterialScores(score, normal, tips, tip_k, tip_angle)

    @staticmethod
    def _tip_k(model: Model, tips: CrackTips, mesh, u) -> np.ndarray:
        """(K, 2) K_I, K_II of the tips by the interaction integral on the refined solve."""
        position = model.node_rest_position
        E, nu = model.material.E, model.material.nu
        k = np.zeros((tips.count, 2))
        for i, (p, axis, reach, size) in enumerate(zip(tips.node, tips.axis, tips.reach, tips.size)):
            r_out = min(DOMAIN[1] * size, reach)
            r_in = min(DOMAIN[0] * size, 0.6 * r_out)
            k[i] = interaction_integral(mesh.node_position, mesh.tri_nodes, u, E, nu, position[p], axis, r_in, r_out)
        return k


def _joined(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Two radius schedules (K, L) and (P, L') as one (K + P, max(L, L')), padded with 0."""
    width = max(a.shape[1], b.shape[1])
    return np.vstack([np.pad(a, ((0, 0), (0, width - a.shape[1]))), np.pad(b, ((0, 0), (0, width - b.shape[1])))])


def _growth_normal(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """(K, 2) crack normals of growth at ``angle`` from ``axis``: the rebuild cuts along
    d = (-n_y, n_x), which is then the growth direction."""
    c, s = np.cos(angle), np.sin(angle)
    grow = np.column_stack([c * axis[:, 0] - s * axis[:, 1], s * axis[:, 0] + c * axis[:, 1]])
    return np.column_stack([grow[:, 1], -grow[:, 0]])


def patch_average_operator(node_position: np.ndarray, tri_nodes: np.ndarray, radius: np.ndarray) -> sp.csr_matrix:
    """(N, M) area-weighted averaging of per-triangle values over the triangles whose centroid lies
    within ``radius`` (N,) of each node, and its own triangles; rows sum to 1."""
    from scipy.spatial import cKDTree

    x = node_position[tri_nodes]
    centroid = x.mean(axis=1)
    area = 0.5 * np.abs((x[:, 1, 0] - x[:, 0, 0]) * (x[:, 2, 1] - x[:, 0, 1])
                        - (x[:, 1, 1] - x[:, 0, 1]) * (x[:, 2, 0] - x[:, 0, 0]))
    n, m = node_position.shape[0], tri_nodes.shape[0]
    # Candidate pairs within the largest radius, then each node's own radius (rounding: mirror images alike).
    pairs = cKDTree(node_position).sparse_distance_matrix(cKDTree(centroid), float(radius.max()) * (1.0 + 1e-9),
                                                           output_type="coo_matrix")
    inside = pairs.data <= radius[pairs.row] * (1.0 + 1e-9)
    rows = np.concatenate([pairs.row[inside].astype(np.int64), tri_nodes.reshape(-1).astype(np.int64)])
    cols = pairs.col[inside].astype(np.int64)
    cols = np.concatenate([cols, np.repeat(np.arange(m), 3)])
    member = sp.csr_matrix((np.ones(rows.size), (rows, cols)), shape=(n, m))
    member.data[:] = 1.0  # duplicates (a centroid in the disc and an own triangle) count once
    weighted = member @ sp.diags(area)
    total = np.asarray(weighted.sum(axis=1)).reshape(-1)
    return sp.diags(1.0 / total) @ weighted
