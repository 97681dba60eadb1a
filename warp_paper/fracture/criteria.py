"""Fracture criteria (docs/method.md sections 6, 11 and 15).

The paper's and the scaled criterion turn the model into a per-node toughness tau_i; a node is a
candidate when its largest separation eigenvalue v exceeds tau_i (score v / tau_i > 1, computed by
a Warp kernel). The material criterion (:mod:`.material`) scores the nodes from the solved field
itself, by strength and toughness; its node_toughness is the paper's tau, for the glyphs only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..geometry import node_edge_length, node_edge_length_at
from ..model import Model, NodeMap
from .material import MaterialCriterion

__all__ = ["CRITERIA", "PaperCriterion", "ScaledCriterion", "make_criterion"]


@dataclass(frozen=True)
class PaperCriterion:
    """The paper's test: v > tau with the material's constant toughness tau [N]."""

    name = "paper"

    @classmethod
    def from_settings(cls, settings) -> "PaperCriterion":
        return cls()

    def node_toughness(self, model: Model) -> np.ndarray:
        return np.full(model.node_count, model.material.tau)


@dataclass(frozen=True)
class ScaledCriterion:
    """Resolution-independent test (docs/method.md section 6, beyond the paper).

    At a crack tip zeta ~ K t sqrt(h), so a toughness scaled the same way,
    tau_i = tau * sqrt(h_i / h_ref), tears a coarse and a fine mesh at the same load. h_i is the
    mean rest length of the edges at node i; h_ref [m] (run.h_ref, positive) is the edge length at
    which tau applies.
    """

    h_ref: float
    name = "scaled"

    @classmethod
    def from_settings(cls, settings) -> "ScaledCriterion":
        return cls(settings.h_ref)

    def node_toughness(self, model: Model) -> np.ndarray:
        return model.material.tau * np.sqrt(node_edge_length(model.node_rest_position, model.edges()) / self.h_ref)

    def grown_toughness(self, previous: np.ndarray, model: Model, node_map: NodeMap, touched: np.ndarray,
                        corner_table: np.ndarray) -> np.ndarray:
        """:meth:`node_toughness` of the rebuilt ``model`` (bit for bit) from ``previous``, the
        toughness before the rebuild of ``node_map``: only the ``touched`` nodes (those whose
        triangles changed, the appended ones among them) have new edges, and only theirs are
        measured, from the mesh's corner table (N, W). A tear then costs its own nodes, not a
        pass over every edge of the mesh."""
        out = np.empty(model.node_count)
        out[: previous.shape[0]] = previous
        nodes = np.union1d(touched, np.arange(node_map.old_node_count, model.node_count))
        if nodes.size:
            h = node_edge_length_at(model.node_rest_position, model.tri_nodes, corner_table, nodes)
            out[nodes] = model.material.tau * np.sqrt(h / self.h_ref)
        return out


CRITERIA = {"paper": PaperCriterion, "scaled": ScaledCriterion, "material": MaterialCriterion}
"""Criterion name (``run.criterion``) -> its class. A new criterion is a class here with a
``name``, ``from_settings(settings)`` (reading the [run] keys it takes from a RunConfig) and
``node_toughness(model)``, and one line in this table. One whose tau_i depends on the mesh also
has ``grown_toughness`` (as ScaledCriterion), so that a rebuild updates the nodes it touched alone;
without it the toughness is made afresh after each rebuild."""


def make_criterion(name: str, settings):
    """The criterion called ``name`` (a key of :data:`CRITERIA`) with its keys from ``settings``
    (a :class:`~warp_paper.simulation.config.RunConfig`, which has checked them)."""
    if name not in CRITERIA:
        raise InputError(f"run.criterion must be one of {', '.join(CRITERIA)}; got {name!r}")
    return CRITERIA[name].from_settings(settings)
