"""Every kernel against the float64 NumPy reference (tests/reference.py) on fresh random meshes
and displacements: float64 to rtol 1e-9, float32 to rtol 1e-4."""

import numpy as np
import pytest
import reference as ref
from helpers import analysis, device_mesh

from warp_paper.fem.assembly import apply_stiffness, stiffness_values
from warp_paper.fem.pattern import StiffnessPattern
from warp_paper.model import Material

RTOL = {"float64": 1e-9, "float32": 1e-4}
MATERIAL = Material(E=2.5, A=0.3, t=0.1, nu=0.27)


def _close(actual, expected, dtype, what):
    scale = np.abs(expected).max()
    np.testing.assert_allclose(actual, expected, rtol=RTOL[dtype], atol=RTOL[dtype] * scale, err_msg=what)


@pytest.mark.parametrize("dtype", ["float64", "float32"])
@pytest.mark.parametrize("element", ["truss", "cst"])
@pytest.mark.parametrize("kind", ["grid", "equilateral", "polygon"])
def test_analysis_kernels_match_reference(device, dtype, element, kind, rng):
    mesh = ref.random_mesh(rng, kind, 6)
    pos, tri = mesh.node_position, mesh.tri_nodes
    u = rng.normal(size=pos.shape) * 1e-2
    result = analysis(device, dtype).evaluate(pos, tri, u, MATERIAL, element)
    expected = ref.analysis(pos, tri, u, MATERIAL.E, MATERIAL.A, MATERIAL.t, MATERIAL.nu, element)
    for key in ("tri_stress", "tri_stress_tensile", "tri_stress_compressive", "node_force_tensile",
                "node_force_compressive", "node_separation", "node_separation_value"):
        _close(getattr(result, key), expected[key], dtype, key)
    # Eigenvectors are defined up to sign, and only where the two eigenvalues differ.
    w = np.linalg.eigvalsh(expected["node_separation"])
    gap = (w[:, 1] - w[:, 0]) > 1e-3 * np.abs(w).max()
    n_got, n_ref = result.node_separation_normal[gap], expected["node_separation_normal"][gap]
    cos = np.abs((n_got * n_ref).sum(axis=1))
    np.testing.assert_allclose(cos, 1.0, atol=1e-3 if dtype == "float32" else 1e-9)


@pytest.mark.parametrize("dtype", ["float64", "float32"])
@pytest.mark.parametrize("element", ["truss", "cst"])
def test_stiffness_kernel_matches_reference(device, dtype, element, rng):
    mesh = ref.random_mesh(rng, "grid", 5)
    pos, tri = mesh.node_position, mesh.tri_nodes
    solved = rng.random(len(pos)) > 0.2
    pattern = StiffnessPattern.build(tri, solved)
    mesh_dev = device_mesh(device, dtype)
    K = pattern.to_scipy(stiffness_values(mesh_dev, pos, tri, MATERIAL, element, pattern)).toarray()
    full = ref.global_stiffness(pos, tri, MATERIAL.E, MATERIAL.A, MATERIAL.t, MATERIAL.nu, element)
    keep = np.repeat(solved, 2)
    _close(K, full[np.ix_(keep, keep)], dtype, "K_ff")
    u = rng.normal(size=pos.shape)
    _close(apply_stiffness(mesh_dev, pos, tri, MATERIAL, element, u).ravel(), full @ u.ravel(), dtype, "K u")


