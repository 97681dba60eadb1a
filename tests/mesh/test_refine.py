"""Newest-vertex bisection around points (docs/method.md section 17)."""

import numpy as np
import pytest

from warp_paper.geometry import signed_areas
from warp_paper.mesh import Mesh, equilateral_mesh, polygon_mesh
from warp_paper.mesh.refine import refine_near


@pytest.mark.parametrize("kind", ["polygon", "equilateral"])
def test_refinement_is_conforming_keeps_the_nodes_and_the_area(kind):
    if kind == "polygon":
        base = polygon_mesh([[0, 0], [1, 0], [1, 0.6], [0, 0.6]], 0.1, slits=[[[0.3, 0.3], [0.6, 0.3]]])
    else:
        base = equilateral_mesh(1.0, 0.6, 0.1)
    centre = np.array([[0.6, 0.3], [0.1, 0.1]])
    out = refine_near(base.node_position, base.tri_nodes, centre, np.array([0.15, 0.1]), 3)
    Mesh(out.node_position, out.tri_nodes)  # valid: positive areas, manifold, no bow-ties
    np.testing.assert_array_equal(out.node_position[: base.node_count], base.node_position)
    assert signed_areas(out.node_position, out.tri_nodes).sum() == pytest.approx(
        signed_areas(base.node_position, base.tri_nodes).sum(), rel=1e-12)
    # No T-junction: every appended node is the midpoint of its sources and lies on no other edge's
    # inside, so each edge of the refined mesh is in one or two triangles (checked by Mesh) and
    # the boundary length is unchanged.
    def boundary_length(m):
        a, b = Mesh(m[0], m[1]).boundary_edges()
        return np.linalg.norm(m[0][a] - m[0][b], axis=1).sum()
    assert boundary_length((out.node_position, out.tri_nodes)) == pytest.approx(
        boundary_length((base.node_position, base.tri_nodes)), rel=1e-12)
    sources = out.node_position[out.node_source]
    np.testing.assert_allclose(out.node_position[base.node_count:], 0.5 * (sources[:, 0] + sources[:, 1]))
    # Each level halves the size near the centres: three levels make it 1/8 there.
    x = out.node_position[out.tri_nodes]
    near = np.linalg.norm(x.mean(axis=1) - centre[0], axis=1) < 0.02
    size = np.linalg.norm(x[:, 1] - x[:, 0], axis=1)
    assert size[near].max() < 0.1 / 4


def test_a_mirror_image_is_refined_as_the_mirror_image():
    base = equilateral_mesh(1.0, 0.6, 0.1)
    centre = np.array([[0.3, 0.3], [0.7, 0.3]])
    out = refine_near(base.node_position, base.tri_nodes, centre, np.array([0.15, 0.15]), 3)
    tris = {tuple(sorted(map(tuple, np.round(out.node_position[t], 9).tolist()))) for t in out.tri_nodes}
    mirrored = {tuple(sorted(map(tuple, np.round(np.column_stack([1.0 - out.node_position[t, 0],
                                                                   out.node_position[t, 1]]), 9).tolist())))
                for t in out.tri_nodes}
    assert tris == mirrored
