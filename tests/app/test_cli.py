"""The warp-paper program: presets, config files, state files, bad input, checkpoints, exports."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import PAPER_PULL_APART_FLAGS

from warp_paper.app.cli import main
from warp_paper.app.config import build, dump_config, list_presets, load_config
from warp_paper.app.state_files import STATE_ARRAYS, read_state

PRESETS = ["paper-fig1b", "pull-apart", "edge-notch", "center-crack", "inclined-crack", "hole"]
SMALL = {"paper-fig1b": ["--grid", "10"], "pull-apart": ["--grid", "10"],
         "edge-notch": ["--set", "mesh.edge_length=0.02"], "center-crack": ["--set", "mesh.edge_length=0.02"],
         "inclined-crack": [], "hole": ["--set", "mesh.edge_length=0.02"]}


def run(*args) -> int:
    return main([str(a) for a in args])


def test_scenarios_lists_every_preset(capsys):
    assert run("scenarios") == 0
    out = capsys.readouterr().out
    for name in PRESETS + ["custom"]:
        assert name in out
    assert set(list_presets()) == set(PRESETS)


@pytest.mark.parametrize("preset", PRESETS)
def test_every_preset_runs_a_few_steps(preset, tmp_path):
    out = tmp_path / "out"
    assert run("run", "--scenario", preset, *SMALL[preset], "--steps", "3", "--out", out, "--quiet") == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["steps_run"] == 3 and summary["scenario"] == preset
    assert all(np.isfinite(s["timings"]["solve"]) for s in summary["steps"])


def test_toml_round_trip(tmp_path):
    name, config = load_config("edge-notch")
    path = tmp_path / "copy.toml"
    path.write_text(dump_config(config))
    _, again = load_config(path=path)
    assert again == config
    a, b = build(name, config), build("copy", again)
    np.testing.assert_array_equal(a.model.tri_nodes, b.model.tri_nodes)
    np.testing.assert_array_equal(a.control.node_load, b.control.node_load)


def test_state_files_hold_the_schema(tmp_path):
    out = tmp_path / "out"
    assert run("run", "--scenario", "paper-fig1b", "--grid", "8", "--steps", "3", "--model", "cst",
               "--mode", "elastic", "--device", "cpu", "--out", out, "--save-states", "--quiet") == 0
    files = sorted((out / "states").glob("step_*.npz"))
    assert [f.name for f in files] == ["step_00000.npz", "step_00001.npz", "step_00002.npz"]
    s = read_state(files[0])
    for key in STATE_ARRAYS:
        assert key in s
    n, m = len(s["node_rest_position"]), len(s["tri_nodes"])
    assert s["node_position"].shape == (n, 2) and s["tri_nodes"].shape == (m, 3)
    assert s["tri_stress"].shape == (m, 2, 2) and s["node_separation"].shape == (n, 2, 2)
    assert s["node_fixed"].dtype == bool and s["fracture_normal"].shape[1] == 2
    assert s["params"]["model"] == "cst" and s["params"]["mode"] == "elastic"
    summary = json.loads((out / "summary.json").read_text())
    assert {"params", "events", "steps", "timings_median", "final"} <= set(summary)
    assert all({"nodes", "triangles", "timings"} <= set(step) for step in summary["steps"])


def _bad(tmp_path, capsys, *args):
    out = tmp_path / "bad"
    code = run("run", *args, "--steps", "2", "--out", out, "--quiet")
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert not out.exists(), "bad input must write nothing"
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    return err


@pytest.mark.parametrize("args, words", [
    (["--scenario", "paper-fig1"], ["unknown scenario", "paper-fig1b"]),
    (["--set", "material.tua=2"], ["material.tua", "tau"]),
    (["--set", "run.mdoe=\"paper\""], ["run.mdoe", "mode"]),
    (["--set", "material.E=-1"], ["material.E", "-1"]),
    (["--set", "material.A=0"], ["material.A", "0"]),
    (["--set", "material.t=0"], ["material.t"]),
    (["--set", "material.tau=-2"], ["material.tau", "-2"]),
    (["--set", "material.nu=0.5"], ["material.nu", "0.5"]),
    (["--set", "load.loads=[{edge=\"top\", force=[nan, 0.0]}]"], ["load.loads[0].force", "nan"]),
    (["--set", "load.loads=[{edge=\"top\", force=[inf, 0.0]}]"], ["load.loads[0].force", "inf"]),
    (["--set", "load.loads=[{box=[5.0, 5.0, 6.0, 6.0], force=[1.0, 0.0]}]"], ["load.loads[0]", "selects no node"]),
    (["--set", "boundary.fixed=[{box=[5.0, 5.0, 6.0, 6.0]}]"], ["boundary.fixed[0]", "selects no node"]),
    (["--set", "boundary.fixed=[]"], ["boundary.fixed", "empty"]),
    (["--scenario", "hole", "--set", "mesh.outline=[[0.0, 0.0], [0.2, 0.2], [0.2, 0.0], [0.0, 0.2]]"],
     ["outline", "intersects itself"]),
    (["--scenario", "hole", "--grid", "30"], ["mesh.grid", "mesh.edge_length"]),
    (["--set", "boundary.fixed=[{nodes=[0]}]"], ["boundary.fixed", "at least two"]),
    (["--set", "run.dt=\"abc\""], ["run.dt", "abc"]),
    (["--set", "run.device=3"], ["run.device", "3"]),
    (["--set", "run.mode=\"plastic\""], ["run.mode", "plastic"]),
])
def test_bad_input_exits_2_naming_the_field(tmp_path, capsys, args, words):
    err = _bad(tmp_path, capsys, *args)
    for w in words:
        assert w in err, err


def _mesh_file(tmp_path, points, cells):
    import meshio

    path = tmp_path / "sheet.vtu"
    meshio.write(path, meshio.Mesh(np.column_stack([points, np.zeros(len(points))]), [("triangle", cells)]))
    return path


@pytest.mark.parametrize("cells, words", [
    (np.array([[0, 1, 2], [1, 3, 2], [0, 1, 1]]), ["repeats a node"]),
    (np.array([[0, 1, 2], [1, 3, 2], [0, 1, 4]]), ["degenerate"]),
    (np.array([[0, 1, 2], [1, 3, 2], [0, 1, 3]]), ["non-manifold"]),
    (np.array([[0, 1, 2], [1, 3, 2], [0, 5, 1]]), ["belongs to no triangle"]),
])
def test_bad_mesh_file_exits_2(tmp_path, capsys, cells, words):
    points = np.array([[0, 0], [1, 0], [0, 1], [1, 1], [0.5, 0.0], [0.5, -1.0]], dtype=float)
    path = _mesh_file(tmp_path, points, cells)
    config = tmp_path / "from_file.toml"
    config.write_text(f'[mesh]\nkind = "file"\nfile = "{path}"\n\n[boundary]\nfixed = [{{ edge = "bottom" }}]\n')
    err = _bad(tmp_path, capsys, "--config", config)
    for w in words:
        assert w in err, err


def test_existing_output_directory_needs_overwrite(tmp_path, capsys):
    out = tmp_path / "out"
    assert run("run", "--grid", "6", "--steps", "1", "--out", out, "--quiet") == 0
    assert run("run", "--grid", "6", "--steps", "1", "--out", out, "--quiet") == 2
    assert "--overwrite" in capsys.readouterr().err
    (out / "keep.txt").write_text("precious")
    assert run("run", "--grid", "6", "--steps", "1", "--out", out, "--quiet", "--overwrite") == 0
    assert (out / "keep.txt").read_text() == "precious" and (out / "summary.json").exists()


def _final_states(out: Path) -> dict:
    return {f.name: read_state(f) for f in sorted((out / "states").glob("*.npz"))}


def test_killed_run_resumes_to_the_same_result(tmp_path):
    args = ["run", "--scenario", "pull-apart", "--grid", "12", "--steps", "150", "--save-states",
            "--checkpoint-every", "5", "--quiet"]
    assert run(*args, "--out", tmp_path / "full") == 0
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "warp_paper", *args, "--out", str(tmp_path / "killed")], env=env)
    checkpoint = tmp_path / "killed" / "checkpoints" / "step_00015.npz"
    deadline = time.monotonic() + 120
    while not checkpoint.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert checkpoint.exists()
    latest = sorted((tmp_path / "killed" / "checkpoints").glob("step_*.npz"))[-1]
    assert int(latest.stem.split("_")[1]) < 150, "the run finished before it was killed"
    assert run("resume", latest, "--out", tmp_path / "resumed", "--save-states", "--quiet") == 0
    full, resumed = _final_states(tmp_path / "full"), _final_states(tmp_path / "resumed")
    assert resumed and set(resumed) <= set(full)
    for name, state in resumed.items():
        for key in ("tri_nodes", "node_rest_position", "node_position", "node_displacement", "node_separation"):
            np.testing.assert_array_equal(state[key], full[name][key], err_msg=f"{name}:{key}")
    s_full = json.loads((tmp_path / "full" / "summary.json").read_text())
    s_res = json.loads((tmp_path / "resumed" / "summary.json").read_text())
    assert s_full["events"] == s_res["events"] and s_full["final"] == s_res["final"]


def test_pull_apart_to_full_separation(tmp_path):
    out = tmp_path / "out"
    assert run("run", "--scenario", "pull-apart", *PAPER_PULL_APART_FLAGS, "--grid", "12", "--steps", "400",
               "--until", "separated",
               "--out", out, "--save-states", "--save-every", "1000", "--quiet") == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["final"]["pieces"] == 2
    assert summary["detached_pieces"] == [] or all(d["node_count"] > 0 for d in summary["detached_pieces"])


def test_exports_reopen_with_meshio(tmp_path):
    import meshio

    out = tmp_path / "out"
    assert run("run", "--scenario", "pull-apart", "--grid", "8", "--steps", "4", "--out", out, "--save-states",
               "--export", "obj,ply,vtu", "--quiet") == 0
    for state_file in sorted((out / "states").glob("*.npz")):
        s = read_state(state_file)
        for fmt in ("obj", "ply", "vtu"):
            mesh = meshio.read(out / "export" / f"{state_file.stem}.{fmt}")
            assert len(mesh.points) == len(s["node_rest_position"])
            assert len(mesh.cells_dict["triangle"]) == len(s["tri_nodes"])
    assert (out / "export" / "run.pvd").read_text().count("<DataSet") == 4
    vtu = meshio.read(out / "export" / "step_00003.vtu")
    assert {"displacement", "separation", "fixed"} <= set(vtu.point_data)


@pytest.mark.parametrize("name, expected", [("noise", "noise.png"), ("prescribed-cut", "prescribed_cut.png"),
                                            ("mesh-independence", "prescribed_cut.png")])
def test_figure_command_writes_the_figure(tmp_path, name, expected):
    assert run("figure", name, "--out", tmp_path / "fig") == 0
    assert (tmp_path / "fig" / expected).stat().st_size > 1000


def test_png_export_writes_frames_and_a_video(tmp_path):
    pytest.importorskip("moderngl")
    from warp_paper.errors import GLUnavailable
    from warp_paper.viewer.gpu import headless_context

    try:
        headless_context().release()
    except GLUnavailable as exc:  # no EGL here (any other error is a failure)
        pytest.skip(f"no EGL context: {exc}")
    out = tmp_path / "out"
    assert run("run", "--scenario", "pull-apart", "--grid", "8", "--steps", "3", "--out", out, "--export", "png",
               "--quiet") == 0
    frames = sorted((out / "frames").glob("step_*.png"))
    assert [f.name for f in frames] == ["step_00000.png", "step_00001.png", "step_00002.png"]
    summary = json.loads((out / "summary.json").read_text())
    assert Path(summary["video"]).exists()


def test_resume_keeps_the_runs_options_and_its_stop(tmp_path):
    args = ["--scenario", "pull-apart", "--grid", "8", "--steps", "400", "--until", "separated", "--quiet"]
    assert run("run", *args, "--out", tmp_path / "full", "--save-states", "--checkpoint-every", "1") == 0
    full = json.loads((tmp_path / "full" / "summary.json").read_text())
    last = sorted((tmp_path / "full" / "checkpoints").glob("*.npz"))[-1]
    middle = sorted((tmp_path / "full" / "checkpoints").glob("*.npz"))[len(full["steps"]) // 2]
    # From the last checkpoint the run had already stopped: resuming adds no step.
    assert run("resume", last, "--out", tmp_path / "again", "--quiet") == 0
    again = json.loads((tmp_path / "again" / "summary.json").read_text())
    assert again["final"] == full["final"] and len(again["steps"]) == len(full["steps"])
    # From the middle one it goes on with the run's own --save-states and --checkpoint-every.
    assert run("resume", middle, "--out", tmp_path / "mid", "--quiet") == 0
    assert sorted(p.name for p in (tmp_path / "mid" / "states").glob("*.npz"))
    assert sorted((tmp_path / "mid" / "checkpoints").glob("*.npz"))
    assert json.loads((tmp_path / "mid" / "summary.json").read_text())["final"] == full["final"]


def test_bad_checkpoint_exits_2_and_writes_nothing(tmp_path, capsys):
    bad = tmp_path / "bad.npz"
    np.savez(bad, meta=np.array(json.dumps({"x": 1})))
    assert run("resume", bad, "--out", tmp_path / "o") == 2
    assert "missing" in capsys.readouterr().err and not (tmp_path / "o").exists()


def test_elastic_detached_piece_stays_where_it_was_in_the_state_files(tmp_path):
    out = tmp_path / "out"
    assert run("run", "--scenario", "pull-apart", "--grid", "8", "--mode", "elastic", "--steps", "60",
               "--save-states", "--out", out, "--quiet") == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["detached_pieces"], "the scene is meant to tear a piece off within 60 steps"
    d = summary["detached_pieces"][0]
    node, step = d["first_node"], d["step"]
    shown = [read_state(out / "states" / f"step_{k:05d}.npz") for k in (step - 1, step, step + 1)]
    drawn = [s["node_position"][node] + s["node_displacement"][node] for s in shown]
    np.testing.assert_allclose(drawn[1], drawn[2])
    assert not np.allclose(drawn[1], shown[1]["node_rest_position"][node])


def test_a_run_that_cannot_go_on_exits_1_and_keeps_its_summary(tmp_path, capsys):
    out = tmp_path / "out"
    # A load this large inverts a triangle in the first step of paper mode.
    code = run("run", "--grid", "6", "--steps", "5", "--set", "material.E=1.0", "--set", "material.tau=1e30",
               "--out", out, "--quiet")
    assert code == 1 and "simulation stopped" in capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    assert "inverted" in summary["error"]


def test_the_readme_lists_every_config_key_with_its_default_and_meaning():
    """The README's table of keys is the configuration tree's (app/config_text.config_table):
    a new key (a field of a table's dataclass) must be listed there too."""
    from helpers import ROOT

    from warp_paper.app.config_text import config_table

    assert config_table() in (ROOT / "README.md").read_text()
