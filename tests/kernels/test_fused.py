"""The fused analysis (kernels/fracture/fused.py): its two passes against the float64 NumPy
reference (tests/reference.py), against the separate kernels bit for bit on the CPU, and
FractureAnalysis.evaluate launching nothing but them."""

import numpy as np
import pytest
import reference as ref
import warp as wp
from helpers import analysis, device_mesh

from warp_paper.geometry import signed_areas
from warp_paper.kernels.fem import stress
from warp_paper.kernels.fracture import forces, fused, separation, split
from warp_paper.model import Material

RTOL = {"float64": 1e-9, "float32": 1e-4}
MATERIAL = Material(E=2.5, A=0.3, t=0.1, nu=0.27)
TRI_FIELDS = ("tri_stress", "tri_stress_tensile", "tri_stress_compressive")
NODE_FIELDS = ("node_force_tensile", "node_force_compressive", "node_separation", "node_separation_value",
               "node_separation_normal")


def _inputs(device, dtype, mesh, u, element):
    """The device arrays of one analysis: inputs, and zeroed outputs named as AnalysisResult's fields."""
    dm = device_mesh(device, dtype)
    n, m = mesh.node_count, mesh.tri_count
    arrays = {"x": wp.array(mesh.node_position.astype(dtype), dtype=dm.vec2, device=device),
              "u": wp.array(u.astype(dtype), dtype=dm.vec2, device=device),
              "tri": wp.array(mesh.tri_nodes, dtype=wp.int32, device=device),
              "first": wp.full(1, m, dtype=wp.int32, device=device)}
    for name in TRI_FIELDS:
        arrays[name] = wp.zeros(m, dtype=dm.mat22, device=device)
    for name, dt in zip(NODE_FIELDS, (dm.vec2, dm.vec2, dm.mat22, dm.scalar, dm.vec2)):
        arrays[name] = wp.zeros(n, dtype=dt, device=device)
    arrays["op"], arrays["om"] = wp.zeros(n, dtype=dm.mat22, device=device), wp.zeros(n, dtype=dm.mat22, device=device)
    arrays["corners"] = dm.corners(mesh.tri_nodes, n).arrays()
    return dm.params(MATERIAL, element), arrays


def _run_fused(params, a, deterministic):
    tri_out = [a[name] for name in TRI_FIELDS]
    node_out = [a[name] for name in NODE_FIELDS]
    if deterministic:
        fused.eval_tri_analysis(a["x"], a["tri"], a["u"], params, *tri_out, a["first"])
        fused.gather_node_separation(a["x"], a["tri"], params, tri_out[1], tri_out[2], *a["corners"], *node_out)
    else:
        sums = (node_out[0], node_out[1], a["op"], a["om"])
        fused.eval_tri_analysis(a["x"], a["tri"], a["u"], params, *tri_out, a["first"], node_sums=sums)
        separation.eval_node_separation(*sums, *node_out[2:])


def _run_separate(params, a, deterministic):
    s, sp, sm = (a[name] for name in TRI_FIELDS)
    fp, fm, zeta, value, normal = (a[name] for name in NODE_FIELDS)
    stress.eval_tri_stress(a["x"], a["tri"], a["u"], params, s)
    split.split_tri_stress(s, sp, sm)
    if deterministic:
        forces.gather_node_forces(a["x"], a["tri"], params, sp, sm, *a["corners"], fp, fm, a["op"], a["om"])
    else:
        forces.accumulate_node_forces(a["x"], a["tri"], params, sp, sm, fp, fm, a["op"], a["om"])
    separation.eval_node_separation(fp, fm, a["op"], a["om"], zeta, value, normal)
    stress.first_inverted_triangle(a["x"], a["tri"], a["u"], a["first"])


def _close(actual, expected, dtype, what):
    scale = np.abs(expected).max()
    np.testing.assert_allclose(actual, expected, rtol=RTOL[dtype], atol=RTOL[dtype] * scale, err_msg=what)


