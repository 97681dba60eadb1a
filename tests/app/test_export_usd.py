"""The USD export: one stage per run, reopened with pxr and checked at every time code against
the state files of the same run; the format rule; the crate stage saved as it goes; no stage
(and no temporary file) from a run that did not end; a missing pxr refused before any work."""

import json
import sys

import numpy as np
import pytest
from helpers import PAPER_PULL_APART, PAPER_PULL_APART_FLAGS, make_scenario

from warp_paper.app import export_usd
from warp_paper.app.cli import main
from warp_paper.app.runner import Run, RunOptions
from warp_paper.app.state_files import read_state

pxr = pytest.importorskip("pxr", reason="the usd extra (usd-core) is not installed")
from pxr import Usd, UsdGeom  # noqa: E402

TEARING = ["--scenario", "pull-apart", *PAPER_PULL_APART_FLAGS, "--grid", "10", "--steps", "10", "--quiet"]


def run(*args) -> int:
    return main([str(a) for a in args])


def _array(attr, t):
    return np.asarray(attr.Get(t))


def check_stage_against_states(stage_path, states_dir, expected_codes):
    """Every time code of the stage holds the mesh, cracks and primvars of that step's state file."""
    stage = Usd.Stage.Open(str(stage_path))
    sheet = UsdGeom.Mesh(stage.GetPrimAtPath("/World/Sheet"))
    cracks = UsdGeom.BasisCurves(stage.GetPrimAtPath("/World/Cracks"))
    assert sheet and cracks and cracks.GetTypeAttr().Get() == UsdGeom.Tokens.linear
    assert sheet.GetFaceVertexIndicesAttr().GetTimeSamples() == expected_codes
    assert sheet.GetPointsAttr().GetTimeSamples() == expected_codes
    primvars = UsdGeom.PrimvarsAPI(sheet)
    face_counts = []
    for t in expected_codes:
        s = read_state(states_dir / f"step_{int(t):05d}.npz")
        n, m = len(s["node_rest_position"]), len(s["tri_nodes"])
        points = _array(sheet.GetPointsAttr(), t)
        assert points.shape == (n, 3)
        np.testing.assert_allclose(points[:, :2], s["node_position"] + s["node_displacement"], rtol=1e-6, atol=1e-9)
        assert (points[:, 2] == 0).all()
        np.testing.assert_array_equal(_array(sheet.GetFaceVertexCountsAttr(), t), np.full(m, 3))
        np.testing.assert_array_equal(_array(sheet.GetFaceVertexIndicesAttr(), t), s["tri_nodes"].reshape(-1))
        stress = s["tri_stress"]
        expected = {"stress_principal": np.linalg.eigvalsh(stress)[:, 1], "stress_xx": stress[:, 0, 0],
                    "stress_yy": stress[:, 1, 1], "stress_xy": stress[:, 0, 1],
                    "separation": np.linalg.eigvalsh(s["node_separation"])[:, 1]}
        for name, values in expected.items():
            pv = primvars.GetPrimvar(name)
            size = m if name.startswith("stress") else n
            assert pv.GetInterpolation() == ("uniform" if size == m else "vertex")
            got = _array(pv, t)
            assert got.shape == (size,), name
            np.testing.assert_allclose(got, values, rtol=1e-5, atol=1e-6 * np.abs(values).max(), err_msg=name)
        k = len(s["crack_edge_nodes"])
        np.testing.assert_array_equal(_array(cracks.GetCurveVertexCountsAttr(), t), np.full(k, 2))
        np.testing.assert_array_equal(_array(cracks.GetPointsAttr(), t), points[s["crack_edge_nodes"].reshape(-1)])
        crack_id = _array(UsdGeom.PrimvarsAPI(cracks).GetPrimvar("crack_id"), t)
        np.testing.assert_array_equal(crack_id, s["crack_edge_crack"])
        face_counts.append(m)
    return stage, face_counts


def test_usd_stage_matches_the_state_files_at_every_time_code(tmp_path):
    out = tmp_path / "out"
    assert run("run", *TEARING, "--set", "run.dt=0.5", "--export", "usd", "--save-states", "--out", out) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["usd"] == str(out / "export" / "run.usda")  # 10 steps x 162 triangles: text
    assert sorted(p.name for p in (out / "export").iterdir()) == ["run.usda"], "a temporary file was left"
    stage, face_counts = check_stage_against_states(out / "export" / "run.usda", out / "states",
                                                    [float(s) for s in range(10)])
    assert len(set(face_counts)) >= 3, f"the topology does not change across time codes: {face_counts}"
    assert summary["events"], "the run did not tear"
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0 and UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y
    assert stage.GetTimeCodesPerSecond() == 2.0 and stage.GetFramesPerSecond() == 2.0
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0.0, 9.0)
    assert stage.GetDefaultPrim().GetPath() == "/World"
    assert_valid(stage)


