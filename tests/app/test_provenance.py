"""Provenance: a run's summary.json and every state file record the versions, the git commit, the
device and the solver."""

import json
import platform
import subprocess
from importlib import metadata
from pathlib import Path

import numpy as np

import warp_paper
from warp_paper.app import provenance as prov
from warp_paper.app.cli import main
from warp_paper.app.state_files import read_state

KEYS = {"warp_paper", "git_commit", "git_dirty", "python", "numpy", "scipy", "warp", "cholespy", "pyamg",
        "device", "device_name", "host", "solver"}


def _checkout_commit():
    """HEAD of the checkout holding the package, or None when the package is not in one."""
    package = Path(warp_paper.__file__).parent
    tracked = subprocess.run(["git", "ls-files", "--error-unmatch", "__init__.py"], cwd=package, capture_output=True)
    if tracked.returncode != 0:
        return None
    return subprocess.run(["git", "rev-parse", "HEAD"], cwd=package, capture_output=True, text=True).stdout.strip()


def test_a_runs_summary_records_its_provenance(tmp_path):
    out = tmp_path / "out"
    assert main(["run", "--grid", "6", "--steps", "1", "--device", "cpu", "--out", str(out), "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    p = summary["provenance"]
    assert set(p) == KEYS
    assert p["warp_paper"] == warp_paper.__version__ and p["python"] == platform.python_version()
    assert p["numpy"] == np.__version__ and p["warp"] == metadata.version("warp-lang")
    for key in ("scipy", "cholespy", "pyamg"):
        assert p[key] == metadata.version(key)
    assert p["device"] == summary["device"] == "cpu" and isinstance(p["device_name"], str) and p["device_name"]
    assert p["git_commit"] == _checkout_commit()
    assert (p["git_dirty"] is None) == (p["git_commit"] is None)
    assert p["solver"] == summary["solver"] == "cholmod"


def test_every_state_file_records_the_same_provenance_as_the_summary(tmp_path):
    out = tmp_path / "out"
    assert main(["run", "--scenario", "pull-apart", "--grid", "6", "--steps", "3", "--device", "cpu", "--solver",
                 "scipy", "--out", str(out), "--save-states", "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    files = sorted((out / "states").glob("step_*.npz"))
    assert len(files) == 3
    for path in files:
        with np.load(path, allow_pickle=False) as raw:
            assert raw["provenance"].shape == () and raw["provenance"].dtype.kind == "U"
        p = read_state(path)["provenance"]
        assert set(p) == KEYS and p == summary["provenance"]
        assert p["solver"] == "scipy" and p["device"] == "cpu" and p["warp"] == metadata.version("warp-lang")


def test_a_missing_package_gives_none(monkeypatch):
    monkeypatch.setattr(prov, "DISTRIBUTIONS", {"numpy": "numpy", "absent": "no-such-distribution-warp-paper"})
    p = prov.provenance()
    assert p["absent"] is None and p["numpy"] == np.__version__ and p["device"] is None and p["solver"] is None


def test_git_outside_a_checkout_gives_none(tmp_path):
    assert prov.run_git(tmp_path, "rev-parse", "HEAD") is None
