"""The per-step finiteness check (kernels/fracture/finite.py, the step's analyse phase): the first bad row of
every analysed field, against a NumPy reference; a run whose results overflow stops naming it."""

import numpy as np
import pytest
import warp as wp

from warp_paper.errors import SimulationError
from warp_paper.kernels.fracture import finite
from warp_paper.kernels.types import linalg, scalar_type

SHAPES = {"tri_stress": (2, 2), "tri_stress_tensile": (2, 2), "tri_stress_compressive": (2, 2),
          "node_force_tensile": (2,), "node_force_compressive": (2,), "node_separation": (2, 2),
          "node_separation_value": (), "node_separation_normal": (2,)}


def device_fields(host: dict, device: str, dtype: str) -> dict:
    la = linalg(scalar_type(dtype))
    types = {(2, 2): la.mat22, (2,): la.vec2, (): la.scalar}
    return {k: wp.array(v.astype(dtype), dtype=types[SHAPES[k]], device=device) for k, v in host.items()}


def reference_rows(host: dict) -> list:
    out = []
    for name in finite.FIELDS:
        a = host[name].reshape(len(host[name]), -1)
        bad = np.flatnonzero(~np.isfinite(a).all(axis=1))
        out.append(int(bad[0]) if bad.size else finite.NONE)
    return out


@pytest.mark.parametrize("dtype", ["float32", "float64"])
@pytest.mark.parametrize("kernel", [True, False])
def test_the_first_bad_row_of_each_field_matches_numpy(device, rng, dtype, kernel):
    tris, nodes = int(rng.integers(50, 400)), int(rng.integers(30, 300))
    host = {k: rng.normal(size=((tris if k.startswith("tri_") else nodes),) + s) for k, s in SHAPES.items()}
    for name in rng.choice(finite.FIELDS, size=5, replace=False):  # three fields stay clean
        a = host[name].reshape(len(host[name]), -1)
        for _ in range(int(rng.integers(1, 4))):
            a[rng.integers(len(a)), rng.integers(a.shape[1])] = rng.choice([np.nan, np.inf, -np.inf])
    rows = finite.first_nonfinite_rows(device_fields(host, device, dtype), device, kernel=kernel)
    assert rows.tolist() == reference_rows(host)


def test_clean_fields_report_none(device, rng):
    host = {k: rng.normal(size=((9 if k.startswith("tri_") else 13),) + s) for k, s in SHAPES.items()}
    rows = finite.first_nonfinite_rows(device_fields(host, device, "float64"), device)
    assert (rows == finite.NONE).all()


@pytest.mark.parametrize("overrides, field", [
    (["material.E=1e308"], "tri_stress"),
    (['run.mode="elastic"', 'load.loads=[{edge="top", force=[0.0, 1e300]}]'], "tri_stress_tensile"),
])
def test_a_run_whose_results_overflow_stops_naming_the_field_and_step(device, overrides, field, scenario):
    sim = scenario("paper-fig1b", "mesh.grid=6", *overrides, run_device=device).simulator()
    with pytest.raises(SimulationError, match=f"step 0: {field} is not finite"):
        sim.step()
