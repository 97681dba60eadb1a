"""The choice of fracturing nodes from their scores (docs/method.md section 6).

The paper fractures the single best candidate per step; :func:`select_events` can also take up
to k per step that share no triangle, so simultaneous cuts never touch the same element.
"""

from __future__ import annotations

import numpy as np

from ..model import FractureEvent

__all__ = ["select_events"]


def select_events(score: np.ndarray, value: np.ndarray, normal: np.ndarray, tri_nodes: np.ndarray,
                  max_events: int = 1) -> list[FractureEvent]:
    """The fracturing nodes: score > 1, best first, at most ``max_events`` of them, no two sharing
    a triangle. score, value: (N,); normal: (N, 2) crack normals; tri_nodes: (M, 3)."""
    candidates = np.flatnonzero(score > 1.0)
    if candidates.size == 0:
        return []
    candidates = candidates[np.argsort(-score[candidates], kind="stable")]
    if max_events == 1:
        chosen = candidates[:1]
    else:
        chosen = _independent(candidates, tri_nodes, max_events)
    return [FractureEvent(int(i), tuple(float(c) for c in normal[i]), float(value[i])) for i in chosen]


def _independent(candidates: np.ndarray, tri_nodes: np.ndarray, k: int) -> list[int]:
    """Greedy best-first choice of candidates that share no triangle."""
    touches = np.isin(tri_nodes, candidates).any(axis=1)
    local = tri_nodes[touches]
    blocked: set = set()
    chosen = []
    neighbours: dict = {}
    for tri in local:
        for v in tri:
            neighbours.setdefault(int(v), set()).update(int(w) for w in tri)
    for c in candidates.tolist():
        if c in blocked:
            continue
        chosen.append(c)
        if len(chosen) == k:
            break
        blocked |= neighbours.get(c, {c})
    return chosen
