"""The solve on the sheet refined around its tips (docs/method.md section 17)."""

import numpy as np
import pytest
import scipy.sparse.linalg as spla

from warp_paper.errors import SingularSystemError
from warp_paper.fem.plane_stress import cst_stiffness
from warp_paper.fracture import tipsolve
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


@pytest.fixture(params=["sksparse", "cholespy"])
def binding(request, monkeypatch):
    """The refined solve's CHOLMOD binding: scikit-sparse (where installed, the default) or cholespy."""
    if request.param == "sksparse" and tipsolve.cholmod is None:
        pytest.skip("scikit-sparse is not installed (pip install 'warp-paper[sksparse]')")
    if request.param == "cholespy":
        monkeypatch.setattr(tipsolve, "cholmod", None)
    return request.param


def test_the_refined_solve_equals_a_sparse_direct_solve_with_either_binding(binding, rng):
    """A loaded sheet, fixed along its bottom: the displacement of the refined solve is scipy's
    spsolve of the same refined system, to 1e-10 of its largest value."""
    base = polygon_mesh([[0, 0], [1, 0], [1, 0.5], [0, 0.5]], 0.08)
    material = Material(E=2.0e9, nu=0.3, t=1e-3)
    fixed = np.zeros((base.node_count, 2), bool)
    fixed[base.node_position[:, 1] < 1e-9] = True
    load = np.where(base.node_position[:, 1:] > 0.5 - 1e-9, rng.normal(size=(base.node_count, 2)), 0.0)
    mesh, u = solve_refined(base.node_position, base.tri_nodes, material, load, fixed, np.zeros_like(load),
                            np.array([[0.3, 0.25], [0.7, 0.2]]), np.array([0.08, 0.08]))
    K = cst_stiffness(mesh.node_position, mesh.tri_nodes, material).tocsc()
    free = np.flatnonzero(~mesh.appended(fixed, combine=np.logical_and).reshape(-1))
    rhs = np.zeros(2 * mesh.node_position.shape[0])
    rhs[: load.size] = load.reshape(-1)
    expected = np.zeros_like(rhs)
    expected[free] = spla.spsolve(K[free][:, free], rhs[free])
    np.testing.assert_allclose(u.reshape(-1), expected, rtol=0, atol=1e-10 * np.abs(expected).max())


def test_a_refined_system_with_a_rigid_mode_is_named_singular_with_either_binding(binding):
    """Nothing fixed: the refined stiffness has rigid-body modes, and the solve says so."""
    base = polygon_mesh([[0, 0], [1, 0], [1, 0.5], [0, 0.5]], 0.1)
    material = Material(E=2.0e9, nu=0.3, t=1e-3)
    none = np.zeros((base.node_count, 2), bool)
    with pytest.raises(SingularSystemError, match="not positive definite"):
        solve_refined(base.node_position, base.tri_nodes, material, np.ones((base.node_count, 2)), none,
                      np.zeros((base.node_count, 2)), np.array([[0.5, 0.25]]), np.array([0.1]))
