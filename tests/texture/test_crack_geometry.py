"""Crack polylines and torn-edge strips (warp_paper/texture/crack_geometry.py, docs/method.md section 8): shared arc
length on both sides, and mitred joints with neither gap nor overlap at any corner angle."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from warp_paper.model import CrackEdges
from warp_paper.texture.crack_geometry import CrackPolylines, crack_polylines, crack_strips, strip_mesh
from warp_paper.texture.figures import straight_tear

MITER_LIMIT = 4.0


def _polyline(points, side=1) -> CrackPolylines:
    points = np.asarray(points, dtype=np.float64)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    n = len(points)
    return CrackPolylines(points, s, np.arange(n, dtype=np.int32), np.array([0, n]),
                          np.array([side], np.int8), np.array([0], np.int32), np.arange(n - 1))


def _tri_areas(mesh) -> np.ndarray:
    p, t = mesh.vertex_position, mesh.tri_vertices
    a, b, c = (p[t[:, k]] for k in range(3))
    return 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


def _coverage_count(mesh, points) -> np.ndarray:
    """(P,) how many triangles hold each point strictly inside."""
    p, t = mesh.vertex_position, mesh.tri_vertices
    count = np.zeros(points.shape[0], dtype=int)
    for k in range(t.shape[0]):
        a, b, c = p[t[k]]
        d = [(q1[0] - q0[0]) * (points[:, 1] - q0[1]) - (q1[1] - q0[1]) * (points[:, 0] - q0[0])
             for q0, q1 in ((a, b), (b, c), (c, a))]
        count += (d[0] > 0) & (d[1] > 0) & (d[2] > 0)
    return count


def _corner_correction(width, theta, convex):
    """Area the joint adds to two width-wide rectangles ending square at a corner turning by
    theta: the miter kite (or the bevel wedge) on the convex side, minus the rectangles' double
    counted kite on the concave side."""
    if not convex:
        return -width ** 2 * np.tan(theta / 2)
    if 1.0 / np.cos(theta / 2) > MITER_LIMIT:
        return 0.5 * width ** 2 * np.sin(theta)
    return width ** 2 * np.tan(theta / 2)


def _points_near(polyline, width, rng, count=20000):
    """Random points within 1.5 widths of the polyline, half of them near its corners."""
    p = polyline.point_position
    seg = rng.integers(0, len(p) - 1, count)
    t = rng.uniform(-0.05, 1.05, count)
    base = p[seg] + t[:, None] * (p[seg + 1] - p[seg])
    corner = p[rng.integers(1, len(p) - 1, count // 2)] if len(p) > 2 else base[: count // 2]
    base[: count // 2] = corner
    return base + rng.uniform(-1.5 * width, 1.5 * width, (count, 2))


ANGLES = [1, 2, 5, 10, 20, 28, 29, 30, 45, 60, 90, 120, 150, 170, 178, 179]


@pytest.mark.parametrize("alpha", ANGLES)
@pytest.mark.parametrize("turn", [1, -1])
@pytest.mark.parametrize("side", [1, -1])
@pytest.mark.parametrize("widths", [(1e-3, 1e-3), (1e-3, 2.5e-3)], ids=["equal", "unequal"])
def test_miter_joint_has_no_gap_and_no_overlap(alpha, turn, side, widths, rng):
    """Corner angle alpha between the two segments (180 would be straight): the triangles' areas
    add up to the strip's exact area, none is inverted, and no point is covered twice."""
    inner, outer = widths
    theta = np.pi - np.radians(alpha)
    d_out = np.array([np.cos(turn * theta), np.sin(turn * theta)])
    line = _polyline([[-1.0, 0.0], [0.0, 0.0], d_out], side)
    mesh = strip_mesh(line, inner, outer, MITER_LIMIT)
    area = _tri_areas(mesh)
    # Left turns put the right side outside the corner; side +1's outward normal is its right.
    outer_convex = turn * side > 0
    exact = (2.0 * (inner + outer) + _corner_correction(outer, theta, outer_convex)
             + _corner_correction(inner, theta, not outer_convex))
    assert area.min() > 0
    np.testing.assert_allclose(area.sum(), exact, rtol=1e-9)
    assert _coverage_count(mesh, _points_near(line, max(widths), rng)).max() <= 1


@pytest.mark.parametrize("alpha", [1, 5, 20, 60])
@pytest.mark.parametrize("lengths", [(0.02, 0.02), (0.005, 0.05)])
def test_sharp_corner_on_short_segments_narrows_instead_of_folding(alpha, lengths, rng):
    # The concave miter point would lie up to 115 widths down segments only 0.5-5 widths long.
    theta = np.pi - np.radians(alpha)
    line = _polyline([[-lengths[0], 0.0], [0.0, 0.0], lengths[1] * np.array([np.cos(theta), np.sin(theta)])])
    mesh = strip_mesh(line, 0.01, 0.01)
    assert _tri_areas(mesh).min() > 0
    assert _coverage_count(mesh, _points_near(line, 0.01, rng)).max() <= 1


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.floats(0.2, 1.0), st.floats(-170.0, 170.0)), min_size=2, max_size=8),
       st.sampled_from([1, -1]))
