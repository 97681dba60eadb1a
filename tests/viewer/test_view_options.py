"""The viewer honours the run's length and stop condition (run.steps, run.until), headless
frames take the window's overlays (--overlay), and the small CLI conveniences: scenarios --show,
--version, and a fractional mesh.grid named as itself."""

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import tomllib
from helpers import ROOT, make_scenario

from warp_paper.app.cli import build_parser, main
from warp_paper.app.config import list_presets, load_config


def small_scenario(*overrides, preset="paper-fig1b"):
    return make_scenario(preset, "mesh.grid=6", *overrides)


def session_of(scenario, steps_per_frame=1):
    from warp_paper.viewer.session import SimSession

    return SimSession(scenario.simulator(), steps_per_frame, steps=scenario.steps, until=scenario.until)


# -- run.steps and run.until in the viewer (no GL) --------------------------------------------------

def test_session_stops_after_the_runs_steps_and_reset_starts_again():
    session = session_of(small_scenario("run.steps=3", "material.tau=1e9"), steps_per_frame=2)
    assert session.advance().step == 2 and not session.finished
    assert session.advance().step == 3 and session.finished and "3 steps done" in session.message
    assert session.advance().step == 3 and session.advance(1).step == 3, "no step once the run is over"
    assert not session.halted
    assert session.reset().step == 0 and not session.finished
    assert session.advance().step == 2


@pytest.mark.parametrize("until,overrides,end", [
    ("events", ["material.tau=1e9"], "no fracture in step 0"),
    ("separated", ["mesh.grid=8", "material.tau=0.5"], "the sheet separated"),
])
def test_session_stops_at_the_runs_until_condition(until, overrides, end):
    scenario = small_scenario(f'run.until="{until}"', *overrides, preset="pull-apart")
    session = session_of(scenario, steps_per_frame=50)
    snap = session.advance()
    assert session.finished and session.end == end, session.message
    reference = scenario.simulator()
    records = reference.run(scenario.steps, until)
    assert snap.step == len(records), "the session stops where warp-paper run stops"
    assert session.advance().step == snap.step


def test_the_simulation_thread_stops_stepping_when_the_run_is_over():
    from warp_paper.viewer.worker import SimThread

    session = session_of(small_scenario("run.steps=4", "material.tau=1e9"))
    thread = SimThread(session)
    thread.start()
    try:
        deadline = time.monotonic() + 60.0
        while not session.finished:
            assert time.monotonic() < deadline, "the run did not end"
            thread.raise_failure()
            thread.request_frame()
            time.sleep(0.01)
        for _ in range(20):
            thread.request_frame()
            time.sleep(0.01)
        thread.raise_failure()
        assert thread.snapshot.step == session.sim.state.step == 4
    finally:
        thread.stop()


def test_the_window_gets_the_runs_steps_until_and_overlays(monkeypatch):
    import warp_paper.viewer.window as window

    seen = {}

    class FakeWindow:
        def __init__(self, sim, **kwargs):
            seen.update(kwargs)

        def run(self):
            return 0

    monkeypatch.setattr(window, "ViewerWindow", FakeWindow)
    monkeypatch.setenv("DISPLAY", ":99")
    args = build_parser().parse_args(["view", "--grid", "6", "--steps", "7", "--until", "events",
                                      "--overlay", "stress,nodes"])
    from warp_paper.app.viewer_launch import launch

    assert launch(args) == 0
    assert seen["steps"] == 7 and seen["until"] == "events"
    options = seen["options"]
    assert options.stress and options.nodes and not options.wireframe and not options.glyphs


@pytest.mark.parametrize("argv", [["view", "--headless", "--out", "{out}", "--overlay", "stress,colour"],
                                  ["demo", "--out", "{out}", "--overlay", "grid"]])
