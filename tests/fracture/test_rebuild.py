"""The mesh rebuild (docs/method.md section 7) on hand-checked cases.

Most cases use the paper's grid with 5 x 5 nodes on a 4 x 4 square, so node (i, j) sits at
(i, j) with index 5 j + i, and square s = 4 j + i holds triangles 2 s = (n00, n10, n11) and
2 s + 1 = (n00, n11, n01). The expected triangles below were worked out by hand from the rules in
the docstring of :mod:`warp_paper.fracture.rebuild`.
"""

import math

import numpy as np
import pytest

from warp_paper.errors import RebuildError
from warp_paper.fracture.rebuild import ANGLE_SNAP, QUALITY_FLOOR, T_SNAP, copy_model, rebuild, validate
from warp_paper.mesh import grid_mesh, polygon_mesh
from warp_paper.mesh.topology import tri_quality
from warp_paper.model import Control, CrackEdges, FractureEvent, Model, State

S = math.sqrt(1.25)  # length of the half-diagonal cuts (0.5, 1) on the grid


def grid5() -> Model:
    return Model.from_mesh(grid_mesh(4.0, 4.0, 5, 5))


def event(node: int, direction) -> FractureEvent:
    """A fracture at ``node`` whose crack runs along ``direction`` (the normal is perpendicular)."""
    d = np.asarray(direction, dtype=np.float64) / np.hypot(*direction)
    return FractureEvent(node, (float(d[1]), float(-d[0])))


def cut(model: Model, node: int, direction):
    """Rebuild a copy of ``model`` with one event; returns (before, after, node map) and validates."""
    before = copy_model(model)
    after, node_map = rebuild(model, [event(node, direction)])
    validate(after)
    assert after.rest_area() == pytest.approx(before.rest_area(), rel=1e-12)
    np.testing.assert_array_equal(node_map.interpolate(before.node_rest_position), after.node_rest_position)
    return before, after, node_map


def tris_of(model: Model, node: int) -> set:
    return set(np.flatnonzero((model.tri_nodes == node).any(axis=1)).tolist())


def nodes_at(model: Model, x: float, y: float) -> list:
    d = np.abs(model.node_rest_position - (x, y)).max(axis=1)
    return np.flatnonzero(d < 1e-12).tolist()


def assert_rows(model: Model, expected: dict) -> None:
    for t, row in expected.items():
        assert model.tri_nodes[t].tolist() == row, f"triangle {t}"


def assert_unchanged_except(before: Model, after: Model, changed) -> None:
    keep = np.setdiff1d(np.arange(before.tri_count), changed)
    np.testing.assert_array_equal(after.tri_nodes[keep], before.tri_nodes[keep])


# -- hand-checked cases on the 5 x 5 grid -------------------------------------------------------

def first_cut():
    """Interior node 12 = (2, 2), crack along (1, 2): both rays split (t = 1/2)."""
    return cut(grid5(), 12, (1, 2))


def test_first_cut_at_an_interior_node_splits_both_ways():
    before, after, nm = first_cut()
    # Up: triangle 21 = (12, 18, 17) is split at q = 25 on 18-17, its neighbour 28 = (17, 18, 23)
    # too. Down: 10 = (6, 7, 12) at q = 26 on 6-7, and its neighbour 3 = (1, 7, 6). The fan with the
    # lowest triangle (10) keeps node 12; the other one gets the copy 27.
    assert (after.node_count, after.tri_count) == (28, 36)
    np.testing.assert_array_equal(after.node_rest_position[25:], [[2.5, 3.0], [1.5, 1.0], [2.0, 2.0]])
    np.testing.assert_array_equal(nm.node_source, [[18, 17], [6, 7], [12, 12]])
    np.testing.assert_array_equal(nm.node_weight, [0.5, 0.5, 0.0])
    np.testing.assert_array_equal(nm.tri_source, [21, 28, 10, 3])
    np.testing.assert_array_equal(nm.tri_changed, [3, 10, 13, 20, 21, 28])
    assert_rows(after, {3: [1, 7, 26], 10: [6, 26, 12], 13: [7, 13, 27], 20: [27, 13, 18], 21: [27, 18, 25],
                        28: [17, 25, 23], 32: [25, 17, 12], 33: [25, 18, 23], 34: [26, 7, 27], 35: [26, 6, 1]})
    assert_unchanged_except(before, after, nm.tri_changed)
    assert tris_of(after, 12) == {10, 11, 18, 32}
    assert tris_of(after, 27) == {13, 20, 21, 34}
    ce = after.crack_edges
    np.testing.assert_array_equal(ce.nodes, [[12, 25], [25, 27], [27, 26], [26, 12]])
    np.testing.assert_array_equal(ce.partner, [1, 0, 3, 2])
    np.testing.assert_array_equal(ce.crack, [0, 0, 0, 0])
    np.testing.assert_allclose(ce.arc, [[0, S], [S, 0], [0, -S], [-S, 0]], rtol=1e-15)
    assert nm.skipped_events == ()


