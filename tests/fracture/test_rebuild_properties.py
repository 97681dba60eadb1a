"""Property-based tests of the mesh rebuild (docs/method.md section 7): on meshes of every kind, with
fracture events at random, boundary, crack and crack-tip nodes in random and nearly-edge-aligned
directions, every rebuild keeps the invariants :func:`warp_paper.fracture.rebuild.validate` checks, conserves
the rest area, and returns a NodeMap that reproduces the new rest positions and remaps Control."""

import functools

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from warp_paper.fracture.rebuild import copy_model, rebuild, validate
from warp_paper.mesh import equilateral_mesh, grid_mesh, polygon_mesh
from warp_paper.model import Control, FractureEvent, Model


@functools.lru_cache(maxsize=None)
def sheet(kind: str, size: int):
    """A mesh of the given kind; ``size`` picks the resolution (0 coarse .. 2 finer)."""
    if kind in ("one", "alternating"):
        return grid_mesh(1.0, 0.8, 4 + 2 * size, 3 + 2 * size, kind)
    if kind == "equilateral":
        return equilateral_mesh(1.0, 0.8, (0.3, 0.22, 0.16)[size])
    return polygon_mesh([[0, 0], [1, 0], [1, 0.8], [0, 0.8]], (0.25, 0.18, 0.13)[size],
                        holes=[[[0.55, 0.3], [0.75, 0.3], [0.75, 0.5], [0.55, 0.5]]],
                        slits=[[[0.1, 0.6], [0.45, 0.6]], [[0.0, 0.2], [0.3, 0.2]]])


KINDS = st.sampled_from(["one", "alternating", "equilateral", "polygon"])

# Where an event lands: any node, a node on the boundary (outline, hole, slit, crack), a node of
# the newest crack edges (crack tips and the nodes just cut), or a neighbour of the call's first
# event (so that events of one call meet). Directions: anything, or within +-0.25 rad of an
# existing edge from the node (the snapping cases).
SITES = st.sampled_from(["any", "boundary", "crack", "near"])
EVENTS = st.tuples(SITES, st.integers(0, 2 ** 31 - 1), st.booleans(), st.floats(-0.25, 0.25),
                   st.floats(0.0, 2.0 * np.pi))


def boundary_nodes(model: Model) -> np.ndarray:
    t = model.tri_nodes
    u, w = t.reshape(-1).astype(np.int64), t[:, [1, 2, 0]].reshape(-1).astype(np.int64)
    edge = ~np.isin((w << 32) | u, (u << 32) | w)
    return np.unique(u[edge])


def neighbours(model: Model, p: int) -> np.ndarray:
    return np.setdiff1d(model.tri_nodes[(model.tri_nodes == p).any(axis=1)], [p])


def make_event(model: Model, first, site: str, pick: int, along_edge: bool, offset: float, angle: float):
    """The event a draw describes; ``first`` is the call's first event (None for the first itself)."""
    if site == "crack" and model.crack_edges.count:
        nodes = model.crack_edges.nodes[-8:].reshape(-1)
    elif site == "boundary":
        nodes = boundary_nodes(model)
    elif site == "near" and first is not None:
        nodes = neighbours(model, first.node)
    else:
        nodes = np.arange(model.node_count)
    p = int(nodes[pick % nodes.size])
    if along_edge:
        others = neighbours(model, p)
        d = model.node_rest_position[others[pick % others.size]] - model.node_rest_position[p]
        angle = np.arctan2(d[1], d[0]) + offset
    return FractureEvent(p, (float(np.sin(angle)), float(-np.cos(angle))))  # crack along angle


def random_control(model: Model, seed: int) -> Control:
    rng = np.random.default_rng(seed)
    return Control(rng.random(model.node_count) < 0.3, rng.normal(size=(model.node_count, 2)))


def check_step(before: Model, control: Control, events, after: Model, node_map) -> Control:
    """All the invariants of one rebuild; returns the remapped control."""
    validate(after)
    np.testing.assert_allclose(after.rest_area(), before.rest_area(), rtol=1e-12)
    n0, m0 = before.node_count, before.tri_count
    assert (node_map.old_node_count, node_map.new_node_count) == (n0, after.node_count)
    assert (node_map.old_tri_count, node_map.tri_source.size) == (m0, after.tri_count - m0)
    assert ((node_map.node_source >= 0) & (node_map.node_source < n0)).all()
    assert ((node_map.node_weight >= 0) & (node_map.node_weight < 1)).all()
    assert ((node_map.tri_source >= 0) & (node_map.tri_source < m0)).all()
    np.testing.assert_array_equal(node_map.interpolate(before.node_rest_position), after.node_rest_position)
    same = np.setdiff1d(np.arange(m0), node_map.tri_changed)
    np.testing.assert_array_equal(after.tri_nodes[same], before.tri_nodes[same])
    assert {i for i, _ in node_map.skipped_events} <= set(range(len(events)))
    remapped = control.remapped(node_map)
    np.testing.assert_allclose(remapped.node_load.sum(axis=0), control.node_load.sum(axis=0), atol=1e-9)
    copies = (node_map.node_source[:, 0] == node_map.node_source[:, 1])
    src = node_map.node_source[copies, 0]
    np.testing.assert_array_equal(remapped.node_fixed[n0:][copies], control.node_fixed[src])
    return remapped


def run_events(kind: str, size: int, draws, per_call: int) -> Model:
    model = Model.from_mesh(sheet(kind, size))
    control = random_control(model, len(draws))
    for start in range(0, len(draws), per_call):
        events = []
        for d in draws[start:start + per_call]:
            events.append(make_event(model, events[0] if events else None, *d))
        before = copy_model(model)
        model, node_map = rebuild(model, events)
        control = check_step(before, control, events, model, node_map)
    return model


@settings(deadline=None, max_examples=60, suppress_health_check=[HealthCheck.too_slow])
@given(KINDS, st.integers(0, 2), st.lists(EVENTS, min_size=1, max_size=12), st.integers(1, 3))
def test_random_events_keep_every_invariant(kind, size, draws, per_call):
    run_events(kind, size, draws, per_call)


@settings(deadline=None, max_examples=8, suppress_health_check=[HealthCheck.too_slow])
@given(KINDS, st.integers(0, 2 ** 31 - 1))
def test_long_chains_of_events(kind, seed):
    """Hundreds of events on one mesh, mostly at the newest crack nodes (cracks that run, branch,
    meet each other and the boundary until the sheet is in pieces)."""
    rng = np.random.default_rng(seed)
    sites = rng.choice(["crack", "any", "boundary", "near"], size=240, p=[0.5, 0.25, 0.1, 0.15])
    draws = [(s, int(rng.integers(2 ** 31)), bool(rng.random() < 0.3), float(rng.uniform(-0.25, 0.25)),
              float(rng.uniform(0, 2 * np.pi))) for s in sites]
    model = run_events(kind, 2, draws, 2)
    assert model.crack_edges.count > 0
