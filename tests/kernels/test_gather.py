"""The gather of a few nodes' forces (kernels/fracture/gather.py) and the step's curves built on it
(warp_paper/simulation/curves.py) against float64 NumPy references on fresh random inputs."""

import numpy as np
import pytest
import reference as ref
import warp as wp
from helpers import analysis

from warp_paper.kernels.fracture.gather import gather_node_force
from warp_paper.kernels.types import linalg, scalar_type
from warp_paper.model import Material, Region, Regions
from warp_paper.simulation.curves import step_curves

RTOL = {"float64": 1e-12, "float32": 1e-5}
MATERIAL = Material(E=2.5, A=0.3, t=0.1, nu=0.27)


@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_the_force_gather_kernel_matches_numpy(device, dtype, rng):
    n, k = 5000, 300
    fp, fm = rng.normal(size=(n, 2)), rng.normal(size=(n, 2))
    nodes = rng.choice(n, size=k, replace=False).astype(np.int32)
    vec2 = linalg(scalar_type(dtype)).vec2
    arrays = [wp.array(a.astype(dtype), dtype=vec2, device=device) for a in (fp, fm)]
    out = wp.empty(k, dtype=vec2, device=device)
    gather_node_force(*arrays, wp.array(nodes, dtype=wp.int32, device=device), out)
    # The sum in the fields' precision, exactly as NumPy adds two float32 (or float64) rows.
    expected = (fp.astype(dtype)[nodes] + fm.astype(dtype)[nodes]).astype(np.float64)
    np.testing.assert_array_equal(out.numpy().astype(np.float64), expected)


@pytest.mark.parametrize("dtype", ["float64", "float32"])
@pytest.mark.parametrize("element", ["truss", "cst"])
@pytest.mark.parametrize("fetched", [False, True])
def test_the_step_curves_match_a_numpy_reference(device, dtype, element, fetched, rng):
    mesh = ref.random_mesh(rng, "grid", 8)
    pos, tri = mesh.node_position, mesh.tri_nodes
    n = len(pos)
    u = rng.normal(size=pos.shape) * 1e-2
    rest = pos - rng.normal(size=pos.shape) * 1e-3
    load = rng.normal(size=pos.shape)
    result = analysis(device, dtype).evaluate(pos, tri, u, MATERIAL, element)
    if fetched:  # the host copy, as a record kept past the next step holds it
        result.materialize()
    # Two overlapping supported regions (two nodes in both), a force region, a displacement region.
    perm = rng.permutation(n)
    picks = [perm[:7], np.concatenate([perm[:2], perm[7:10]]), perm[10:16], perm[16:20]]
    kinds = [("boundary.fixed[0]", "fixed", (0.0, 0.0)), ("boundary.fixed[1]", "fixed", (0.0, 0.0)),
             ("load.loads[0]", "force", (1.5, -2.0)), ("load.loads[1]", "displacement", (0.0, 1e-3))]
    regions = Regions.of([(Region(*k), p) for k, p in zip(kinds, picks)], n)
    got = step_curves(regions, result, pos, u, rest, load, 0.75)
    r = ref.analysis(pos, tri, u, MATERIAL.E, MATERIAL.A, MATERIAL.t, MATERIAL.nu, element)
    reaction = -(r["node_force_tensile"] + r["node_force_compressive"]) - load
    scale = np.abs(reaction).max()
    rtol = RTOL[dtype]
    for (name, kind, _), nodes in zip(kinds, picks):
        entry = got["regions"][name]
        if kind != "force":
            np.testing.assert_allclose(entry["reaction"], reaction[nodes].sum(axis=0), rtol=rtol, atol=rtol * scale)
        if kind != "fixed":
            np.testing.assert_allclose(entry["displacement"], (pos + u - rest)[nodes].mean(axis=0), rtol=1e-12)
    fixed = np.unique(np.concatenate([picks[0], picks[1], picks[3]]))
    np.testing.assert_allclose(got["reaction_total"], reaction[fixed].sum(axis=0), rtol=rtol, atol=rtol * scale)
    np.testing.assert_allclose(got["regions"]["load.loads[0]"]["load"], [1.125, -1.5], rtol=1e-15)
    assert got["load_total"] == got["regions"]["load.loads[0]"]["load"]