def test_second_cut_at_the_crack_tip_reassigns_triangles():
    _, tip_model, _ = first_cut()
    before, after, nm = cut(tip_model, 25, (1, 2))
    # Tip 25 = (2.5, 3) has 4 triangles spanning 360 degrees; only the forward ray cuts, and it runs
    # exactly through node 23 = (3, 4) on the top edge, so the cut follows edge 25-23 and reaches
    # the outline: 25 and 23 both get a copy, and triangles 28, 32 (31, 33) move to it.
    assert tris_of(before, 25) == {21, 28, 32, 33}
    assert (after.node_count, after.tri_count) == (30, 36)
    np.testing.assert_array_equal(nm.node_source, [[25, 25], [23, 23]])
    np.testing.assert_array_equal(nm.tri_changed, [28, 31, 32, 33])
    assert_rows(after, {28: [17, 28, 23], 31: [18, 24, 29], 32: [28, 17, 12], 33: [25, 18, 29]})
    assert_unchanged_except(before, after, nm.tri_changed)
    assert tris_of(after, 25) == {21, 33}
    assert tris_of(after, 28) == {28, 32}
    ce = after.crack_edges
    np.testing.assert_array_equal(ce.nodes, [[12, 28], [25, 27], [27, 26], [26, 12], [28, 23], [29, 25]])
    np.testing.assert_array_equal(ce.partner, [1, 0, 3, 2, 5, 4])
    np.testing.assert_array_equal(ce.crack, 0)  # the tip continues crack 0 ...
    np.testing.assert_allclose(ce.arc[4:], [[S, 2 * S], [2 * S, S]], rtol=1e-15)  # ... and its arc length
    assert len(np.unique(after.pieces())) == 1  # the lower tip (1.5, 1) is still inside the sheet


def test_cut_at_a_boundary_node_goes_into_the_sheet():
    # Node 2 = (2, 0) on the bottom edge, crack at 60 degrees: only the upward ray enters the sheet.
    # It crosses 5 = (2, 8, 7) and meets 8-7 at q = 25 = (2 + 1/sqrt(3), 1); 5 and its neighbour
    # 12 = (7, 8, 13) are split. The fan of the lowest triangle (2) keeps node 2; 4 and 5 get 26.
    before, after, nm = cut(grid5(), 2, (0.5, math.sqrt(3) / 2))
    t = 1.0 - 1.0 / math.sqrt(3)
    assert (after.node_count, after.tri_count) == (27, 34)
    np.testing.assert_array_equal(nm.node_source, [[8, 7], [2, 2]])
    np.testing.assert_allclose(nm.node_weight, [t, 0.0], rtol=1e-15)
    np.testing.assert_allclose(after.node_rest_position[25], [3.0 - t, 1.0], rtol=1e-15)
    np.testing.assert_array_equal(nm.tri_source, [5, 12])
    np.testing.assert_array_equal(nm.tri_changed, [4, 5, 12])
    assert_rows(after, {4: [26, 3, 8], 5: [26, 8, 25], 12: [7, 25, 13], 32: [25, 7, 2], 33: [25, 8, 13]})
    assert_unchanged_except(before, after, nm.tri_changed)
    np.testing.assert_array_equal(after.crack_edges.nodes, [[2, 25], [25, 26]])
    np.testing.assert_allclose(after.crack_edges.arc, [[0, 2 / math.sqrt(3)], [2 / math.sqrt(3), 0]], rtol=1e-15)