@pytest.mark.parametrize("deterministic", [False, True], ids=["scatter", "gather"])
@pytest.mark.parametrize("dtype", ["float64", "float32"])
@pytest.mark.parametrize("element", ["truss", "cst"])
def test_fused_passes_match_reference(device, dtype, element, deterministic, rng):
    mesh = ref.random_mesh(rng, rng.choice(["grid", "equilateral", "polygon"]), 7)
    pos, tri = mesh.node_position, mesh.tri_nodes
    for scale in (1e-2, 0.2):  # small moves invert nothing; large random ones invert some
        u = rng.normal(size=pos.shape) * scale
        params, a = _inputs(device, dtype, mesh, u, element)
        _run_fused(params, a, deterministic)
        # the reference of the inputs as the kernels see them (rounded to dtype)
        pos_d, u_d = pos.astype(dtype).astype(np.float64), u.astype(dtype).astype(np.float64)
        expected = ref.analysis(pos_d, tri, u_d, MATERIAL.E, MATERIAL.A, MATERIAL.t, MATERIAL.nu, element)
        for key in TRI_FIELDS + NODE_FIELDS[:-1]:
            _close(a[key].numpy(), expected[key], dtype, key)
        w = np.linalg.eigvalsh(expected["node_separation"])  # normals: up to sign, where eigenvalues differ
        gap = (w[:, 1] - w[:, 0]) > 1e-3 * np.abs(w).max()
        cos = np.abs((a["node_separation_normal"].numpy()[gap] * expected["node_separation_normal"][gap]).sum(1))
        np.testing.assert_allclose(cos, 1.0, atol=1e-3 if dtype == "float32" else 1e-9)
        bad = np.flatnonzero(signed_areas(pos_d + u_d, tri) <= 0)
        assert a["first"].numpy()[0] == (bad[0] if bad.size else mesh.tri_count)
    assert bad.size  # the large moves did invert triangles


@pytest.mark.parametrize("deterministic", [False, True], ids=["scatter", "gather"])
@pytest.mark.parametrize("dtype", ["float64", "float32"])
@pytest.mark.parametrize("element", ["truss", "cst"])
def test_fused_passes_equal_the_separate_kernels_bitwise(dtype, element, deterministic, rng):
    mesh = ref.random_mesh(rng, "polygon", 9)
    u = rng.normal(size=mesh.node_position.shape) * 0.1
    u[mesh.tri_nodes[0]] = 0.0  # a triangle at rest as well: a zero stress, zero corner forces
    results = []
    for run in (_run_fused, _run_separate):
        params, a = _inputs("cpu", dtype, mesh, u, element)
        run(params, a, deterministic)
        results.append({k: a[k].numpy() for k in TRI_FIELDS + NODE_FIELDS + ("first",)})
    got, want = results
    assert want["first"][0] < mesh.tri_count  # the check found an inverted triangle to agree on
    for key in want:
        assert got[key].tobytes() == want[key].tobytes(), key


@pytest.mark.parametrize("deterministic", [False, True], ids=["scatter", "gather"])
def test_evaluate_launches_only_the_two_fused_passes(device, deterministic, rng, monkeypatch):
    mesh = ref.random_mesh(rng, "grid", 6)
    u = rng.normal(size=mesh.node_position.shape) * 1e-2
    an = analysis(device)
    before = an.evaluate(mesh.node_position, mesh.tri_nodes, u, MATERIAL, "cst", deterministic=deterministic)
    before.materialize()
    launched = []
    launch = wp.launch

    def counting_launch(kernel, *args, **kwargs):
        launched.append(kernel.key)
        return launch(kernel, *args, **kwargs)

    monkeypatch.setattr(wp, "launch", counting_launch)
    result = an.evaluate(mesh.node_position, mesh.tri_nodes, u, MATERIAL, "cst", deterministic=deterministic)
    monkeypatch.undo()
    second = "node_gather_separation_kernel" if deterministic else "eval_node_separation_kernel"
    first = "tri_analysis_kernel" if deterministic else "tri_analysis_scatter_kernel"
    assert len(launched) == 2 and launched[0].endswith(first) and launched[1].endswith(second), launched
    for key in result.FIELDS:  # the same analysis as before the patch
        assert getattr(result, key).tobytes() == getattr(before, key).tobytes(), key
