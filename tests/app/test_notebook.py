"""The Python API for notebooks: Scenario.load, a simulator and a record shown as a PNG
(``_repr_png_``: the headless renderer on EGL, or a Pillow drawing where no OpenGL context can be
made; warp_paper/app/notebook.py), short text reprs, and the README's example, run as written."""

import re
import subprocess
import sys
from io import BytesIO

import numpy as np
import pytest
from helpers import ROOT
from PIL import Image

from warp_paper import Scenario
from warp_paper.app import notebook
from warp_paper.app.config import dump_config
from warp_paper.errors import InputError

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def egl():
    """The GL tests skip (with the reason) where no EGL OpenGL 3.3 context can be made."""
    pytest.importorskip("moderngl", reason="moderngl is not installed (pip install 'warp-paper[viewer]')")
    from warp_paper.errors import GLUnavailable
    from warp_paper.viewer.gpu import headless_context

    try:
        headless_context().release()
    except GLUnavailable as exc:
        pytest.skip(f"no EGL OpenGL 3.3 context on this machine: {exc}")


@pytest.fixture
def no_gl(monkeypatch):
    """A machine where no OpenGL context can be made."""
    from warp_paper.errors import GLUnavailable
    from warp_paper.viewer import headless

    def refuse(*args, **kwargs):
        raise GLUnavailable("no EGL here (test)")

    monkeypatch.setattr(headless, "FrameRenderer", refuse)


def decoded(png: bytes) -> np.ndarray:
    assert isinstance(png, bytes) and png.startswith(PNG_SIGNATURE)
    with Image.open(BytesIO(png)) as image:
        assert image.format == "PNG" and image.size == notebook.REPR_SIZE
        return np.asarray(image.convert("RGB")).astype(int)


def paper_fraction(rgb: np.ndarray) -> float:
    """Share of pixels near the paper's colour (the GL renderer's grain varies it a little)."""
    return float((np.abs(rgb - notebook.PAPER_RGB).max(axis=2) < 40).mean())


def pull_apart(grid=10):
    return Scenario.load("pull-apart", mesh={"grid": grid}, run={"steps": 20})


def test_a_simulator_shows_itself_as_the_renderers_picture_before_and_after_a_tear(egl):
    from warp_paper.viewer.snapshot import SnapshotTaker

    sim = pull_apart().simulator()
    before = decoded(sim._repr_png_())
    png, how = notebook.snapshot_png(SnapshotTaker(sim).take(), stress=False)
    assert how == "gl" and png.startswith(PNG_SIGNATURE)
    sim.run(15)
    assert sim.events and sim.model.crack_edges.count > 0
    after = decoded(sim._repr_png_())
    for rgb in (before, after):
        assert rgb.std() > 20 and 0.1 < paper_fraction(rgb) < 0.9  # the sheet on the background, not blank
    assert paper_fraction(after) < paper_fraction(before) - 0.01  # the torn sheet shows its opened cracks
    assert np.abs(after - before).max(axis=2).mean() > 5


def test_without_opengl_the_picture_is_a_drawing_of_the_mesh(no_gl):
    from warp_paper.viewer.snapshot import SnapshotTaker

    sim = pull_apart().simulator()
    before = decoded(sim._repr_png_())
    sim.run(15)
    png, how = notebook.snapshot_png(SnapshotTaker(sim).take(), stress=False)
    assert how == "pillow"
    after = decoded(sim._repr_png_())
    assert 0.1 < paper_fraction(before) < 0.9 and 0.1 < paper_fraction(after) < 0.9
    crack = (np.abs(after - notebook.CRACK_RGB).max(axis=2) < 8).sum()
    assert crack > 100 and (np.abs(before - notebook.CRACK_RGB).max(axis=2) < 8).sum() == 0  # the crack edges drawn


@pytest.mark.parametrize("gl", [True, False])
def test_a_record_shows_its_stress_and_one_without_its_model_its_text(gl, request):
    request.getfixturevalue("egl" if gl else "no_gl")
    sim = pull_apart().simulator()
    records = sim.run(4)
    rgb = decoded(records[-1]._repr_png_())
    red = (rgb[..., 0] > rgb[..., 2] + 60).mean()  # tension shades the sheet red
    assert red > 0.005 and rgb.std() > 20
    bare = sim.step()
    assert bare.model is None and bare._repr_png_() is None
    assert repr(bare) == (f"StepRecord(step 4, t = 4 s, load factor 1: {bare.node_count} nodes, {bare.tri_count} "
                          f"triangles, {len(bare.events)} fracture(s))")
    assert repr(records[0]).endswith(", model kept)")
    assert repr(sim).startswith("Simulator(step 5: ") and "truss paper mode, solver cholmod on cpu" in repr(sim)


def test_scenario_load_takes_a_name_or_a_file_and_checks_every_key(tmp_path):
    sc = Scenario.load("center-crack", mesh={"edge_length": 0.02}, run={"steps": 7, "mode": "paper"})
    assert sc.name == "center-crack" and sc.steps == 7 and sc.run.mode == "paper"
    assert sc.config["mesh"]["edge_length"] == 0.02 and repr(sc).startswith("Scenario('center-crack': ")
    path = tmp_path / "mine.toml"
    path.write_text(dump_config(sc.config))
    for given in (path, str(path)):
        mine = Scenario.load(given, run={"steps": 3})
        assert mine.name == "mine" and mine.steps == 3 and mine.model.tri_count == sc.model.tri_count
    with pytest.raises(InputError, match=r"unknown key mesh\.gird \(did you mean 'grid'\?\)"):
        Scenario.load("pull-apart", mesh={"gird": 12})
    with pytest.raises(InputError, match=r"unknown config section \[meshes\]"):
        Scenario.load("pull-apart", meshes={"grid": 12})
    with pytest.raises(InputError, match="takes a dict of keys"):
        Scenario.load("pull-apart", mesh=12)
    with pytest.raises(InputError, match="material.tau "):
        Scenario.load("pull-apart", material={"tau": -1.0})
    with pytest.raises(InputError, match="unknown scenario 'pul-apart'"):
        Scenario.load("pul-apart")
    with pytest.raises(InputError, match="no such file"):
        Scenario.load(tmp_path / "none.toml")


def test_the_core_imports_no_viewer_and_no_opengl():
    code = ("import sys, warp_paper, warp_paper.simulation, warp_paper.app.runner, warp_paper.app.notebook; "
            "from warp_paper import Scenario, Simulator, Run; "
            "sim = Scenario.load('pull-apart', mesh={'grid': 6}).simulator(); repr(sim); repr(sim.run(1)[0]); "
            "bad = [m for m in sys.modules if m.startswith('warp_paper.viewer') or m in ('moderngl', 'glfw')]; "
            "assert not bad, bad")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr


def test_the_readmes_python_example_runs_as_written(tmp_path, monkeypatch):
    block = re.search(r"### Python.*?```python\n(.*?)```", (ROOT / "README.md").read_text(), re.S).group(1)
    monkeypatch.chdir(tmp_path)
    namespace = {}
    exec(compile(block, "README.md", "exec"), namespace)
    assert namespace["records"] and namespace["stress"].shape == (namespace["last"].tri_count, 2, 2)
    assert (tmp_path / "runs" / "api" / "summary.json").is_file()
    assert namespace["summary"]["steps"][-1]["regions"]["load.loads[0]"]["load"] == [-8.0, 0.0]