def assert_valid(stage):
    """Every validator USD ships (stage metadata, attribute types, geometry rules) passes."""
    from pxr import UsdValidation

    validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
    errors = UsdValidation.ValidationContext(validators).Validate(stage)
    assert not errors, [f"{e.GetName()}: {e.GetMessage()}" for e in errors]


def test_a_crate_stage_is_saved_as_it_goes_and_keeps_every_sample(tmp_path, monkeypatch):
    monkeypatch.setattr(export_usd, "USDA_MAX_TRIANGLE_STEPS", 0)
    monkeypatch.setattr(export_usd, "FLUSH_BYTES", 1)  # save after every sample
    saves = []
    close = export_usd.UsdStageWriter.close
    monkeypatch.setattr(export_usd.UsdStageWriter, "close", lambda self: saves.append(self.saves) or close(self))
    out = tmp_path / "out"
    assert run("run", *TEARING, "--export", "usd", "--save-states", "--save-every", "2", "--out", out) == 0
    assert sorted(p.name for p in (out / "export").iterdir()) == ["run.usdc"]
    assert saves == [5], "the crate stage was not saved once per sample"
    stage, face_counts = check_stage_against_states(out / "export" / "run.usdc", out / "states",
                                                    [0.0, 2.0, 4.0, 6.0, 8.0])
    assert len(set(face_counts)) >= 2 and (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0.0, 8.0)
    assert_valid(stage)


@pytest.mark.parametrize("requested, saved, triangles, chosen", [
    ("usd", 10, 10_000, "usda"), ("usd", 11, 10_000, "usdc"), ("usd", 0, 10**9, "usda"),
    ("usda", 1000, 10**6, "usda"), ("usdc", 1, 2, "usdc"),
])
def test_the_format_rule_writes_text_only_for_small_runs(requested, saved, triangles, chosen):
    assert export_usd.stage_format(requested, saved, triangles) == chosen


def test_the_largest_eigenvalue_matches_numpy_on_random_symmetric_matrices(rng):
    m = rng.normal(size=(500, 2, 2)) * 10.0 ** rng.uniform(-3, 6, size=(500, 1, 1))
    m = 0.5 * (m + m.transpose(0, 2, 1))
    np.testing.assert_allclose(export_usd.largest_eigenvalue(m), np.linalg.eigvalsh(m)[:, 1], rtol=1e-12,
                               atol=1e-12 * np.abs(m).max())
    assert export_usd.largest_eigenvalue(np.zeros((0, 2, 2))).shape == (0,)


def test_the_saved_step_count_counts_the_multiples_of_save_every():
    for first in range(0, 7):
        for total in range(0, 12):
            for every in (1, 2, 3, 5):
                expected = sum(1 for s in range(first, total) if s % every == 0)
                assert export_usd.saved_step_count(first, total, every) == expected, (first, total, every)


def _run_failing_at_step_3(tmp_path, exc):
    scenario = make_scenario("pull-apart", *PAPER_PULL_APART, mesh_grid=8, run_steps=6)
    out = tmp_path / "out"
    out.mkdir()
    r = Run(scenario, RunOptions(out_dir=out, export=("usdc",)))
    step = r.simulator.step

    def failing(**kwargs):
        if r.simulator.state.step == 3:
            raise exc
        return step(**kwargs)

    r.simulator.step = failing
    return r, out


def test_a_run_that_does_not_end_leaves_no_stage_and_no_temporary_file(tmp_path):
    r, out = _run_failing_at_step_3(tmp_path, RuntimeError("a bug"))
    with pytest.raises(RuntimeError):
        r.execute()
    assert r.usd is None and list((out / "export").iterdir()) == []


def test_an_interrupted_run_writes_the_stage_of_the_steps_it_ran(tmp_path):
    from pxr import Usd

    r, out = _run_failing_at_step_3(tmp_path, KeyboardInterrupt)
    summary = r.execute()
    assert summary["interrupted"] and r.usd is None
    stage = Usd.Stage.Open(summary["usd"])
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0, 2)
    assert not [p for p in (out / "export").iterdir() if p.name.startswith(".")]


def test_export_usd_without_pxr_exits_2_naming_the_extra(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "pxr", None)  # importlib.util.find_spec("pxr") is now None
    out = tmp_path / "out"
    assert run("run", *TEARING, "--export", "usd", "--out", out) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "warp-paper[usd]" in err and "pxr" in err, err
    assert not out.exists()
