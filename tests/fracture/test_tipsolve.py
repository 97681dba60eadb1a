"""The solve on the sheet refined around its tips (docs/method.md section 17)."""

import numpy as np

from warp_paper.fracture.tipsolve import solve_refined
from warp_paper.mesh import polygon_mesh
from warp_paper.model import Material


def test_the_refined_solve_is_the_fe_solve_of_the_refined_mesh(rng):
    """With a linear displacement prescribed on the outline, the refined solve reproduces it
    (a patch test), and its appended nodes carry the sources' fixed flags and values."""
    base = polygon_mesh([[0, 0], [1, 0], [1, 0.5], [0, 0.5]], 0.1)
    material = Material(E=2.0e9, nu=0.25, t=1e-3)
    G = rng.normal(size=(2, 2)) * 1e-4
    exact = base.node_position @ G.T
    fixed = np.zeros((base.node_count, 2), bool)
    fixed[base.boundary_nodes()] = True
    mesh, u = solve_refined(base.node_position, base.tri_nodes, material, np.zeros((base.node_count, 2)), fixed,
                            exact, np.array([[0.5, 0.25]]), np.array([0.1]))
    assert mesh.node_position.shape[0] > base.node_count
    np.testing.assert_allclose(u, mesh.node_position @ G.T, rtol=0, atol=1e-12 * np.abs(exact).max())
