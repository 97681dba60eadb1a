"""Polygon layouts checked before Triangle runs (warp_paper/mesh/layout.py), and the mesh-size estimates
that refuse a mesh before it is made (warp_paper/mesh/generators.py, config.build_mesh)."""

import numpy as np
import pytest

from warp_paper.errors import MeshError
from warp_paper.mesh import (
    equilateral_mesh,
    equilateral_node_count,
    grid_mesh,
    grid_node_count,
    polygon_mesh,
    polygon_node_count,
)
from warp_paper.mesh.layout import check_layout

SQUARE = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
# A U shape: the notch between x = 0.4 and 0.6 reaches down to y = 0.3.
U_SHAPE = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.6, 1.0], [0.6, 0.3], [0.4, 0.3], [0.4, 1.0], [0.0, 1.0]])


def circle(cx, cy, r, n=32):
    a = 2 * np.pi * np.arange(n) / n
    return np.column_stack([cx + r * np.cos(a), cy + r * np.sin(a)])


@pytest.mark.parametrize("holes, slits", [
    ([circle(0.5, 0.5, 0.2)], []),
    ([circle(0.25, 0.25, 0.1), circle(0.75, 0.75, 0.1)], []),
    ([], [np.array([[0.0, 0.5], [0.3, 0.5]])]),                       # an edge notch: one end on the outline
    ([], [np.array([[0.0, 0.5], [1.0, 0.5]])]),                       # a cut right across
    ([circle(0.5, 0.5, 0.2)], [np.array([[0.7, 0.5], [0.9, 0.5]])]),  # a crack from the hole's edge
])
def test_a_valid_layout_passes(holes, slits):
    check_layout(SQUARE, holes, slits)


@pytest.mark.parametrize("holes, words", [
    ([circle(2.0, 2.0, 0.1)], "holes[0] is not inside"),                  # outside the sheet
    ([circle(0.5, 0.5, 3.0)], "holes[0] is not inside"),                  # larger than the sheet
    ([circle(0.95, 0.5, 0.1)], "holes[0] is not inside"),                 # crossing the outline
    ([np.array([[0.0, 0.2], [0.5, 0.2], [0.5, 0.6]])], "holes[0] is not inside"),  # a vertex on the outline
    ([circle(0.4, 0.5, 0.2), circle(0.6, 0.5, 0.2)], "holes[1] overlaps holes[0]"),
    ([circle(0.5, 0.5, 0.3), circle(0.5, 0.5, 0.1)], "holes[1] overlaps holes[0]"),  # one inside the other
    ([circle(0.5, 0.5, 0.1), circle(0.5, 0.5, 0.3)], "holes[1] overlaps holes[0]"),
])
def test_a_hole_outside_across_or_over_another_is_refused(holes, words):
    with pytest.raises(MeshError, match=words.replace("[", r"\[").replace("]", r"\]")):
        check_layout(SQUARE, holes, [])


@pytest.mark.parametrize("outline, holes, slit, words", [
    (SQUARE, [], [[1.5, 0.5], [2.0, 0.5]], "is not inside the outline"),
    (SQUARE, [], [[0.5, 0.5], [1.5, 0.5]], "is not inside the outline"),
    (SQUARE, [], [[0.0, 0.0], [1.0, 0.0]], "is not inside the outline"),      # along the edge
    (U_SHAPE, [], [[0.2, 0.6], [0.8, 0.6]], "is not inside the outline"),     # across the notch
    (SQUARE, [circle(0.5, 0.5, 0.2)], [[0.1, 0.5], [0.9, 0.5]], "runs into holes[0]"),
    (SQUARE, [circle(0.5, 0.5, 0.2)], [[0.45, 0.5], [0.55, 0.5]], "runs into holes[0]"),
])
def test_a_slit_outside_the_sheet_or_into_a_hole_is_refused(outline, holes, slit, words):
    with pytest.raises(MeshError, match=words.replace("[", r"\[").replace("]", r"\]")) as info:
        check_layout(outline, holes, [np.array(slit, dtype=float)])
    assert info.value.field == "slits[0]"


def test_a_polygon_mesh_checks_its_layout_before_triangle_runs(monkeypatch):
    import triangle

    def refuse(*args, **kwargs):
        raise AssertionError("Triangle must not run on a bad layout")

    monkeypatch.setattr(triangle, "triangulate", refuse)
    with pytest.raises(MeshError, match="not inside"):
        polygon_mesh(SQUARE, 0.1, holes=[circle(0.95, 0.5, 0.2)])


@pytest.mark.parametrize("nx, ny", [(2, 2), (8, 8), (13, 5)])
def test_the_grid_estimate_is_the_grid_node_count(nx, ny):
    assert grid_node_count(nx, ny) == grid_mesh(1.0, 0.5, nx, ny).node_count


@pytest.mark.parametrize("width, height, h", [(0.2, 0.2, 0.008), (1.0, 0.3, 0.05), (0.1, 0.4, 0.013)])
def test_the_equilateral_estimate_is_its_node_count(width, height, h):
    assert equilateral_node_count(width, height, h) == equilateral_mesh(width, height, h).node_count


@pytest.mark.parametrize("size, h", [(0.2, 0.02), (0.2, 0.04), (1.0, 0.05), (1.0, 0.1), (10.0, 1.0)])
def test_the_polygon_estimate_bounds_the_mesh_from_above_and_not_far(size, h):
    outline = SQUARE * size
    estimate = polygon_node_count(outline, h)
    nodes = polygon_mesh(outline, h).node_count
    assert nodes <= estimate <= 1.6 * nodes
