"""Strength at the sheet's stress peaks, resolved to the material length on meshes coarser than it
(docs/method.md section 15).

Away from cracks the material criterion compares the stress averaged over max(l, h) with the
strength. Where the stress varies on a scale finer than the mesh (a load applied over part of an
edge, a sharp corner) that average depends on h. So at the few nodes where the coarse score peaks
(its local maxima within HOT_FRACTION of the best, at most HOT_SPOTS of them, on elements larger
than l / 2; none while the best is below HOT_FRACTION times 1 or the best tip's score, as no peak
could then reach 1 or be the best candidate), the sheet is solved again on a copy refined there to
elements of at most l / 2
(with the tips' refinement, in one solve), and such a node's score becomes the largest stress
averaged over radius l around the refined nodes of its cell (those within CELL * h of it).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..fem.plane_stress import cst_stress, principal_stress

__all__ = ["HOT_SPOTS", "HOT_FRACTION", "CELL", "hot_spots", "hot_schedule", "refined_strength"]

HOT_SPOTS = 4
"""At most this many peaks are resolved per solve."""

HOT_FRACTION = 0.5
"""A peak is resolved when its coarse score is at least this fraction of the best (a coarse average
of a singular peak can be low by about this much)."""

CELL = 0.5
"""The refined nodes within this many edge lengths of a coarse node stand for it: a peak between
coarse nodes counts for the nearest ones."""

MAX_LEVELS = 6


def hot_spots(node_position: np.ndarray, edges: np.ndarray, score: np.ndarray, h: np.ndarray, length: float,
              eligible: np.ndarray, ceiling: float = 0.0) -> np.ndarray:
    """(P,) the nodes whose strength is resolved (see the module docstring), best first (ties by
    position), at least 2 h apart; none where every peak over HOT_FRACTION stays below ``ceiling``
    (the best tip's score), as no peak could then be the best candidate."""
    coarse = eligible & (h > 0.5 * length) & (score > 0.0)
    if not coarse.any():
        return np.zeros(0, np.int64)
    neighbour = np.full(score.shape[0], -np.inf)
    np.maximum.at(neighbour, edges[:, 0], score[edges[:, 1]])
    np.maximum.at(neighbour, edges[:, 1], score[edges[:, 0]])
    best = score[coarse].max()
    if best < HOT_FRACTION * max(1.0, ceiling):  # resolved, no peak could reach 1 nor the best tip
        return np.zeros(0, np.int64)
    candidates = np.flatnonzero(coarse & (score >= neighbour) & (score >= HOT_FRACTION * best))
    order = candidates[np.lexsort((node_position[candidates, 1], node_position[candidates, 0], -score[candidates]))]
    chosen: list = []
    for c in order.tolist():
        if all(np.linalg.norm(node_position[c] - node_position[k]) >= 2.0 * max(h[c], h[k]) for k in chosen):
            chosen.append(c)
        if len(chosen) == HOT_SPOTS:
            break
    return np.array(chosen, dtype=np.int64)


def hot_schedule(h: np.ndarray, length: float) -> np.ndarray:
    """(P, L) refinement radii [m] around peaks on elements of size ``h`` (P,): down to elements of
    at most l / 2 within CELL h + 1.2 l, graded over 1.5 h 2^-k at the coarser levels."""
    h = np.asarray(h, dtype=np.float64)
    levels = np.clip(np.ceil(np.log2(h / (0.5 * length))), 0, MAX_LEVELS).astype(int)
    count = int(levels.max()) if levels.size else 0
    k = np.arange(count)[None, :]
    radius = np.maximum(1.5 * h[:, None] * 0.5 ** k, (CELL * h + 1.2 * length)[:, None])
    return np.where(k < levels[:, None], radius, 0.0)


def refined_strength(mesh, node_displacement: np.ndarray, material, position: np.ndarray, h: np.ndarray,
                     length: float):
    """((P,) the largest principal stress averaged over radius l around the refined nodes within
    CELL h of each ``position`` (P, 2) [Pa], (P, 2) its direction) on the refined ``mesh``."""
    from scipy.spatial import cKDTree


    centroid = mesh.node_position[mesh.tri_nodes].mean(axis=1)
    value, direction = np.zeros(len(position)), np.zeros((len(position), 2))
    for i, (p, size) in enumerate(zip(position, h)):
        near = np.flatnonzero(np.linalg.norm(centroid - p, axis=1) <= CELL * size + 1.2 * length)
        stress, area = cst_stress(mesh.node_position, mesh.tri_nodes[near], node_displacement, material)
        nodes = np.flatnonzero(np.linalg.norm(mesh.node_position - p, axis=1) <= CELL * size)
        pairs = cKDTree(mesh.node_position[nodes]).sparse_distance_matrix(
            cKDTree(centroid[near]), length * (1.0 + 1e-9), output_type="coo_matrix")
        weight = sp.csr_matrix((area[pairs.col], (pairs.row, pairs.col)), shape=(nodes.size, near.size))
        total = np.asarray(weight.sum(axis=1)).reshape(-1)
        average = (weight @ stress.reshape(-1, 4)).reshape(-1, 2, 2)[total > 0] / total[total > 0, None, None]
        sigma, normal = principal_stress(average)
        j = int(np.argmax(sigma))
        value[i], direction[i] = sigma[j], normal[j]
    return value, direction
