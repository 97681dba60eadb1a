"""The near-tip field (docs/method.md sections 16-18): Williams' fields, the interaction integral
on an imposed K_I / K_II field, the MTS angle, tip finding."""

import math

import numpy as np
import pytest

from warp_paper.fracture.tipfield import find_tips, interaction_integral, mts_angle, mts_equivalent, williams_field
from warp_paper.mesh import equilateral_mesh, polygon_mesh

E, NU = 3.0e9, 0.3


@pytest.mark.parametrize("mode", [1, 2])
def test_williams_gradient_and_stress_agree_with_its_displacement(mode, rng):
    points = rng.normal(size=(40, 2))
    u, du_dx, stress = williams_field(points, mode, E, NU)
    d = 1e-6
    ux = (williams_field(points + [d, 0], mode, E, NU)[0] - williams_field(points - [d, 0], mode, E, NU)[0]) / (2 * d)
    uy = (williams_field(points + [0, d], mode, E, NU)[0] - williams_field(points - [0, d], mode, E, NU)[0]) / (2 * d)
    np.testing.assert_allclose(du_dx, ux, rtol=1e-6, atol=1e-8 * np.abs(ux).max())
    shear = 0.5 * (ux[:, 1] + uy[:, 0])
    eps = np.stack([np.stack([ux[:, 0], shear], 1), np.stack([shear, uy[:, 1]], 1)], 1)
    lam, mu = E * NU / (1 - NU ** 2), E / (2 * (1 + NU))  # plane stress
    hooke = 2 * mu * eps + lam * np.trace(eps, axis1=1, axis2=2)[:, None, None] * np.eye(2)
    np.testing.assert_allclose(stress, hooke, rtol=1e-5, atol=1e-6 * np.abs(stress).max())


def _imposed(mesh, k_one, k_two):
    """The Williams displacement of (K_I, K_II) about the mesh's one tip, in the tip's frame; a node
    on a crack face takes the side of its triangles."""
    tips = find_tips(mesh.node_position, mesh.tri_nodes)
    assert tips.count == 1
    p = tips.node[0]
    e1 = tips.axis[0]
    frame = np.array([e1, [-e1[1], e1[0]]])
    local = (mesh.node_position - mesh.node_position[p]) @ frame.T
    centroid = (mesh.node_position[mesh.tri_nodes].mean(axis=1) - mesh.node_position[p]) @ frame.T
    side = np.zeros(mesh.node_count)
    np.add.at(side, mesh.tri_nodes.reshape(-1), np.repeat(np.sign(centroid[:, 1]), 3))
    face = (np.abs(local[:, 1]) < 1e-12) & (local[:, 0] < 0)
    local[face, 1] = np.copysign(1e-300, side[face])  # theta = +pi on the upper face, -pi on the lower
    local[p] = [1e-300, 0.0]
    u = k_one * williams_field(local, 1, E, NU)[0] + k_two * williams_field(local, 2, E, NU)[0]
    return tips, u @ frame


@pytest.mark.parametrize("kind", ["polygon", "equilateral"])
@pytest.mark.parametrize("h", [0.02, 0.005])
def test_the_interaction_integral_returns_an_imposed_field_s_k(kind, h):
    """Within 2% at h = 20 and 5 mm on a 0.2 m sheet, for both mesh kinds (an edge slit of 0.1 m,
    the tip's frame rotated by 30 degrees so that the axes are no mesh lines)."""
    slit = [[0.0, 0.1], [0.1, 0.1]]
    mesh = polygon_mesh([[0, 0], [0.2, 0], [0.2, 0.2], [0, 0.2]], h, slits=[slit]) if kind == "polygon" else \
        equilateral_mesh(0.2, 0.2, h, slits=[slit])
    c, s = math.cos(math.radians(30)), math.sin(math.radians(30))
    mesh = mesh.transformed(np.array([[c, -s], [s, c]]), offset=(0.3, -0.1))
    k_one, k_two = 2.0e6, 0.7e6
    tips, u = _imposed(mesh, k_one, k_two)
    size = tips.size[0]
    got = interaction_integral(mesh.node_position, mesh.tri_nodes, u, E, NU, mesh.node_position[tips.node[0]],
                               tips.axis[0], 2 * size, 3 * size)
    np.testing.assert_allclose(got, [k_one, k_two], rtol=0, atol=0.02 * k_one)
    theta = mts_angle(*got)
    assert math.degrees(abs(theta - mts_angle(k_one, k_two))) < 1.0


def test_mts_angle_and_its_equivalent_k():
    assert mts_angle(1.0, 0.0) == 0.0
    assert math.degrees(mts_angle(0.0, 1.0)) == pytest.approx(-2 * math.degrees(math.atan(1 / math.sqrt(2))))
    for beta, want in ((30, -60.0), (45, -53.13), (60, -43.23)):
        b = math.radians(beta)
        assert math.degrees(mts_angle(math.sin(b) ** 2, math.sin(b) * math.cos(b))) == pytest.approx(want, abs=0.01)
    # K_eq is the largest tangential stress intensity over the directions, reached at theta_c.
    for k1, k2 in ((1.0, 0.3), (0.4, 1.0), (1.0, -0.8), (-0.2, 1.0)):
        theta = np.linspace(-np.pi + 1e-3, np.pi - 1e-3, 20001)
        sweep = mts_equivalent(k1, k2, theta)
        assert mts_equivalent(k1, k2, mts_angle(k1, k2)) == pytest.approx(sweep.max(), rel=1e-6)
    assert mts_angle(-1.0, 0.0) == 0.0  # a closing crack does not kink


def test_tips_are_the_ends_of_slits_and_point_into_the_material():
    mesh = polygon_mesh([[0, 0], [0.2, 0], [0.2, 0.2], [0, 0.2]], 0.01, slits=[[[0.06, 0.1], [0.14, 0.1]]])
    tips = find_tips(mesh.node_position, mesh.tri_nodes)
    order = np.argsort(mesh.node_position[tips.node, 0])
    np.testing.assert_allclose(mesh.node_position[tips.node[order]], [[0.06, 0.1], [0.14, 0.1]], atol=1e-12)
    np.testing.assert_allclose(tips.axis[order], [[-1, 0], [1, 0]], atol=1e-12)
    # The domain may reach the other tip's neighbourhood (0.08 m away) but not the outline (0.06 m).
    np.testing.assert_allclose(tips.reach, 0.9 * 0.06, rtol=0.05)
    edge = polygon_mesh([[0, 0], [0.2, 0], [0.2, 0.2], [0, 0.2]], 0.01, slits=[[[0.0, 0.1], [0.05, 0.1]]])
    tip = find_tips(edge.node_position, edge.tri_nodes)
    assert tip.count == 1 and np.allclose(edge.node_position[tip.node[0]], [0.05, 0.1])
    assert tip.reach[0] == pytest.approx(0.9 * 0.05, rel=0.1)  # the slit's mouth on the outline bounds it
    plain = polygon_mesh([[0, 0], [0.2, 0], [0.2, 0.2], [0, 0.2]], 0.02)
    assert find_tips(plain.node_position, plain.tri_nodes).count == 0
