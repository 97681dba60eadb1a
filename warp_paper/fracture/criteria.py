"""Fracture criteria (docs/method.md sections 6 and 11).

A criterion turns the model into a per-node toughness tau_i; a node is a candidate when its
largest separation eigenvalue v exceeds tau_i (score v / tau_i > 1, computed by a Warp kernel).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..model import Model

__all__ = ["PaperCriterion", "ScaledCriterion", "make_criterion", "node_edge_length"]


@dataclass(frozen=True)
class PaperCriterion:
    """The paper's test: v > tau with the material's constant toughness tau [N]."""

    name = "paper"

    def node_toughness(self, model: Model) -> np.ndarray:
        return np.full(model.node_count, model.material.tau)


@dataclass(frozen=True)
class ScaledCriterion:
    """Resolution-independent test (docs/method.md section 6, beyond the paper).

    At a crack tip zeta ~ K t sqrt(h), so a toughness scaled the same way,
    tau_i = tau * sqrt(h_i / h_ref), tears a coarse and a fine mesh at the same load. h_i is the
    mean rest length of the edges at node i; h_ref [m] is the edge length at which tau applies.
    """

    h_ref: float = 0.01
    name = "scaled"

    def __post_init__(self):
        if not (np.isfinite(self.h_ref) and self.h_ref > 0):
            raise InputError(f"run.h_ref must be positive, got {self.h_ref!r}")

    def node_toughness(self, model: Model) -> np.ndarray:
        return model.material.tau * np.sqrt(node_edge_length(model) / self.h_ref)


def make_criterion(name: str, h_ref: float = 0.01):
    """'paper' (constant tau) or 'scaled' (tau * sqrt(h / h_ref))."""
    if name == "paper":
        return PaperCriterion()
    if name == "scaled":
        return ScaledCriterion(h_ref)
    raise InputError(f"run.criterion must be 'paper' or 'scaled', got {name!r}")


def node_edge_length(model: Model) -> np.ndarray:
    """(N,) mean rest length of the edges incident to each node [m]."""
    e = model.edges()
    length = np.linalg.norm(model.node_rest_position[e[:, 0]] - model.node_rest_position[e[:, 1]], axis=1)
    total = np.bincount(e.ravel(), weights=np.repeat(length, 2), minlength=model.node_count)
    count = np.bincount(e.ravel(), minlength=model.node_count)
    return total / np.maximum(count, 1)