def test_an_unknown_overlay_is_refused_by_name(argv, tmp_path, capsys):
    out = tmp_path / "frames"
    assert main([a.format(out=out) for a in argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--overlay" in err and "wireframe, stress, glyphs, nodes" in err
    assert not out.exists()


# -- headless frames (EGL) ---------------------------------------------------------------------------

def frame(path: Path) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(path).convert("RGB")).astype(np.int16)


@pytest.mark.gl
def test_view_headless_renders_no_frames_after_the_run(gl, tmp_path, capsys):
    out = tmp_path / "frames"
    assert main(["view", "--headless", "--frames", "10", "--steps", "3", "--grid", "6", "--set", "material.tau=1e9",
                 "--out", str(out)]) == 0
    assert sorted(f.name for f in out.glob("frame_*.png")) == [f"frame_{k:05d}.png" for k in range(4)]
    assert "run is over (3 steps done)" in capsys.readouterr().out
    until = tmp_path / "until"
    assert main(["view", "--headless", "--frames", "10", "--until", "events", "--grid", "6",
                 "--set", "material.tau=1e9", "--out", str(until)]) == 0
    assert len(list(until.glob("frame_*.png"))) == 2, "rest, then the step without a fracture"


@pytest.mark.gl
@pytest.mark.parametrize("overlay", ["wireframe", "stress", "glyphs", "nodes"])
def test_view_headless_draws_the_overlay_asked_for(gl, tmp_path, overlay):
    common = ["view", "--headless", "--frames", "2", "--grid", "6"]  # the preset's tau: glyphs are drawn relative to it
    assert main(common + ["--out", str(tmp_path / "plain")]) == 0
    assert main(common + ["--out", str(tmp_path / overlay), "--overlay", overlay]) == 0
    plain, drawn = frame(tmp_path / "plain" / "frame_00001.png"), frame(tmp_path / overlay / "frame_00001.png")
    assert (np.abs(drawn - plain).max(axis=2) > 20).sum() > 50, f"{overlay} changes the frame"


@pytest.mark.gl
def test_demo_draws_the_overlay_asked_for(gl, tmp_path, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["demo", "--frames", "1", "--out", str(tmp_path / "plain")]) == 0
    assert main(["demo", "--frames", "1", "--out", str(tmp_path / "wire"), "--overlay", "wireframe"]) == 0
    plain, wire = frame(tmp_path / "plain" / "frame_00000.png"), frame(tmp_path / "wire" / "frame_00000.png")
    assert (np.abs(wire - plain).max(axis=2) > 20).sum() > 50


# -- scenarios --show, --version, mesh.grid ------------------------------------------------------------

@pytest.mark.parametrize("preset", sorted(list_presets()))
def test_scenarios_show_prints_every_key_as_a_toml_that_loads_as_the_preset(preset, tmp_path, capsys):
    from warp_paper.app.config import TABLES, ScenarioConfig

    assert main(["scenarios", "--show", preset]) == 0
    text = capsys.readouterr().out
    path = tmp_path / "copy.toml"
    path.write_text(text)
    shown = ScenarioConfig.from_dict(load_config(path=path)[1])
    assert shown == ScenarioConfig.from_dict(load_config(preset)[1])
    for table in ("material", "run", "solver"):  # every key of these, the unset ones as comments
        for key in TABLES[table].keys():
            assert f"\n{key} = " in text or f"\n# {key}: " in text, (table, key)


def test_scenarios_show_of_an_unknown_name_is_one_line(capsys):
    assert main(["scenarios", "--show", "hol"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "did you mean 'hole'" in err


def test_version_is_the_packages():
    want = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    out = subprocess.run([sys.executable, "-m", "warp_paper", "--version"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == f"warp-paper {want}"
    import warp_paper

    assert warp_paper.__version__ == want


def test_a_fractional_grid_is_reported_as_mesh_grid(tmp_path, capsys):
    assert main(["run", "--set", "mesh.grid=24.5", "--out", str(tmp_path / "a")]) == 2
    assert "mesh.grid must be an integer, got 24.5" in capsys.readouterr().err
    config = tmp_path / "c.toml"
    preset = (ROOT / "warp_paper/app/scenarios/pull-apart.toml").read_text()
    config.write_text(preset.replace("grid = 24", "grid = 24.5"))
    assert main(["run", "--config", str(config), "--out", str(tmp_path / "b")]) == 2
    assert "mesh.grid must be an integer, got 24.5" in capsys.readouterr().err
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()