def test_snapped_cut_follows_existing_edges():
    # 8.3 degrees from the horizontal: more than ANGLE_SNAP from edge 12-13, but q would land at
    # t = tan(8.3 deg) < T_SNAP on edge 13-18, so the cut snaps to 12-13 (and to 12-11 behind).
    angle = math.radians(8.3)
    assert angle > ANGLE_SNAP and math.tan(angle) < T_SNAP
    before, after, nm = cut(grid5(), 12, (math.cos(angle), math.sin(angle)))
    assert (after.node_count, after.tri_count) == (26, 32)
    np.testing.assert_array_equal(nm.node_source, [[12, 12]])
    np.testing.assert_array_equal(nm.tri_changed, [18, 20, 21])
    assert_rows(after, {18: [11, 25, 17], 20: [25, 13, 18], 21: [25, 18, 17]})
    assert_unchanged_except(before, after, nm.tri_changed)
    np.testing.assert_array_equal(after.crack_edges.nodes, [[25, 13], [13, 12], [12, 11], [11, 25]])
    np.testing.assert_allclose(after.crack_edges.arc, [[0, 1], [1, 0], [0, -1], [-1, 0]])


def test_a_split_below_the_quality_floor_snaps_instead():
    # At 9.09 degrees (t = 0.16) neither T_SNAP nor ANGLE_SNAP applies, but splitting the neighbour
    # (18, 13, 19) at q would leave (q, 13, 19) a sliver below the floor: the cut snaps to 12-13.
    t = 0.16
    angle = math.atan(t)
    assert angle > ANGLE_SNAP and T_SNAP < t < 1 - T_SNAP
    sliver = tri_quality(np.array([[3.0, 2.0 + t], [3.0, 2.0], [4.0, 3.0]]), np.array([[0, 1, 2]]))[0]
    assert sliver < QUALITY_FLOOR
    _, after, nm = cut(grid5(), 12, (math.cos(angle), math.sin(angle)))
    assert (after.node_count, after.tri_count) == (26, 32)
    assert_rows(after, {18: [11, 25, 17], 20: [25, 13, 18], 21: [25, 18, 17]})
    assert tri_quality(after.node_rest_position, after.tri_nodes).min() >= QUALITY_FLOOR


# -- the other cases ------------------------------------------------------------------------------

def test_q_on_the_outline_is_duplicated():
    # From node 6 = (1, 1) the downward ray meets the bottom edge 0-1 at (0.5, 0): no neighbour to
    # split, and the cut reaches the outline, so q gets two copies; the upward q is a crack tip.
    _, after, nm = cut(grid5(), 6, (-0.5, -1))
    assert (after.node_count, after.tri_count) == (29, 35)
    bottom = nodes_at(after, 0.5, 0.0)
    assert len(bottom) == 2 and all(len(tris_of(after, q)) == 1 for q in bottom)
    (top,) = nodes_at(after, 1.5, 2.0)
    assert len(tris_of(after, top)) == 4
    assert len(nodes_at(after, 1.0, 1.0)) == 2
    assert len(np.unique(after.pieces())) == 1


def test_cut_completing_a_separation_gives_two_pieces():
    # A strip one square high: from the bottom node 2 the ray at 63 degrees meets the top edge at
    # (2.5, 1), which is duplicated, as node 2 is: the strip falls into two pieces.
    strip = Model.from_mesh(grid_mesh(4.0, 1.0, 5, 2))
    _, after, _ = cut(strip, 2, (0.5, 1))
    assert len(nodes_at(after, 2.5, 1.0)) == 2 and len(nodes_at(after, 2.0, 0.0)) == 2
    assert len(np.unique(after.pieces())) == 2


