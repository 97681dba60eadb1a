"""The per-step finiteness check (kernels/fracture/finite.py, the step's analyse phase): the first bad row of
every analysed field, against a NumPy reference; a run whose results overflow stops naming it."""

import numpy as np
import pytest
import warp as wp

from warp_paper.errors import SimulationError
from warp_paper.kernels.fracture import finite
from warp_paper.kernels.types import linalg, scalar_type
from warp_paper.solvers.base import SolveResult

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


@pytest.mark.parametrize("shape", [(2,), ()])
@pytest.mark.parametrize("kernel", [True, False])
def test_the_first_bad_row_of_one_array_matches_numpy(device, rng, shape, kernel):
    """first_nonfinite_row, the check of a solver's device displacement, on fresh arrays with 0 to 3
    bad values."""
    la = linalg(scalar_type("float64"))
    for bad in range(4):
        host = rng.normal(size=(int(rng.integers(1, 500)),) + shape)
        flat = host.reshape(len(host), -1)
        for _ in range(bad):
            flat[rng.integers(len(flat)), rng.integers(flat.shape[1])] = rng.choice([np.nan, np.inf, -np.inf])
        values = wp.array(host, dtype=la.vec2 if shape else la.scalar, device=device)
        rows = np.flatnonzero(~np.isfinite(flat).all(axis=1))
        assert finite.first_nonfinite_row(values, kernel=kernel) == (int(rows[0]) if rows.size else finite.NONE)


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


def test_a_solve_whose_device_displacement_is_not_finite_stops_the_step(device, scenario, monkeypatch):
    """Where the solver keeps its solution on the device (warp-amg), the step checks that copy."""
    sim = scenario("paper-fig1b", "mesh.grid=6", 'run.solver="warp-amg"', run_device=device).simulator()
    solve = sim.solver.solve

    def broken(system):
        good = solve(system)
        u = good.device_displacement.numpy()
        u[3, 1] = np.nan
        bad = wp.array(u, dtype=good.device_displacement.dtype, device=good.device_displacement.device)
        return SolveResult(good.node_displacement, device_position=good.device_position, device_displacement=bad)

    monkeypatch.setattr(sim.solver, "solve", broken)
    with pytest.raises(SimulationError, match="step 0: the solve produced non-finite displacements"):
        sim.step()