def test_zigzag_strip_area_is_exact(segments, side):
    width = 1e-3
    heading, points, exact = 0.0, [np.zeros(2)], 0.0
    for k, (length, turn_deg) in enumerate(segments):
        if k:
            theta = np.radians(abs(turn_deg))
            heading += np.radians(turn_deg)
            outer_convex = np.sign(turn_deg) * side > 0
            exact += (_corner_correction(width, theta, outer_convex)
                      + _corner_correction(width, theta, not outer_convex))
        points.append(points[-1] + length * np.array([np.cos(heading), np.sin(heading)]))
        exact += 2 * width * length
    mesh = strip_mesh(_polyline(points, side), width, width, MITER_LIMIT)
    area = _tri_areas(mesh)
    assert area.min() > 0
    np.testing.assert_allclose(area.sum(), exact, rtol=1e-9)


def test_straight_strip_uv_is_arc_length_and_perpendicular_offset():
    line = _polyline([[0.0, 0.0], [0.3, 0.0], [0.7, 0.0], [1.0, 0.0]], side=1)
    mesh = strip_mesh(line, 0.01, 0.02)
    # Side +1 keeps its paper on the left (y > 0), so o > 0 lies below the line.
    np.testing.assert_allclose(mesh.vertex_uv[:, 1], -mesh.vertex_position[:, 1], atol=1e-15)
    np.testing.assert_allclose(mesh.vertex_uv[:, 0], mesh.vertex_position[:, 0], atol=1e-15)
    o_erase = mesh.vertex_uv[mesh.tri_vertices[: mesh.erase_tri_count], 1]
    o_add = mesh.vertex_uv[mesh.tri_vertices[mesh.erase_tri_count:], 1]
    assert (o_erase <= 0).all() and (o_add >= 0).all()


@pytest.mark.parametrize("nodes", [8, 24])
@pytest.mark.parametrize("tip", [False, True], ids=["through", "tip"])
def test_both_sides_share_arc_length_at_each_material_point(nodes, tip):
    k = (nodes - 1) // 2 + 1
    end = (k / (nodes - 1),) * 2 if tip else (1.0, 1.0)
    model, drawn = straight_tear(nodes, (0.0, 0.0), end, opening=0.05, warp=0.02)
    pl = crack_polylines(model.crack_edges, drawn)
    assert pl.polyline_count == 2 and sorted(pl.polyline_side.tolist()) == [-1, 1]
    rest = model.node_rest_position
    sides = [slice(pl.polyline_start[k], pl.polyline_start[k + 1]) for k in range(2)]
    for sl in sides:
        assert (np.diff(pl.point_s[sl]) > 0).all()
        np.testing.assert_array_equal(pl.point_position[sl], drawn[pl.point_node[sl]])
    np.testing.assert_array_equal(pl.point_s[sides[0]], pl.point_s[sides[1]])
    np.testing.assert_allclose(rest[pl.point_node[sides[0]]], rest[pl.point_node[sides[1]]], atol=1e-15)
    assert sorted(pl.edge_order.tolist()) == list(range(model.crack_edges.count))
    # A crack tip is one node that both sides end on.
    assert (pl.point_node[sides[0]][-1] == pl.point_node[sides[1]][-1]) == tip


def test_polylines_follow_new_positions_without_rechaining():
    model, drawn = straight_tear(8, (0.0, 0.0), (1.0, 1.0), opening=0.05)
    moved = drawn + np.array([0.1, -0.2]) + 0.01 * np.sin(7 * drawn)
    again = crack_polylines(model.crack_edges, moved)
    np.testing.assert_array_equal(crack_polylines(model.crack_edges, drawn).at(moved).point_position,
                                  again.point_position)


def test_inner_half_lies_over_the_sides_own_paper():
    y_cut, opening, width = 3 / 7, 0.1, 0.01
    model, drawn = straight_tear(8, (0.0, y_cut), (1.0, y_cut), opening=opening)
    mesh = crack_strips(model.crack_edges, drawn, width)
    # Each drawn edge lies opening / 2 from the cut line; the gap is between them.
    depth = np.abs(mesh.vertex_position[:, 1] - y_cut) - 0.5 * opening
    o = mesh.vertex_uv[:, 1]
    np.testing.assert_allclose(depth, -o, atol=1e-12)
    assert (o[np.unique(mesh.tri_vertices[: mesh.erase_tri_count])] <= 0).all()
    assert (o[np.unique(mesh.tri_vertices[mesh.erase_tri_count:])] >= 0).all()


def test_bad_crack_edges_are_rejected():
    model, drawn = straight_tear(8, (0.0, 0.0), (1.0, 1.0))
    ce = model.crack_edges
    bad = ce.copy()
    bad.nodes[0, 0] = drawn.shape[0]
    with pytest.raises(ValueError, match="crack_edges.nodes index out of range"):
        crack_polylines(bad, drawn)
    bad = ce.copy()
    bad.arc[0] = bad.arc[0, 0]
    with pytest.raises(ValueError, match="distinct ends"):
        crack_polylines(bad, drawn)
    bad = CrackEdges(np.concatenate([ce.nodes, ce.nodes[:1]]), np.concatenate([ce.partner, [0]]).astype(np.int32),
                     np.concatenate([ce.crack, [0]]).astype(np.int32), np.concatenate([ce.arc, ce.arc[:1]]))
    with pytest.raises(ValueError, match="branches"):
        crack_polylines(bad, drawn)
    with pytest.raises(ValueError, match="node_position"):
        crack_polylines(ce, drawn[:, :1])
    with pytest.raises(ValueError, match="inner_width"):
        crack_strips(ce, drawn, -1.0)
