"""Edge tractions and their consistent nodal loads (docs/method.md section 21)."""

import numpy as np
import pytest

from warp_paper.app.config import build
from warp_paper.errors import InputError
from warp_paper.fem.traction import traction_loads
from warp_paper.mesh import polygon_mesh
from warp_paper.mesh.refine import refine_near


def _scene(load):
    return {"mesh": {"kind": "polygon", "outline": [[0, 0], [0.2, 0], [0.2, 0.2], [0, 0.2]], "edge_length": 0.03},
            "boundary": {"fixed": [{"edge": "bottom"}]}, "load": {"loads": [load]},
            "run": {"mode": "elastic", "element": "cst"}}


def test_a_whole_edge_traction_equals_the_same_total_force():
    by_total = build("a", _scene({"edge": "top", "total_force": [2.0, -1.0]})).control
    by_traction = build("b", _scene({"edge": "top", "traction": [10.0, -5.0]})).control  # x 0.2 m
    np.testing.assert_allclose(by_traction.node_load, by_total.node_load, rtol=1e-12, atol=1e-15)
    # total_force keeps the same nodal loads and records its traction for refined solves
    np.testing.assert_allclose(by_total.edge_traction[:, 4:], [[10.0, -5.0]] * len(by_total.edge_traction))


def test_a_traction_in_a_box_loads_exactly_the_part_of_the_edge_inside_it():
    control = build("c", _scene({"edge": "top", "box": [0.0, 0.0, 0.0999, 0.2], "traction": [-80.0, 0.0]})).control
    np.testing.assert_allclose(control.node_load.sum(axis=0), [-80.0 * 0.0999, 0.0], rtol=1e-12)
    segments = control.edge_traction
    assert segments[:, [0, 2]].max() == pytest.approx(0.0999)


def test_a_refined_mesh_carries_the_same_resultant_and_moment():
    mesh = polygon_mesh([[0, 0], [0.2, 0], [0.2, 0.2], [0, 0.2]], 0.03)
    segments = np.array([[0.0, 0.2, 0.0999, 0.2, -80.0, 0.0], [0.1001, 0.2, 0.2, 0.2, 80.0, 30.0]])
    coarse = traction_loads(mesh.node_position, mesh.tri_nodes, segments)
    fine = refine_near(mesh.node_position, mesh.tri_nodes, np.array([[0.1, 0.2]]), np.array([0.05]), 3)
    refined = traction_loads(fine.node_position, fine.tri_nodes, segments)
    for loads, x in ((coarse, mesh.node_position), (refined, fine.node_position)):
        np.testing.assert_allclose(loads.sum(axis=0), [-80.0 * 0.0999 + 80.0 * 0.0999, 30.0 * 0.0999], rtol=1e-12,
                                   atol=1e-12)
        moment = np.sum(x[:, 0] * loads[:, 1] - x[:, 1] * loads[:, 0])
        # about the origin: -y t_x over both, x t_y over the right part
        want = -0.2 * (-80.0 * 0.0999 + 80.0 * 0.0999) + 30.0 * (0.2 ** 2 - 0.1001 ** 2) / 2
        assert moment == pytest.approx(want, rel=1e-12, abs=1e-14)
    # the refined boundary carries the load closer to the jump: less of it on the coarse nodes
    assert np.abs(refined[: mesh.node_count]).sum() < np.abs(coarse).sum()


def test_a_traction_region_must_cover_some_boundary():
    with pytest.raises(InputError, match="covers no part"):
        build("d", _scene({"box": [0.05, 0.05, 0.1, 0.1], "traction": [1.0, 0.0]}))
