"""Physical identities of the analysis (docs/method.md sections 2-6) and hand-computed stiffness."""

import numpy as np
import pytest
import reference as ref
from helpers import analysis, device_mesh

from warp_paper import Control, Material, Model, polygon_mesh
from warp_paper.fem.assembly import apply_stiffness
from warp_paper.simulation import RunConfig, Simulator

MATERIAL = Material(E=3.0e9, A=1.0e-6, t=1.0e-4, nu=0.3, tau=1e30)


def static_step(mesh, fixed, load, element, device, dtype="float64", fixed_disp=None):
    """One elastic step at load factor 1 (no fracture: tau is huge)."""
    model = Model.from_mesh(mesh, MATERIAL)
    control = Control(fixed, load, fixed_disp)
    sim = Simulator(model, control, RunConfig(mode="elastic", element=element, device=device, dtype=dtype))
    return sim, sim.step()


def test_bar_stiffness_hand_value():
    # One truss triangle (0,0), (L,0), (0,L): bar 0-1 along x has k = E A / L.
    L, E, A = 0.5, 2.0e9, 3.0e-6
    x = np.array([[0.0, 0.0], [L, 0.0], [0.0, L]])
    dm = device_mesh("cpu")

    def K(*args):
        return apply_stiffness(dm, *args)

    mat = Material(E=E, A=A, t=1e-4, nu=0.3)
    tri = np.array([[0, 1, 2]])
    cols = np.stack([K(x, tri, mat, "truss", np.eye(6)[j].reshape(3, 2)).ravel() for j in range(6)], 1)
    k, kd = E * A / L, E * A / (np.sqrt(2) * L) / 2  # the diagonal bar: length sqrt(2) L, n n^T = 1/2 [[1,-1],[-1,1]]
    expected = np.array([
        [k, 0, -k, 0, 0, 0],
        [0, k, 0, 0, 0, -k],
        [-k, 0, k + kd, -kd, -kd, kd],
        [0, 0, -kd, kd, kd, -kd],
        [0, 0, -kd, kd, kd, -kd],
        [0, -k, kd, -kd, -kd, k + kd],
    ])
    np.testing.assert_allclose(cols, expected, rtol=1e-12, atol=1e-9 * k)


