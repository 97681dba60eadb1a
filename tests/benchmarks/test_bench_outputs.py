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

from bench.bench_step import WARMUP_BELOW, WARMUP_STEPS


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
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True)
    if head.returncode == 0:  # a git checkout: the results name the commit measured
        assert result["machine"]["commit"] == head.stdout.strip()
        assert isinstance(result["machine"]["tree_modified"], bool)
        header = (tmp_path / "bench-results" / "step_cpu.md").read_text().splitlines()[2]
        assert f"commit {head.stdout.strip()[:12]}" in header


def test_bench_step_without_tears_times_steps_that_only_move_the_nodes(tmp_path):
    """--tears none: no step tears and every step is timed. The default: the figures are the
    medians of the steps that tore alone, counted in 'torn', the others' step time beside them."""
    cmd = [sys.executable, str(ROOT / "bench" / "bench_step.py"), "--grids", "8", "--quick", "--no-peers",
           "--tears", "none", "--results", str(tmp_path)]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    result = json.loads((tmp_path / "step_cpu_notears.json").read_text())
    assert result["tears"] == "none"
    assert [(r["grid"], r["events"], r["torn_steps"], r["timed_steps"]) for r in result["rows"]] == [(8, 0, 0, 3)]
    torn = subprocess.run([*cmd[:-4], "--grids", "12", "--results", str(tmp_path)], capture_output=True, text=True,
                          timeout=300)
    assert torn.returncode == 0, torn.stderr[-2000:]
    (row,) = json.loads((tmp_path / "step_cpu.json").read_text())["rows"]
    assert row["events"] >= 1  # the default: the toughness follows the sheet, so it tears
    assert row["timed_steps"] == row["torn_steps"] >= 1 and row["torn"] == f"{row['torn_steps']}/{row['steps']}"
    assert ("untorn_step_ms" in row) == (row["torn_steps"] < row["steps"])
    assert "| torn |" in (tmp_path / "step_cpu.md").read_text()


def test_bench_step_steps_sets_the_timed_steps_and_mean_ms_is_their_mean(tmp_path):
    """--steps N times N steps of each size; 'mean ms' is the mean of them all, torn or not."""
    assert 5 < WARMUP_BELOW
    cmd = [sys.executable, str(ROOT / "bench" / "bench_step.py"), "--grids", "8", "--no-peers", "--steps", "5",
           "--tears", "none", "--results", str(tmp_path)]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    (row,) = json.loads((tmp_path / "step_cpu_notears.json").read_text())["rows"]
    assert (row["steps"], row["timed_steps"]) == (5, 5)
    assert len(row["warmup_s"]) == WARMUP_STEPS  # fewer than WARMUP_BELOW timed: the first tear untimed
    assert row["mean_step_ms"] > 0 and "| mean ms |" in (tmp_path / "step_cpu_notears.md").read_text()
    many = [*cmd[:-6], "--steps", str(WARMUP_BELOW), *cmd[-4:]]
    out = subprocess.run(many, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    (row,) = json.loads((tmp_path / "step_cpu_notears.json").read_text())["rows"]
    assert row["timed_steps"] == WARMUP_BELOW and row["warmup_s"] == []  # enough steps: all timed
    bad = subprocess.run([*cmd[:-6], "--steps", "0"], capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2 and "--steps needs a count >= 1" in bad.stderr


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


def test_step_compare_pairs_the_runs_of_each_repetition():
    from bench.step_compare import aggregate

    def row(rep, grid, ms):
        return {"rep": rep, "grid": grid, "triangles": 2 * grid * grid, "steps": 3, "events": 3, "step_ms": ms,
                "step_cpu_ms": ms / 2, "solve_ms": ms / 3, "iterations": 1, "peak_rss_mb": 100}

    runs = {"a": [row(1, 8, 10.0), row(2, 8, 30.0), row(3, 8, 12.0)],
            "b": [row(1, 8, 11.0), row(2, 8, 20.0), row(3, 8, 13.0)]}
    rows = {r["variant"]: r for r in aggregate(runs)}
    assert (rows["a"]["step_ms"], rows["b"]["step_ms"]) == (12.0, 13.0)  # medians of the runs
    assert (rows["a"]["wins"], rows["b"]["wins"]) == (2, 1)  # repetition 2 went to b
    assert rows["a"]["step_ms_runs"] == [10.0, 30.0, 12.0] and rows["a"]["step_cpu_ms"] == 6.0


def test_bench_finite_takes_a_results_directory(tmp_path):
    cmd = [sys.executable, str(ROOT / "bench" / "bench_finite.py"), "--triangles", "500", "--repeat", "3",
           "--results", str(tmp_path / "r")]
    out = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    rows = json.loads((tmp_path / "r" / "finite_cpu.json").read_text())["rows"]
    assert len(rows) == 1 and rows[0]["check_ms"] > 0 and rows[0]["triangles"] >= 500


def test_amg_staleness_study_measures_each_repair_and_leaves_pyamg_and_the_hierarchy_as_they_were():
    """bench_amg --tears: one row per repair of the set-up's hierarchy (the set-up's own first, a
    fresh set-up last), each a converged cold CG count on the same torn system; the set-up and the
    rebuild's follow are recorded through wrappers that are taken away again."""
    import pyamg

    from bench.bench_amg import staleness
    from warp_paper.solvers.amg import Hierarchy

    build, follow = pyamg.smoothed_aggregation_solver, Hierarchy.follow
    rows = staleness(24, 1)
    assert pyamg.smoothed_aggregation_solver is build and Hierarchy.follow is follow
    names = [r["hierarchy"] for r in rows]
    assert names[0].startswith("the set-up's") and names[-1] == "a fresh set-up" and len(set(names)) == len(names)
    assert {(r["grid"], r["tears"], r["dofs"]) for r in rows} == {(24, 1, rows[0]["dofs"])}
    assert all(0 < r["iterations"] < 500 for r in rows) and rows[0]["in_step"] > 0


def test_host_passes_times_the_fresh_and_the_reused_array_at_each_node_count(tmp_path):
    cmd = [sys.executable, str(ROOT / "bench" / "host_passes.py"), "--nodes", "1000,3000", "--results", str(tmp_path)]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    written = json.loads((tmp_path / "host_passes.json").read_text())
    assert [r["nodes"] for r in written["rows"]] == [1000, 3000]
    for r in written["rows"]:
        assert r["fresh_ms"] > 0 and r["reused_ms"] > 0
        assert r["ratio"] == pytest.approx(r["fresh_ms"] / r["reused_ms"])
    assert set(written["settings"]) == {"transparent_hugepage", "GLIBC_TUNABLES", "NUMPY_MADVISE_HUGEPAGE"}