@pytest.mark.parametrize("element", ["truss", "cst"])
def test_stiffness_kernel_variants_write_the_same_entries(device, element, rng):
    import warp as wp

    from warp_paper.kernels.fem.stiffness import TILE_BLOCK, VARIANTS, eval_tri_stiffness

    mesh = ref.random_mesh(rng, "polygon", 12)
    assert mesh.tri_count > TILE_BLOCK and mesh.tri_count % TILE_BLOCK  # a GPU's last tile is partial
    pattern = StiffnessPattern.build(mesh.tri_nodes, rng.random(mesh.node_count) > 0.2)
    dm = device_mesh(device)
    x = wp.array(mesh.node_position, dtype=dm.vec2, device=device)
    tri = wp.array(mesh.tri_nodes, dtype=wp.int32, device=device)
    free = wp.array(pattern.dof_free, dtype=wp.int32, device=device)
    out = {}
    for variant in VARIANTS:
        # one spare entry past the end: no variant writes beyond its 24 M entries
        values = wp.full(pattern.nnz + 1, 7.0, dtype=wp.float64, device=device)
        eval_tri_stiffness(x, tri, dm.params(MATERIAL, element), free, values[:pattern.nnz], variant=variant)
        out[variant] = values.numpy()
        assert out[variant][-1] == 7.0, variant
    for variant in ("block", "tiled"):  # the same per-triangle code, other stores: bitwise equal
        np.testing.assert_array_equal(out[variant], out["triangle"], err_msg=variant)
    with pytest.raises(ValueError, match="variant"):
        eval_tri_stiffness(x, tri, dm.params(MATERIAL, element), free, values, variant="row")


@pytest.mark.parametrize("element", ["truss", "cst"])
def test_fixed_order_force_sums_match_the_atomic_ones(device, element, rng):
    mesh = ref.random_mesh(rng, "polygon", 7)
    u = rng.normal(size=mesh.node_position.shape) * 1e-2
    an = analysis(device)
    a = an.evaluate(mesh.node_position, mesh.tri_nodes, u, MATERIAL, element)
    b = an.evaluate(mesh.node_position, mesh.tri_nodes, u, MATERIAL, element, deterministic=True)
    c = an.evaluate(mesh.node_position, mesh.tri_nodes, u, MATERIAL, element, deterministic=True)
    for key in ("node_force_tensile", "node_force_compressive", "node_separation"):
        np.testing.assert_array_equal(getattr(b, key), getattr(c, key))  # reproducible on every device
        if device == "cpu":  # the CPU's atomics run in triangle order: the same sums, bit for bit
            np.testing.assert_array_equal(getattr(a, key), getattr(b, key))
        else:
            want = getattr(a, key)
            np.testing.assert_allclose(want, getattr(b, key), rtol=1e-12, atol=1e-12 * np.abs(want).max())


def test_results_are_fetched_lazily_and_kept_when_referenced(device, rng):
    """A result read after the next evaluation still holds its own values (fetched before the
    buffers were overwritten); a field read once is the same host array on every read."""
    mesh = ref.random_mesh(rng, "polygon", 6)
    pos, tri = mesh.node_position, mesh.tri_nodes
    u1, u2 = rng.normal(size=pos.shape) * 1e-2, rng.normal(size=pos.shape) * 1e-2
    an = analysis(device)
    first = an.evaluate(pos, tri, u1, MATERIAL, "cst")
    early = first.node_separation_value  # read before the next evaluation
    assert set(first.on_device) == set(first.FIELDS) - {"node_separation_value"}
    second = an.evaluate(pos, tri, u2, MATERIAL, "cst")
    assert first.on_device == ()  # the second evaluation fetched the rest of the first
    assert first.node_separation_value is early
    for u, result in ((u1, first), (u2, second)):
        expected = ref.analysis(pos, tri, u, MATERIAL.E, MATERIAL.A, MATERIAL.t, MATERIAL.nu, "cst")
        for key in ("tri_stress", "node_force_tensile", "node_separation", "node_separation_value"):
            _close(getattr(result, key), expected[key], "float64", key)
    # Single rows read from the device equal the fetched arrays' rows.
    rows = an.evaluate(pos, tri, u2, MATERIAL, "cst")
    picked = [(rows.at("node_separation_value", i), rows.at("node_separation_normal", i)) for i in (0, len(pos) - 1)]
    assert "node_separation_value" in rows.on_device  # reading rows fetched nothing whole
    for (value, normal), i in zip(picked, (0, len(pos) - 1)):
        assert value == rows.node_separation_value[i]
        np.testing.assert_array_equal(normal, rows.node_separation_normal[i])
    with pytest.raises(IndexError, match="row"):
        an.evaluate(pos, tri, u2, MATERIAL, "cst").at("node_separation_value", len(pos))
    del rows
    # A dropped result costs nothing, and the next one is still right.
    del first, second
    third = an.evaluate(pos, tri, u1, MATERIAL, "cst")
    expected = ref.analysis(pos, tri, u1, MATERIAL.E, MATERIAL.A, MATERIAL.t, MATERIAL.nu, "cst")
    _close(third.tri_stress, expected["tri_stress"], "float64", "tri_stress")
    with pytest.raises(ValueError, match="node_separation"):
        type(third)({"tri_stress": third.tri_stress})


