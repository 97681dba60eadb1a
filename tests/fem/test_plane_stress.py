"""The NumPy plane-stress CST of the refined solves (docs/method.md section 17)."""

import numpy as np

from warp_paper.fem.plane_stress import cst_stiffness, cst_stress, principal_stress
from warp_paper.mesh import polygon_mesh
from warp_paper.model import Material


def test_cst_stiffness_has_the_rigid_motions_as_its_null_space(rng):
    mesh = polygon_mesh([[0, 0], [1, 0], [1, 1], [0, 1]], 0.25)
    K = cst_stiffness(mesh.node_position, mesh.tri_nodes, Material(E=1.0, nu=0.3, t=1.0)).toarray()
    x = mesh.node_position
    rigid = [np.tile([1.0, 0.0], mesh.node_count), np.tile([0.0, 1.0], mesh.node_count),
             np.column_stack([-x[:, 1], x[:, 0]]).reshape(-1)]
    for mode in rigid:
        np.testing.assert_allclose(K @ mode, 0.0, atol=1e-12)
    np.testing.assert_allclose(K, K.T, atol=1e-14)
    assert np.linalg.eigvalsh(K)[3] > 1e-6  # exactly three zero modes


def test_cst_stress_of_a_linear_field_is_hooke_s_law(rng):
    mesh = polygon_mesh([[0, 0], [1, 0], [1, 1], [0, 1]], 0.3)
    material = Material(E=2.0e9, nu=0.25, t=1e-3)
    G = rng.normal(size=(2, 2)) * 1e-4
    stress, area = cst_stress(mesh.node_position, mesh.tri_nodes, mesh.node_position @ G.T, material)
    eps = 0.5 * (G + G.T)
    lam, mu = 2.0e9 * 0.25 / (1 - 0.25 ** 2), 2.0e9 / 2.5
    want = 2 * mu * eps + lam * np.trace(eps) * np.eye(2)
    np.testing.assert_allclose(stress, np.broadcast_to(want, stress.shape), rtol=1e-10, atol=1e-6)
    assert abs(area.sum() - 1.0) < 1e-12  # the unit square


def test_principal_stress_against_eigh(rng):
    a = rng.normal(size=(200, 2, 2))
    sym = 0.5 * (a + np.swapaxes(a, 1, 2))
    value, direction = principal_stress(sym)
    w, v = np.linalg.eigh(sym)
    np.testing.assert_allclose(value, w[:, 1], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(np.abs(np.einsum("ni,ni->n", direction, v[:, :, 1])), 1.0, rtol=1e-9)
