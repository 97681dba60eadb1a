"""``warp-paper figure curve`` (warp_paper/app/figure_curve.py): load against displacement from
real runs at two mesh sizes, its plotted numbers beside the image matching the summaries, the
output rules (nothing of the user's replaced, even with --overwrite) and its refusals (exit 2, one
line, nothing written)."""

import json
import re
import shlex
import sys

import numpy as np
import pytest
from helpers import ROOT

from warp_paper.app.cli import main
from warp_paper.app.figure_curve import FIGURE_SIZE_PX

pytest.importorskip("matplotlib", reason="figure curve needs the plot extra (pip install 'warp-paper[plot]')")


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The centre-crack scene at two mesh sizes, run until the sheet separates."""
    root = tmp_path_factory.mktemp("curves")
    for h in ("0.02", "0.012"):
        assert main(["run", "--scenario", "center-crack", "--set", f"mesh.edge_length={h}", "--until", "separated",
                     "--out", str(root / f"h{h}"), "--quiet"]) == 0
    return [root / "h0.02", root / "h0.012"]


def test_the_curve_figure_of_a_mesh_study_plots_each_runs_summary(runs, tmp_path, capsys):
    from PIL import Image

    out = tmp_path / "figs" / "study.png"
    assert main(["figure", "curve", *map(str, runs), "--out", str(out)]) == 0
    assert str(out) in capsys.readouterr().out
    with Image.open(out) as image:
        assert image.format == "PNG" and image.size == FIGURE_SIZE_PX
        pixels = np.asarray(image.convert("RGB"))
    assert len(np.unique(pixels.reshape(-1, 3), axis=0)) > 50  # drawn on, not blank
    data = json.loads(out.with_suffix(".json").read_text())
    assert data["image"] == "study.png" and data["written_by"] == "warp-paper figure curve" and len(data["runs"]) == 2
    labels = [r["label"] for r in data["runs"]]
    assert len(set(labels)) == 2 and all(label.startswith("center-crack, h = 0.0") for label in labels)
    for run_dir, plotted in zip(runs, data["runs"]):
        summary = json.loads((run_dir / "summary.json").read_text())
        assert plotted["region"] == "load.loads[0]" and plotted["mode"] == "elastic"
        assert f"{summary['steps'][0]['triangles']} triangles" in plotted["label"]
        steps = summary["steps"][:len(plotted["step"])]
        assert plotted["step"] == [s["step"] for s in steps]
        # The load pulls straight up: the curve is the region's y load and 1000 x its y displacement.
        np.testing.assert_allclose(plotted["load_n"], [s["regions"]["load.loads[0]"]["load"][1] for s in steps],
                                   rtol=1e-12)
        np.testing.assert_allclose(plotted["displacement_mm"],
                                   [1e3 * s["regions"]["load.loads[0]"]["displacement"][1] for s in steps], rtol=1e-12)
        marked = sorted({e["step"] for e in summary["events"] if e["step"] <= plotted["step"][-1]})
        assert marked and [e["step"] for e in plotted["events"]] == marked
        # The curve stops where the loaded piece came loose: every plotted step balances its load.
        for s in steps:
            np.testing.assert_allclose(s["reaction_total"], -np.array(s["load_total"]), atol=1e-9 * 40)
    # The finer mesh tears at another load (the paper criterion's mesh dependence): two curves.
    first = [r["events"][0]["load_n"] for r in data["runs"]]
    assert first[0] != pytest.approx(first[1])


def test_the_curve_ends_where_the_loaded_piece_came_loose(tmp_path):
    run = tmp_path / "long"
    assert main(["run", "--scenario", "center-crack", "--set", "mesh.edge_length=0.02", "--steps", "40", "--out",
                 str(run), "--quiet"]) == 0
    assert main(["figure", "curve", str(run), "--out", str(tmp_path / "c.png")]) == 0
    summary = json.loads((run / "summary.json").read_text())
    (plotted,) = json.loads((tmp_path / "c.json").read_text())["runs"]
    loose = summary["detached_pieces"][0]["step"]  # the step that first left the top piece out of the solve
    assert len(summary["steps"]) == 40 and plotted["step"] == list(range(loose))
    unbalanced = summary["steps"][loose]
    assert abs(unbalanced["reaction_total"][1] + unbalanced["load_total"][1]) > 0.5 * unbalanced["load_total"][1]


def test_a_paper_mode_curve_sums_the_steps_loads(tmp_path):
    run = tmp_path / "pa"
    assert main(["run", "--scenario", "pull-apart", "--grid", "8", "--steps", "6", "--out", str(run), "--quiet"]) == 0
    assert main(["figure", "curve", str(run), "--region", "load.loads[1]", "--out", str(tmp_path / "c.svg")]) == 0
    (plotted,) = json.loads((tmp_path / "c.json").read_text())["runs"]
    assert plotted["mode"] == "paper" and plotted["region"] == "load.loads[1]"
    np.testing.assert_allclose(plotted["load_n"], 8.0 * np.arange(1, len(plotted["step"]) + 1), rtol=1e-12)
    assert (tmp_path / "c.svg").read_text().lstrip().startswith("<?xml")


def test_an_existing_figure_is_replaced_only_with_overwrite(runs, tmp_path, capsys):
    out = tmp_path / "c.png"
    assert main(["figure", "curve", str(runs[0]), "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["figure", "curve", str(runs[1]), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "--overwrite" in err
    assert json.loads(out.with_suffix(".json").read_text())["runs"][0]["run"] == str(runs[0])
    assert main(["figure", "curve", str(runs[1]), "--out", str(out), "--overwrite"]) == 0
    assert json.loads(out.with_suffix(".json").read_text())["runs"][0]["run"] == str(runs[1])


@pytest.mark.parametrize("mine", ["mine.png", "mine.json"])
def test_a_users_own_file_is_never_replaced_even_with_overwrite(runs, tmp_path, capsys, mine):
    (tmp_path / mine).write_bytes(b"the user's own file")
    for flags in ([], ["--overwrite"]):
        assert main(["figure", "curve", str(runs[0]), "--out", str(tmp_path / "mine.png"), *flags]) == 2
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and mine in err
    assert (tmp_path / mine).read_bytes() == b"the user's own file"
    assert sorted(p.name for p in tmp_path.iterdir()) == [mine]


@pytest.mark.parametrize("args, out_name, words", [
    (["missing-run"], "c.png", "is not a directory"),
    (["empty-run"], "c.png", "has no summary.json"),
    ([], "c.png", "needs at least one RUN_DIR"),
    (["RUN", "--region", "load.loads[7]"], "c.png", "is not one of its load regions (load.loads[0])"),
    (["RUN", "--region", "boundary.fixed[0]"], "c.png", "is not one of its load regions"),
    (["RUN"], "c.txt", "name it .png, .svg or .pdf"),
    (["RUN", "missing-run"], "c.png", "is not a directory"),
])
def test_bad_curve_input_is_one_line_and_writes_nothing(runs, tmp_path, capsys, args, out_name, words):
    (tmp_path / "empty-run").mkdir()
    args = [str(runs[0]) if a == "RUN" else (str(tmp_path / a) if a.endswith("-run") else a) for a in args]
    assert main(["figure", "curve", *args, "--out", str(tmp_path / "o" / out_name)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and words in err, err
    assert not (tmp_path / "o").exists()


def test_an_out_under_a_file_or_naming_a_directory_is_refused(runs, tmp_path, capsys):
    (tmp_path / "file").write_text("x")
    (tmp_path / "dir.png").mkdir()
    for out, words in ((tmp_path / "file" / "c.png", "is not a directory"), (tmp_path / "dir.png", "is a directory")):
        assert main(["figure", "curve", str(runs[0]), "--out", str(out)]) == 2
        assert words in capsys.readouterr().err
    assert (tmp_path / "file").read_text() == "x" and not any((tmp_path / "dir.png").iterdir())


def test_a_summary_without_curves_is_refused_by_name(runs, tmp_path, capsys):
    old = tmp_path / "old"
    old.mkdir()
    summary = json.loads((runs[0] / "summary.json").read_text())
    del summary["regions"]
    (old / "summary.json").write_text(json.dumps(summary))
    assert main(["figure", "curve", str(old), "--out", str(tmp_path / "c.png")]) == 2
    assert "has no curves" in capsys.readouterr().err


def test_other_figures_take_no_run_directory(tmp_path, capsys):
    assert main(["figure", "noise", str(tmp_path), "--out", str(tmp_path / "n")]) == 2
    assert "figure noise takes no RUN_DIR" in capsys.readouterr().err
    assert main(["figure", "noise", "--region", "load.loads[0]", "--out", str(tmp_path / "n")]) == 2
    assert "figure noise takes no --region" in capsys.readouterr().err
    assert not (tmp_path / "n").exists()


def test_without_matplotlib_the_curve_figure_names_the_extra(runs, tmp_path, capsys, monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "matplotlib" else real(name, *a))
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    assert main(["figure", "curve", str(runs[0]), "--out", str(tmp_path / "c.png")]) == 2
    err = capsys.readouterr().err
    assert err == "warp-paper: error: figure curve needs matplotlib: pip install 'warp-paper[plot]'\n"
    assert not (tmp_path / "c.png").exists()


def test_the_readmes_mesh_study_runs_as_written(tmp_path, monkeypatch):
    """The README's two centre-crack runs and the curve figure of both."""
    lines = re.findall(r"^warp-paper ((?:run --scenario center-crack|figure curve) [^#\n]+)",
                       (ROOT / "README.md").read_text(), re.M)
    assert len(lines) == 3 and lines[-1].startswith("figure curve")
    monkeypatch.chdir(tmp_path)
    for line in lines:
        assert main(shlex.split(line)) == 0, line
    argv = shlex.split(lines[-1])
    out = tmp_path / argv[argv.index("--out") + 1]
    data = json.loads(out.with_suffix(".json").read_text())
    assert [r["run"] for r in data["runs"]] == argv[2:argv.index("--out")]
    assert all(r["events"] for r in data["runs"])