def test_score_of_a_device_result_equals_the_host_score(device, rng):
    mesh = ref.random_mesh(rng, "grid", 6)
    u = rng.normal(size=mesh.node_position.shape) * 1e-2
    an = analysis(device)
    result = an.evaluate(mesh.node_position, mesh.tri_nodes, u, MATERIAL, "truss")
    n = mesh.node_position.shape[0]
    tau, eligible = rng.uniform(0.5, 2.0, n), rng.random(n) > 0.3
    on_device = an.score(result.device_array("node_separation_value"), tau, eligible)
    np.testing.assert_array_equal(on_device, an.score(result.node_separation_value, tau, eligible))
    assert result.device_array("node_separation_value") is None  # fetched now
    with pytest.raises(ValueError, match="toughnesses"):
        an.score(result.node_separation_value, tau[:-1], eligible)


@pytest.mark.parametrize("dtype", ["float64", "float32"])
def test_score_kernel(device, dtype, rng):
    n = 200
    value = rng.normal(size=n)
    tau = rng.uniform(0.5, 2.0, n)
    eligible = rng.random(n) > 0.3
    score = analysis(device, dtype).score(value, tau, eligible)
    _close(score, np.where(eligible, value / tau, 0.0), dtype, "score")


def test_stress_split_sums_to_stress(device, rng):
    mesh = ref.random_mesh(rng, "polygon", 6)
    u = rng.normal(size=mesh.node_position.shape)
    r = analysis(device).evaluate(mesh.node_position, mesh.tri_nodes, u, MATERIAL, "cst")
    np.testing.assert_allclose(r.tri_stress_tensile + r.tri_stress_compressive, r.tri_stress,
                               rtol=1e-12, atol=1e-12 * np.abs(r.tri_stress).max())
    # sigma+ is positive semidefinite, sigma- negative semidefinite.
    scale = np.abs(r.tri_stress).max()
    assert np.linalg.eigvalsh(r.tri_stress_tensile).min() >= -1e-12 * scale
    assert np.linalg.eigvalsh(r.tri_stress_compressive).max() <= 1e-12 * scale


@pytest.mark.parametrize("dtype", ["float64", "float32"])
def test_first_inverted_triangle_matches_signed_areas(device, dtype, rng):
    from warp_paper.geometry import signed_areas

    mesh = ref.random_mesh(rng, "polygon", 8)
    an = analysis(device, dtype)
    for scale in (1e-3, 0.2):  # small moves invert nothing; large random ones invert some
        u = rng.normal(size=mesh.node_position.shape) * scale
        got = an.evaluate(mesh.node_position, mesh.tri_nodes, u, MATERIAL, "truss").first_inverted
        bad = np.flatnonzero(signed_areas(mesh.node_position + u, mesh.tri_nodes) <= 0)
        assert got == (int(bad[0]) if bad.size else -1)
    assert bad.size  # the large moves did invert triangles