def test_cut_from_a_node_on_a_crack_branches_into_its_material():
    _, flat, _ = cut(grid5(), 12, (1, 0))  # horizontal crack 11-12-13: 12 keeps the lower fan
    _, after, nm = cut(flat, 12, (0, 1))
    # The vertical line: the upward ray points into the crack gap, the downward one into the lower
    # fan, along edge 12-7; the crack id carries on.
    assert len(nodes_at(after, 2.0, 2.0)) == 3
    new_ends = after.node_rest_position[after.crack_edges.nodes[4:]]
    np.testing.assert_array_equal(np.sort(new_ends[:, :, 1], axis=1), [[1.0, 2.0]] * 2)
    np.testing.assert_array_equal(new_ends[:, :, 0], 2.0)
    np.testing.assert_array_equal(after.crack_edges.crack, 0)
    assert len(tris_of(after, 7)) == 6  # 7 is the new tip, still one fan


def test_cut_landing_on_a_crack_edge_splits_its_partner():
    _, crack, _ = cut(grid5(), 12, (0, 1))  # vertical crack 7-12-17 on x = 2
    # From 11 = (1, 2) along (1, 0.5): q = (2, 2.5), the middle of crack edge 12-17. The partner
    # edge on the right is split at the same point, so the pairing stays 1:1.
    _, after, _ = cut(crack, 11, (1, 0.5))
    ce = after.crack_edges
    at_q = np.abs(after.node_rest_position[ce.nodes] - (2.0, 2.5)).max(axis=2) < 1e-12  # (K, 2) ends at q
    first = ce.crack == 0
    assert at_q[first].any(axis=1).sum() == 4  # edge 12-17 and its partner, each now in two halves
    np.testing.assert_allclose(ce.arc[first][at_q[first]], 0.5, rtol=1e-15)  # arc interpolated at q
    np.testing.assert_array_equal(ce.crack[at_q.any(axis=1) & ~first], 1)  # the new cut is crack 1
    assert len(nodes_at(after, 2.0, 2.5)) == 3  # q duplicated on the cut side, one node on the other


def test_cut_across_a_slit_splits_the_slit_twin():
    mesh = polygon_mesh([[0, 0], [1, 0], [1, 1], [0, 1]], 0.2, slits=[[[0.2, 0.5], [0.8, 0.5]]])
    base = Model.from_mesh(mesh)
    split_twin = False
    for node in np.flatnonzero(np.abs(mesh.node_position[:, 1] - 0.5) > 0.05):  # aim at the slit
        m, _ = rebuild(copy_model(base), [])
        direction = (0.0, 0.5 - mesh.node_position[node, 1])
        twins = len(m.topology.slit_twin)
        after, _ = rebuild(m, [event(int(node), direction)])
        validate(after)
        split_twin |= len(after.topology.slit_twin) > twins
    assert split_twin


def test_several_events_in_one_call_and_a_skipped_one():
    before = grid5()
    model, nm = rebuild(copy_model(before), [event(12, (0, 1)), event(17, (0, 1)), event(12, (0, 1))])
    validate(model)
    # Event 0 cuts 7-12-17; event 1 carries the crack from its tip 17 up to 22 on the top edge;
    # event 2's node now lies on the crack and its line runs along the crack edges: skipped.
    assert [i for i, _ in nm.skipped_events] == [2]
    assert "does not enter the material" in nm.skipped_events[0][1]
    assert (nm.node_source < before.node_count).all()
    np.testing.assert_array_equal(nm.interpolate(before.node_rest_position), model.node_rest_position)
    assert len(nodes_at(model, 2.0, 4.0)) == 2 and len(nodes_at(model, 2.0, 3.0)) == 2
    ce = model.crack_edges
    np.testing.assert_array_equal(ce.crack, 0)
    top = np.flatnonzero((model.node_rest_position[ce.nodes][:, :, 1] == 4.0).any(axis=1))
    np.testing.assert_allclose(np.sort(ce.arc[top], axis=1), [[1.0, 2.0]] * 2)


