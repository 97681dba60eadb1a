"""Benchmarks write where the user says (default ./bench-results, never the committed
bench/results/), each step size measures its memory in its own process, and warp-paper has no
bench command that could run a stray bench.py from the current directory."""

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from helpers import ROOT


def digest(folder: Path) -> dict:
    return {p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def test_bench_step_writes_to_the_current_directory_and_measures_each_size_alone(tmp_path):
    committed = digest(ROOT / "bench" / "results")
    cmd = [sys.executable, str(ROOT / "bench" / "bench_step.py"), "--grids", "6,8", "--quick", "--no-peers"]
    out = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    result = json.loads((tmp_path / "bench-results" / "step_cpu.json").read_text())
    assert (tmp_path / "bench-results" / "step_cpu.md").is_file()
    assert [r["grid"] for r in result["rows"]] == [6, 8]
    for row in result["rows"]:
        assert 0 < row["baseline_rss_mb"] <= row["peak_rss_mb"]
        assert row["size_peak_mb"] == pytest.approx(row["peak_rss_mb"] - row["baseline_rss_mb"])
        assert row["size_bytes_per_triangle"] * row["triangles"] == pytest.approx(row["size_peak_mb"] * 2 ** 20)
    assert digest(ROOT / "bench" / "results") == committed, "the committed results are untouched"


def test_python_m_bench_takes_a_results_directory(tmp_path):
    out = subprocess.run([sys.executable, "-m", "bench", "rebuild", "--quick", "--results", str(tmp_path / "r")],
                         cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert {p.name for p in (tmp_path / "r").iterdir()} == {"rebuild_cpu.json", "rebuild_cpu.md"}


def test_warp_paper_has_no_bench_command_to_run_stray_files(tmp_path):
    marker = tmp_path / "ran"
    (tmp_path / "bench.py").write_text(f"open({str(marker)!r}, 'w').write('stray')\n")
    env = dict(os.environ, PYTHONPATH="")
    out = subprocess.run([sys.executable, "-m", "warp_paper", "bench"], cwd=tmp_path, capture_output=True,
                         text=True, env=env, timeout=120)
    assert out.returncode == 2 and "invalid choice: 'bench'" in out.stderr
    assert not marker.exists()


def test_bench_finite_takes_a_results_directory(tmp_path):
    cmd = [sys.executable, str(ROOT / "bench" / "bench_finite.py"), "--triangles", "500", "--repeat", "3",
           "--results", str(tmp_path / "r")]
    out = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    rows = json.loads((tmp_path / "r" / "finite_cpu.json").read_text())["rows"]
    assert len(rows) == 1 and rows[0]["check_ms"] > 0 and rows[0]["triangles"] >= 500
