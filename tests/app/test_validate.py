"""warp-paper validate (docs/method.md section 22): the quick set in the suite, its report, and
its output directory's rule."""

import json

from warp_paper.app.cli import main
from warp_paper.app.outdir import MARKER
from warp_paper.app.validate_report import REPORT_FILES


def test_validate_quick_passes_and_writes_its_report(tmp_path, capsys):
    out = tmp_path / "v"
    assert main(["validate", "--quick", "--out", str(out)]) == 0
    report = json.loads((out / "validate.json").read_text())
    failed = [r for r in report["rows"] if not r["pass"]]
    assert not failed, failed
    cases = {r["case"] for r in report["rows"]}
    assert cases == {"centre", "edge", "strip", "inclined", "symmetry", "cracks", "dt", "path", "pull-apart"}
    assert {r["kind"] for r in report["rows"] if r["case"] == "centre"} == {"polygon", "equilateral"}
    text = (out / "validate.md").read_text()
    assert "| centre |" in text and "## References" in text and "Tada, Paris & Irwin" in text
    assert (out / MARKER).is_file()
    assert all((out / name).stat().st_size > 0 for name in REPORT_FILES)  # the plots need the plot extra
    assert f"{len(report['rows'])} of {len(report['rows'])} benchmarks pass" in capsys.readouterr().out


def test_validate_refuses_a_directory_that_is_not_its_own(tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("keep")
    assert main(["validate", "--quick", "--out", str(out), "--overwrite"]) == 2
    assert "not a warp-paper output directory" in capsys.readouterr().err
    assert [p.name for p in out.iterdir()] == ["notes.txt"]