def test_a_split_needing_three_sources_snaps_to_an_edge():
    # In one call: event 0 inserts q = 25 = (2.5, 3) on 18-17 (as in the first cut). Event 1's ray
    # from 18 = (3, 3) along (-1, 2) meets edge 23-25 at its middle, a point of three pre-call
    # nodes (23, 18, 17) that NodeMap cannot express: the cut takes the nearer edge, 18-23.
    before = grid5()
    model, nm = rebuild(copy_model(before), [event(12, (1, 2)), event(18, (-1, 2))])
    validate(model)
    assert nm.skipped_events == ()
    assert (nm.node_source < before.node_count).all()
    np.testing.assert_array_equal(nm.interpolate(before.node_rest_position), model.node_rest_position)
    assert not nodes_at(model, 2.75, 3.5)
    assert len(nodes_at(model, 3.0, 4.0)) == 2  # 18-23 reaches the top edge: 23 is duplicated


def test_fixed_and_loaded_nodes_through_control_remapped():
    model = grid5()
    fixed = model.node_rest_position[:, 1] == 0.0
    load = np.where((model.node_rest_position[:, 1] == 4.0)[:, None], [0.0, 1.0], 0.0)
    control = Control(fixed, load)
    state = State.at_rest(model)
    for node in (2, 7, 12, 17):  # tear the sheet from the clamped bottom up to the loaded top
        model, nm = rebuild(model, [event(node, (0, 1))])
        control, state = control.remapped(nm), state.remapped(nm)
        validate(model)
        assert nm.skipped_events == ()
    assert len(np.unique(model.pieces())) == 2
    bottom, top = nodes_at(model, 2.0, 0.0), nodes_at(model, 2.0, 4.0)
    assert control.node_fixed[bottom].all() and not control.node_fixed[top].any()
    np.testing.assert_allclose(control.node_load[top], [[0.0, 0.5]] * 2)
    np.testing.assert_allclose(control.node_load.sum(axis=0), load.sum(axis=0))
    np.testing.assert_array_equal(state.node_position, model.node_rest_position)
    # A node inserted on the clamped bottom edge (between fixed 1 and 2) is fixed, both copies.
    m2, nm2 = rebuild(grid5(), [event(7, (-0.5, -1))])
    c2 = Control(fixed, load).remapped(nm2)
    q = nodes_at(m2, 1.5, 0.0)
    assert len(q) == 2 and c2.node_fixed[q].all()


def _control_arrays(control: Control) -> dict:
    return {name: getattr(control, name).copy() for name in
            ("node_fixed", "node_fixed_dof", "node_load", "node_fixed_displacement")}


def test_control_remapped_in_a_chain_leaves_every_earlier_control_as_it_was():
    """Control.remapped extends the arrays in shared buffers' spare rows: each control of a chain
    must equal the remap of an independent copy and keep its own arrays unchanged after later
    remaps, also after a second remap of an older control (a branch) and the copy of a loaded
    node, which divides its load."""
    model = grid5()
    fixed = model.node_rest_position[:, 1] == 0.0
    load = np.where((model.node_rest_position[:, 1] == 4.0)[:, None], [0.0, 1.0], 0.0)
    disp = model.node_rest_position * [0.25, 0.5]  # distinct per node, so that a misplaced row shows
    chain, maps, models = [Control(fixed, load, disp)], [], []
    kept = [_control_arrays(chain[0])]

    def cut_next(node):
        nonlocal model
        models.append(copy_model(model))
        model, nm = rebuild(model, [event(node, (0, 1))])
        maps.append(nm)
        chain.append(chain[-1].remapped(nm))
        kept.append(_control_arrays(chain[-1]))

    for node in (2, 7, 12):
        cut_next(node)
    # The remaps after the first wrote the appended rows in place, behind the earlier views.
    assert all(np.shares_memory(a.node_load, b.node_load) for a, b in zip(chain[1:-1], chain[2:]))
    other, nm = rebuild(models[1], [event(11, (1, 1))])  # another rebuild of an older mesh
    branch = chain[1].remapped(nm)
    np.testing.assert_array_equal(branch.node_fixed_displacement[chain[1].node_count:],
                                  nm.appended(chain[1].node_fixed_displacement))
    cut_next(17)  # reaches the top edge: loaded node 22 is copied and shares its load with its copy
    assert (chain[-1].node_load[:, 1] == 0.5).sum() == 2
    np.testing.assert_allclose(chain[-1].node_load.sum(axis=0), load.sum(axis=0))
    for before, after, nm in zip(chain[:-1], chain[1:], maps):
        expected = _control_arrays(before.copy().remapped(nm))
        for name, value in _control_arrays(after).items():
            np.testing.assert_array_equal(value, expected[name], err_msg=name)
    for control, arrays in zip(chain, kept):
        for name, value in _control_arrays(control).items():
            np.testing.assert_array_equal(value, arrays[name], err_msg=name)
        assert control.prescribes_displacement == control.copy().prescribes_displacement


