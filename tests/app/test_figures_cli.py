"""warp-paper figure: each figure writes only its own files, so two share a directory and a
user's files there survive (--overwrite too); the prescribed cut says what it is and prints a
summary, its metrics going to a file; the README's figure commands run as written."""

import hashlib
import json
import re
import shlex
from pathlib import Path

import pytest
from helpers import ROOT

from warp_paper.app.cli import main
from warp_paper.app.figures_cli import figure_files


def digest(folder: Path) -> dict:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())
            if not p.name.startswith(".warp-paper")}  # the marker and lock name the last command


def test_two_figures_share_a_directory_and_keep_the_users_files(tmp_path, capsys):
    figs = tmp_path / "figs"
    assert main(["figure", "noise", "--out", str(figs)]) == 0  # a new directory, marked as a figure's
    (figs / "notes.txt").write_text("mine")
    assert main(["figure", "prescribed-cut", "--out", str(figs)]) == 0
    assert _names(figs) == {"notes.txt", *figure_files("noise"), *figure_files("prescribed-cut")}
    before = digest(figs)
    capsys.readouterr()
    assert main(["figure", "noise", "--out", str(figs)]) == 2, "its own files are there: refused"
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "noise_perlin.png" in err and "--overwrite" in err
    assert digest(figs) == before, "a refused figure changes nothing"
    (figs / "noise.png").write_bytes(b"stale")
    assert main(["figure", "noise", "--out", str(figs), "--overwrite"]) == 0
    after = digest(figs)
    assert after["noise.png"] != hashlib.sha256(b"stale").hexdigest() and (figs / "notes.txt").read_text() == "mine"
    assert {k: v for k, v in after.items() if k != "noise.png"} == {k: v for k, v in before.items() if k != "noise.png"}


@pytest.mark.parametrize("name", ["prescribed-cut", "mesh-independence"])
def test_the_prescribed_cut_says_what_it_is_and_writes_its_metrics(name, tmp_path, capsys):
    out = tmp_path / "cut"
    assert main(["figure", name, "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "prescribed cut" in text and "not simulated" in text and "8 x 8" in text and "24 x 24" in text
    assert "{" not in text, "a summary, not the JSON"
    metrics = json.loads((out / "prescribed_cut.json").read_text())
    assert metrics["coarse"]["triangles"] == 98 and metrics["fine"]["triangles"] == 1058
    assert f"{100 * metrics['rms_rel_diff']:.1f}% apart" in text
    assert _names(out) == {"prescribed_cut.png", "prescribed_cut.json"}


def test_a_figure_into_a_directory_of_the_users_is_refused(tmp_path, capsys):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "thesis.txt").write_text("mine")
    for extra in ([], ["--overwrite"]):
        assert main(["figure", "noise", "--out", str(mine), *extra]) == 2
        assert "not a warp-paper output directory" in capsys.readouterr().err
        assert _names(mine) == {"thesis.txt"}


def _names(directory) -> set:
    """The files in ``directory`` other than warp-paper's marker and lock."""
    return {p.name for p in directory.iterdir() if not p.name.startswith(".warp-paper")}


def test_a_figure_into_a_file_is_refused(tmp_path, capsys):
    target = tmp_path / "file"
    target.write_text("x")
    assert main(["figure", "noise", "--out", str(target)]) == 2
    assert "not a directory" in capsys.readouterr().err and target.read_text() == "x"


def test_the_readmes_figure_commands_run_one_after_the_other(tmp_path, monkeypatch):
    commands = re.findall(r"^warp-paper (figure (?!curve)[^#\n]+)", (ROOT / "README.md").read_text(), re.M)
    assert len(commands) == 2  # the texture figures (figure curve reads runs: test_figure_curve.py)
    monkeypatch.chdir(tmp_path)
    outs = []
    for command in commands:
        argv = shlex.split(command)
        assert main(argv) == 0, command
        outs.append(Path(argv[argv.index("--out") + 1]))
    assert len(set(outs)) == 2 and all(any(out.iterdir()) for out in outs)
