"""Quasi-static crack propagation within a step, and the choice among equal candidates
(docs/method.md section 19). The step's loop is the simulator's
(:meth:`~warp_paper.simulation.Simulator.step`); this module holds its rules.

**Equilibrium propagation** (elastic mode): the load rises from the previous step's factor to this
step's; the sheet is solved at this step's load and, while some node's score exceeds 1, the best
candidates fracture, the mesh is rebuilt and the sheet solved again, until no score exceeds 1 or
``equilibrium_cap`` fractures have happened in the step (the step then reports it and the next
step goes on). Scores are proportional to the load, so a candidate of score s at the step's load
factor lam reached 1 at lam / s: each event records the load factor max(lam / s, the previous
event's), the load at which it happened under a slowly rising load. The sequence of cuts and their
loads therefore do not depend on the step size; the step size only decides when they are shown.

**Ties.** Candidates whose scores equal the best to a relative TIE_RTOL fracture together, so a
symmetric pair on a mirror-symmetric mesh grows symmetrically; of a tie group, the members nearest
its centroid are taken (a uniform field starts one crack in its middle), and of those, members
sharing a triangle with one taken earlier in the order of their rest positions wait for the next
solve. Node indices never decide.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..model import CrackEdges, NodeMap

__all__ = ["TIE_RTOL", "select_tied", "events_with_cracks"]

TIE_RTOL = 1e-6
"""Scores within this relative difference of the best are equal (far above the solver's rounding,
far below any physical difference)."""


def select_tied(score: np.ndarray, node_position: np.ndarray, tri_nodes: np.ndarray, max_events: int = 1) -> list:
    """The fracturing nodes of a step (see the module docstring): the best candidates' tie group,
    then, up to ``max_events``, further candidates above 1, best first; no two share a triangle."""
    candidates = np.flatnonzero(score > 1.0)
    if candidates.size == 0:
        return []
    best = score[candidates].max()
    tied = candidates[score[candidates] >= best * (1.0 - TIE_RTOL)]
    extent = float(np.ptp(node_position, axis=0).max()) or 1.0
    if tied.size > 1:
        distance = np.linalg.norm(node_position[tied] - node_position[tied].mean(axis=0), axis=1)
        tied = tied[distance <= distance.min() + 1e-9 * extent]
    chosen = _apart(_by_position(tied, node_position), tri_nodes, [], max(max_events, tied.size))
    if len(chosen) < max_events:
        rest = np.setdiff1d(candidates, tied)
        order = np.lexsort((node_position[rest, 1], node_position[rest, 0], -score[rest]))
        chosen = _apart(rest[order], tri_nodes, chosen, max_events)
    return chosen


def _by_position(nodes: np.ndarray, node_position: np.ndarray) -> np.ndarray:
    return nodes[np.lexsort((node_position[nodes, 1], node_position[nodes, 0]))]


def _apart(ordered: np.ndarray, tri_nodes: np.ndarray, chosen: list, limit: int) -> list:
    """``chosen`` extended by the nodes of ``ordered`` that share no triangle with a chosen one."""
    chosen = list(chosen)
    if not len(ordered):
        return chosen
    touches = np.isin(tri_nodes, np.concatenate([ordered, np.asarray(chosen, dtype=ordered.dtype)]))
    local = tri_nodes[touches.any(axis=1)]
    blocked = set(local[np.isin(local, chosen).any(axis=1)].reshape(-1).tolist()) if chosen else set()
    for c in ordered.tolist():
        if len(chosen) >= limit:
            break
        if c in blocked:
            continue
        chosen.append(c)
        blocked.update(local[(local == c).any(axis=1)].reshape(-1).tolist())
    return chosen


def events_with_cracks(events: list, node_map: NodeMap, crack_edges: CrackEdges, old_count: int) -> list:
    """``events`` with the id of the crack each one grew: that of the first crack edge the rebuild
    added at its node or at a copy of it (-1 for an event the rebuild skipped)."""
    skipped = {i for i, _ in node_map.skipped_events}
    nodes, ids = crack_edges.nodes[old_count:], crack_edges.crack[old_count:]
    source = node_map.node_source
    out = []
    for i, e in enumerate(events):
        crack = -1
        if i not in skipped:
            copies = node_map.old_node_count + np.flatnonzero((source[:, 0] == e.node) & (source[:, 1] == e.node))
            hit = np.flatnonzero(np.isin(nodes, np.concatenate([[e.node], copies])).any(axis=1))
            crack = int(ids[hit[0]]) if hit.size else -1
        out.append(replace(e, crack=crack))
    return out