def test_control_remapped_through_a_map_of_another_mesh_raises():
    model = grid5()
    control = Control(model.node_rest_position[:, 1] == 0.0, np.zeros((25, 2)))
    model, nm = rebuild(model, [event(12, (0, 1))])
    grown = control.remapped(nm)
    with pytest.raises(ValueError, match="node map is of a mesh of 25 nodes"):
        grown.remapped(nm)


def test_prescribes_displacement_follows_the_remaps():
    """Control.prescribes_displacement (found once, then carried by each remap) against the arrays."""
    model = grid5()
    fixed = model.node_rest_position[:, 1] == 0.0
    clamped, pulled, free_only = np.zeros((25, 2)), np.where(fixed[:, None], [0.0, -0.1], 0.0), 1.0 - fixed[:, None]
    for disp in (clamped, pulled, free_only * [1.0, 1.0]):
        control, m = Control(fixed, np.zeros((25, 2)), disp), model
        assert control.prescribes_displacement == bool(np.any(disp[fixed]))
        for node in (2, 7):
            m, nm = rebuild(m, [event(node, (0, 1))])
            control = control.remapped(nm)
            given = control.node_fixed_displacement[control.node_fixed_dof]
            assert control.prescribes_displacement == bool(np.any(given))


# -- the interface --------------------------------------------------------------------------------

def test_bad_events_raise_before_any_change():
    model = grid5()
    model, _ = rebuild(model, [])
    snapshot = copy_model(model)
    for bad, field in [(FractureEvent(25, (1.0, 0.0)), "node"), (FractureEvent(-1, (1.0, 0.0)), "node"),
                       (FractureEvent(3.0, (1.0, 0.0)), "node"), (FractureEvent(12, (0.0, 0.0)), "normal"),
                       (FractureEvent(12, (math.nan, 1.0)), "normal"), (FractureEvent(12, (1.0, 0.0, 0.0)), "normal")]:
        with pytest.raises(RebuildError, match=rf"events\[1\]\.{field}"):
            rebuild(model, [event(12, (1, 0)), bad])
        np.testing.assert_array_equal(model.tri_nodes, snapshot.tri_nodes)
        validate(model)
    lonely = Model(np.vstack([grid5().node_rest_position, [[9.0, 9.0]]]), grid5().tri_nodes)
    with pytest.raises(RebuildError, match=r"events\[0\]\.node 25 belongs to no triangle"):
        rebuild(lonely, [FractureEvent(25, (1.0, 0.0))])
    twice = Model(grid5().node_rest_position, np.vstack([grid5().tri_nodes, grid5().tri_nodes[:1]]))
    with pytest.raises(RebuildError, match="same direction"):
        rebuild(twice, [])


def test_rebuild_consumes_its_input():
    model = grid5()
    after, _ = rebuild(model, [event(12, (1, 2))])
    again, _ = rebuild(after, [event(25, (1, 2))])
    for stale in (after,):
        with pytest.raises(RebuildError, match="consumed"):
            rebuild(stale, [event(12, (0, 1))])
        with pytest.raises(RebuildError, match="consumed"):
            validate(stale)
    validate(again)
    with pytest.raises(RebuildError, match="topology must be None or a Topology"):
        rebuild(Model(again.node_rest_position, again.tri_nodes, topology=object()), [])


