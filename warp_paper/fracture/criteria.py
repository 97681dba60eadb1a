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
from ..geometry import node_edge_length
from ..model import Model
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


CRITERIA = {"paper": PaperCriterion, "scaled": ScaledCriterion, "material": MaterialCriterion}
"""Criterion name (``run.criterion``) -> its class. A new criterion is a class here with a
``name``, ``from_settings(settings)`` (reading the [run] keys it takes from a RunConfig) and
``node_toughness(model)``, and one line in this table."""


def make_criterion(name: str, settings):
    """The criterion called ``name`` (a key of :data:`CRITERIA`) with its keys from ``settings``
    (a :class:`~warp_paper.simulation.config.RunConfig`, which has checked them)."""
    if name not in CRITERIA:
        raise InputError(f"run.criterion must be one of {', '.join(CRITERIA)}; got {name!r}")
    return CRITERIA[name].from_settings(settings)