def test_cst_stiffness_hand_value():
    # Unit right triangle, t = 1, E = 1, nu = 0: K = 1/2 B^T D B with D = diag(1, 1, 1/2).
    x = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    mat = Material(E=1.0, A=1.0, t=1.0, nu=0.0)
    dm = device_mesh("cpu")

    def K(*args):
        return apply_stiffness(dm, *args)

    cols = np.stack([K(x, np.array([[0, 1, 2]]), mat, "cst", np.eye(6)[j].reshape(3, 2)).ravel() for j in range(6)], 1)
    expected = 0.25 * np.array([
        [3, 1, -2, -1, -1, 0],
        [1, 3, 0, -1, -1, -2],
        [-2, 0, 2, 0, 0, 0],
        [-1, -1, 0, 1, 1, 0],
        [-1, -1, 0, 1, 1, 0],
        [0, -2, 0, 0, 0, 2],
    ])
    np.testing.assert_allclose(cols, expected, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("element", ["truss", "cst"])
def test_triangle_forces_sum_to_zero(device, element, rng):
    # Disjoint triangles: each node belongs to one triangle, so node forces are triangle forces.
    base = ref.random_mesh(rng, "grid", 5)
    tri = np.arange(3 * base.tri_count).reshape(-1, 3)
    pos = base.node_position[base.tri_nodes.reshape(-1)]
    u = rng.normal(size=pos.shape) * 1e-3
    r = analysis(device).evaluate(pos, tri, u, MATERIAL, element)
    f = (r.node_force_tensile + r.node_force_compressive)[tri]
    scale = np.abs(f).max()
    np.testing.assert_allclose(f.sum(axis=1), 0.0, atol=1e-12 * scale)
    np.testing.assert_allclose(r.node_force_tensile[tri].sum(axis=1), 0.0, atol=1e-12 * scale)


@pytest.mark.parametrize("element", ["truss", "cst"])
@pytest.mark.parametrize("kind", ["grid", "polygon"])
def test_forces_balance_loads_and_reactions(device, element, kind, rng):
    mesh = ref.random_mesh(rng, kind, 7)
    pos = mesh.node_position
    fixed = pos[:, 1] <= pos[:, 1].min() + 1e-9
    load = np.zeros_like(pos)
    load[~fixed] = rng.normal(size=((~fixed).sum(), 2))
    sim, rec = static_step(mesh, fixed, load, element, device)
    s = rec.state
    internal = s.node_force_tensile + s.node_force_compressive
    scale = np.abs(load).max()
    np.testing.assert_allclose(internal[~fixed], -load[~fixed], atol=1e-9 * scale)
    reaction = apply_stiffness(sim.mesh, pos, mesh.tri_nodes, MATERIAL, element, s.node_displacement) - load
    np.testing.assert_allclose(internal[fixed], -reaction[fixed] - load[fixed], atol=1e-9 * scale)
    # The reactions balance the applied load.
    np.testing.assert_allclose(reaction[fixed].sum(axis=0), -load.sum(axis=0), atol=1e-9 * np.abs(load).sum())


def _uniaxial(mesh, element, device):
    """Both ends follow a uniform uniaxial strain along x (load direction x)."""
    pos = mesh.node_position
    left = pos[:, 0] <= 1e-9
    right = pos[:, 0] >= pos[:, 0].max() - 1e-9
    # Prescribed displacements of a uniform uniaxial strain on both ends keep the field uniform.
    strain = 1e-4
    disp = np.zeros_like(pos)
    disp[:, 0] = strain * pos[:, 0]
    disp[:, 1] = -MATERIAL.nu * strain * pos[:, 1] if element == "cst" else 0.0
    return static_step(mesh, left | right, np.zeros_like(pos), element, device, fixed_disp=disp)


def test_uniaxial_tension_separation_along_load(device):
    mesh = polygon_mesh([[0, 0], [1, 0], [1, 0.5], [0, 0.5]], 0.08)
    sim, rec = _uniaxial(mesh, "cst", device)
    pos = mesh.node_position
    interior = np.setdiff1d(np.arange(len(pos)), mesh.boundary_nodes())
    w, v = np.linalg.eigh(rec.state.node_separation[interior])
    angle = np.degrees(np.arccos(np.clip(np.abs(v[:, 0, 1]), 0, 1)))
    assert np.all(w[:, 1] > 0)
    assert angle.max() < 2.0


@pytest.mark.parametrize("element", ["truss", "cst"])
def test_rotation_rotates_separation(device, element, rng):
    mesh = ref.random_mesh(rng, "polygon", 6)
    pos = mesh.node_position
    fixed = pos[:, 1] <= pos[:, 1].min() + 1e-9
    load = np.zeros_like(pos)
    top = pos[:, 1] >= pos[:, 1].max() - 0.2
    load[top] = rng.normal(size=(top.sum(), 2))
    _, rec0 = static_step(mesh, fixed, load, element, device)
    theta = rng.uniform(0, 2 * np.pi)
    R = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
    _, rec1 = static_step(mesh.transformed(R, offset=(3.0, -1.0)), fixed, load @ R.T, element, device)
    zeta0, zeta1 = rec0.state.node_separation, rec1.state.node_separation
    np.testing.assert_allclose(zeta1, R @ zeta0 @ R.T, atol=1e-8 * np.abs(zeta0).max())


def test_cst_patch_test(device, rng):
    # Boundary nodes follow a linear displacement field; the solution must reproduce it exactly.
    mesh = ref.random_mesh(rng, "polygon", 7)
    pos = mesh.node_position
    G = rng.normal(size=(2, 2)) * 1e-4
    c = rng.normal(size=2) * 1e-5
    exact = pos @ G.T + c
    boundary = np.zeros(len(pos), bool)
    boundary[mesh.boundary_nodes()] = True
    _, rec = static_step(mesh, boundary, np.zeros_like(pos), "cst", device, fixed_disp=exact)
    np.testing.assert_allclose(rec.state.node_displacement, exact, atol=1e-12 * np.abs(exact).max() + 1e-18)
    eps = 0.5 * (G + G.T)
    lam = MATERIAL.E * MATERIAL.nu / (1 - MATERIAL.nu ** 2)
    mu = MATERIAL.E / (2 * (1 + MATERIAL.nu))
    sigma = lam * np.trace(eps) * np.eye(2) + 2 * mu * eps
    np.testing.assert_allclose(rec.state.tri_stress, np.broadcast_to(sigma, rec.state.tri_stress.shape),
                               rtol=1e-9, atol=1e-9 * np.abs(sigma).max())