def test_copy_model_is_independent_and_keeps_the_floor():
    model, _ = rebuild(grid5(), [event(12, (1, 2))])
    keep = copy_model(model)
    after, _ = rebuild(model, [event(25, (1, 2))])
    validate(keep)
    validate(after)
    assert keep.tri_count == 36 and keep.node_count == 28
    assert keep.topology is not after.topology and keep.topology.quality_floor == after.topology.quality_floor
    np.testing.assert_array_equal(keep.tri_nodes[28], [17, 25, 23])


def test_arrays_have_exact_shapes_and_buffers_are_reused():
    model, _ = rebuild(grid5(), [])
    topology = model.topology
    for node, direction in [(12, (1, 2)), (25, (1, 2)), (6, (1, 0))]:
        previous = model
        model, nm = rebuild(model, [event(node, direction)])
        assert model.topology is topology  # built once, then updated in place
        assert np.shares_memory(model.tri_nodes, previous.tri_nodes)  # no copy of the mesh per event
        assert model.node_rest_position.shape == (model.node_count, 2)
        assert model.tri_nodes.shape == (model.tri_count, 3) and model.tri_nodes.dtype == np.int32
        k = model.crack_edges.count
        assert model.crack_edges.arc.shape == (k, 2) and model.crack_edges.partner.shape == (k,)
        assert nm.node_source.shape == (nm.new_node_count - nm.old_node_count, 2)
        assert nm.node_source.dtype == np.int64 and nm.tri_source.dtype == np.int64
        assert nm.tri_source.shape == (model.tri_count - nm.old_tri_count,)


def test_validate_names_the_broken_invariant():
    with pytest.raises(RebuildError, match="quality"):
        validate(grid5(), quality_floor=0.9)
    # A node of one triangle inside the edge of another.
    pos = np.array([[0, 0], [2, 0], [1, 1], [1, 0], [0.5, -1], [1.5, -1]], dtype=np.float64)
    with pytest.raises(RebuildError, match="T-junction"):
        validate(Model(pos, np.array([[0, 1, 2], [3, 4, 5]], dtype=np.int32)))
    model = grid5()
    interior = CrackEdges(np.array([[12, 13], [13, 12]], np.int32), np.array([1, 0], np.int32),
                          np.zeros(2, np.int32), np.zeros((2, 2)))
    with pytest.raises(RebuildError, match="not a boundary edge"):
        validate(Model(model.node_rest_position, model.tri_nodes, crack_edges=interior))
    _, cracked, _ = first_cut()
    ce = cracked.crack_edges.copy()
    ce.partner[:] = [1, 0, 2, 3]
    with pytest.raises(RebuildError, match="1:1"):
        validate(Model(cracked.node_rest_position, cracked.tri_nodes, crack_edges=ce))
    ce = cracked.crack_edges.copy()
    ce.arc[0, 1] += 0.1
    with pytest.raises(RebuildError, match="arc"):
        validate(Model(cracked.node_rest_position, cracked.tri_nodes, crack_edges=ce))
    ce = cracked.crack_edges.copy()
    ce.crack = ce.crack[:2]
    with pytest.raises(RebuildError, match="crack_edges.crack has shape"):
        validate(Model(cracked.node_rest_position, cracked.tri_nodes, crack_edges=ce))
    with pytest.raises(RebuildError, match="mesh: .*inverted"):
        validate(Model(model.node_rest_position, model.tri_nodes[:, ::-1].copy()))


def test_validate_checks_the_incremental_topology():
    _, cracked, _ = first_cut()
    cracked.topology.tri_adj[0, 0] = 5
    with pytest.raises(RebuildError, match="tri_adj of triangle 0"):
        validate(cracked)
    _, cracked, _ = first_cut()
    cracked.topology.node_tri[12] = 0
    with pytest.raises(RebuildError, match="node_tri of node 12"):
        validate(cracked)
    _, cracked, _ = first_cut()
    cracked.topology.crack_of.popitem()
    with pytest.raises(RebuildError, match="crack_of"):
        validate(cracked)
