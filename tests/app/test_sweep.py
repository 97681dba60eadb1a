"""Sweeps on Dask: --vary parsing and its errors, the manifest, a sweep on a two-worker local
cluster with failing runs whose exit codes are kept, the aggregated table, and a resume that
reruns only the missing and failed runs."""

import csv
import json
import os
import sys
import time

import numpy as np
import pytest
from helpers import PAPER_PULL_APART_FLAGS

from warp_paper.app import sweep_cluster
from warp_paper.app.cli import main
from warp_paper.app.config import load_config, tomllib
from warp_paper.app.sweep import config_hash, expand, is_finished, parse_vary
from warp_paper.app.sweep_table import arrow_column, summary_row

distributed = pytest.importorskip("distributed", reason="the sweep extra (dask distributed) is not installed")

# Elastic pull-apart of trusses under the paper's criterion, one event per step, on an 8 x 8 grid
# tears at its first step and separates within 12 steps; mesh.grid = 1 is refused by the run itself
# (exit 2).
BASE = ["--scenario", "pull-apart", *PAPER_PULL_APART_FLAGS, "--mode", "elastic", "--set", 'run.propagation="step"',
        "--steps", "12", "--until", "separated", "--quiet"]
VARY = ["--vary", "mesh.grid=8,1", "--vary", "run.seed=0..2"]


@pytest.fixture(scope="module")
def scheduler():
    """One two-worker local cluster (processes, a thread each) for the module's sweeps."""
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as c:
        yield c.scheduler_address


def sweep(*args) -> int:
    return main(["sweep", *[str(a) for a in args]])


def _lines(path):
    return [json.loads(line) for line in path.read_text().splitlines()]


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.mark.parametrize("text, key, values", [
    ("material.tau=1.5,2.0", "material.tau", [1.5, 2.0]),
    ("run.seed=0..3", "run.seed", [0, 1, 2, 3]),
    ("run.seed=-1..1", "run.seed", [-1, 0, 1]),
    ("material.tau=1:2:3", "material.tau", [1.0, 1.5, 2.0]),
    ("material.tau=2.5:2.5:1", "material.tau", [2.5]),
    ('run.element="cst","truss"', "run.element", ["cst", "truss"]),
    ("run.element=cst, truss", "run.element", ["cst", "truss"]),
    ("run.device=cpu,cuda:0", "run.device", ["cpu", "cuda:0"]),
    ("mesh.grid=12", "mesh.grid", [12]),
    ('load.loads=[{edge="top", force=[1.0, 0.0]}],[{edge="top", force=[2.0, 0.0]}]', "load.loads",
     [[{"edge": "top", "force": [1.0, 0.0]}], [{"edge": "top", "force": [2.0, 0.0]}]]),
])
def test_vary_values_are_lists_ranges_or_toml_values(text, key, values):
    assert parse_vary(text) == (key, values)


@pytest.mark.parametrize("vary, words", [
    ("material.tua=1,2", ["material.tua", "tau"]),
    ("materail.tau=1,2", ["materail", "material"]),
    ("tau=1,2", ["section.key=VALUES"]),
    ("material.tau=", ["section.key=VALUES"]),
    ("material.tau=1,,2", ["empty value"]),
    ("material.tau=1,1.0", ["given twice"]),
    ("run.seed=5..1", ["below its start"]),
    ("material.tau=1:2:0", ["n >= 1"]),
    ("material.tau=[1, 2", ["not a TOML value"]),
])
def test_a_bad_vary_exits_2_and_writes_nothing(tmp_path, capsys, vary, words):
    out = tmp_path / "S"
    assert sweep(*BASE, "--vary", vary, "--out", out) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    for word in words:
        assert word in err, err
    assert not out.exists()


def test_a_key_varied_twice_a_foreign_folder_and_bad_jobs_exit_2(tmp_path, capsys):
    out = tmp_path / "S"
    assert sweep(*BASE, "--vary", "run.seed=0,1", "--vary", "run.seed=2", "--out", out) == 2
    assert "run.seed is given twice" in capsys.readouterr().err and not out.exists()
    assert sweep(*BASE, *VARY, "--jobs", "0", "--out", out) == 2
    assert "--jobs" in capsys.readouterr().err and not out.exists()
    out.mkdir()
    (out / "notes.txt").write_text("keep")
    assert sweep(*BASE, *VARY, "--out", out) == 2
    assert "no manifest.jsonl" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]


@pytest.mark.parametrize("address", ["tcp://127.0.0.1:1", "nonsense::"])
def test_an_unreachable_scheduler_exits_2_and_writes_nothing(tmp_path, capsys, monkeypatch, address):
    monkeypatch.setattr(sweep_cluster, "SCHEDULER_TIMEOUT", "1s")
    assert sweep(*BASE, *VARY, "--scheduler", address, "--out", tmp_path / "S") == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and address in err, err
    assert not (tmp_path / "S").exists()


def test_a_sweep_without_dask_exits_2_naming_the_extra(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)
    assert sweep(*BASE, *VARY, "--out", tmp_path / "S") == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "warp-paper[sweep]" in err
    assert not (tmp_path / "S").exists()


def test_the_manifest_is_the_product_with_stable_ids_and_config_hashes():
    _, base = load_config("pull-apart")
    entries = expand(base, [parse_vary("material.tau=1.5,2.0"), parse_vary("run.seed=0..2")])
    product = [{"material.tau": t, "run.seed": s} for t in (1.5, 2.0) for s in range(3)]
    assert [e["overrides"] for e in entries] == product
    assert len({e["id"] for e in entries}) == 6 and len({e["config_hash"] for e in entries}) == 6
    for e in entries:
        config = tomllib.loads(e["config_text"])
        assert config["material"]["tau"] == e["overrides"]["material.tau"]
        assert config_hash(config) == e["config_hash"] and e["out"] == f"runs/{e['id']}"
    again = expand(base, [parse_vary("material.tau=2.0,1.5,3.0"), parse_vary("run.seed=0..2")])
    assert {e["id"] for e in entries} < {e["id"] for e in again}, "a point must keep its id when values are added"


def test_a_sweep_keeps_failing_runs_aggregates_and_resumes_only_the_unfinished(tmp_path, scheduler):
    out = tmp_path / "S"
    assert sweep(*BASE, *VARY, "--scheduler", scheduler, "--out", out) == 1  # the grid-1 runs fail
    manifest = _lines(out / "manifest.jsonl")
    assert len(manifest) == 6 and len({e["id"] for e in manifest}) == 6
    for entry in manifest:
        assert config_hash(tomllib.loads((out / entry["config"]).read_text())) == entry["config_hash"]
    results = {r["id"]: r for r in _lines(out / "results.jsonl")}
    good = [e for e in manifest if e["overrides"]["mesh.grid"] == 8]
    bad = [e for e in manifest if e["overrides"]["mesh.grid"] == 1]
    assert [results[e["id"]]["exit_code"] for e in good] == [0, 0, 0]
    assert [results[e["id"]]["exit_code"] for e in bad] == [2, 2, 2]
    assert all("mesh.grid" in results[e["id"]]["stderr_tail"] for e in bad)
    check_table(out, manifest, failed={e["id"] for e in bad})

    kept, missing, errored = good
    kept_mtime = (out / kept["out"] / "summary.json").stat().st_mtime_ns
    (out / missing["out"] / "summary.json").unlink()
    summary = json.loads((out / errored["out"] / "summary.json").read_text())
    (out / errored["out"] / "summary.json").write_text(json.dumps(dict(summary, error="inverted element")))
    assert sweep(*BASE, *VARY, "--scheduler", scheduler, "--out", out) == 1
    results = {r["id"]: r for r in _lines(out / "results.jsonl")}
    assert {i for i, r in results.items() if r.get("skipped")} == {kept["id"]}, "only the finished run is skipped"
    assert (out / kept["out"] / "summary.json").stat().st_mtime_ns == kept_mtime
    assert all(is_finished(out, e) for e in good) and not any(is_finished(out, e) for e in bad)
    assert [results[e["id"]]["exit_code"] for e in manifest] == [0, 0, 0, 2, 2, 2]
    check_table(out, manifest, failed={e["id"] for e in bad})


def check_table(out, manifest, failed):
    """sweep.csv and sweep.parquet: a row per run, each ok row the numbers of its summary.json."""
    import pyarrow.parquet as pq

    rows = _rows(out / "sweep.csv")
    assert [r["id"] for r in rows] == [e["id"] for e in manifest]
    assert pq.read_table(out / "sweep.parquet").column("id").to_pylist() == [e["id"] for e in manifest]
    for row, entry in zip(rows, manifest):
        assert row["mesh.grid"] == str(entry["overrides"]["mesh.grid"])
        assert row["run.seed"] == str(entry["overrides"]["run.seed"])
        if entry["id"] in failed:
            assert (row["exit_code"], row["status"]) == ("2", "failed") and "mesh.grid" in row["error"]
            assert row["events"] == "" and row["warp"] == ""
            continue
        s = json.loads((out / entry["out"] / "summary.json").read_text())
        assert (row["exit_code"], row["status"], row["error"]) == ("0", "ok", "")
        assert int(row["events"]) == len(s["events"]) > 0 and int(row["pieces"]) == s["final"]["pieces"] == 2
        assert int(row["first_fracture_step"]) == s["events"][0]["step"]
        separated = next(st for st in s["steps"] if st["pieces"] > 1)
        assert int(row["separated_step"]) == separated["step"] == s["steps_run"] - 1
        assert float(row["failure_load"]) == separated["load_factor"]
        step_ms = [1e3 * sum(st["timings"].values()) for st in s["steps"]]
        assert float(row["step_ms_median"]) == pytest.approx(np.median(step_ms))
        assert row["warp"] == s["provenance"]["warp"] and row["device"] == "cpu" and row["solver"] == s["solver"]
        assert row["warp_paper"] == s["provenance"]["warp_paper"]


def test_a_sweep_starts_its_own_local_cluster_and_passes_the_output_options(tmp_path):
    out = tmp_path / "S"
    assert sweep(*BASE, "--grid", "8", "--vary", "run.seed=0,1", "--jobs", "2", "--save-states", "--save-every", "5",
                 "--out", out) == 0
    rows = _rows(out / "sweep.csv")
    assert [r["status"] for r in rows] == ["ok", "ok"] and all(int(r["events"]) > 0 for r in rows)
    results = _lines(out / "results.jsonl")
    assert {r["worker"] for r in results} <= {0, 1} and all(r["cuda_visible_devices"] is None for r in results)
    for entry in _lines(out / "manifest.jsonl"):
        steps_run = json.loads((out / entry["out"] / "summary.json").read_text())["steps_run"]
        states = sorted(p.name for p in (out / entry["out"] / "states").iterdir())
        assert states == [f"step_{k:05d}.npz" for k in range(0, steps_run, 5)]


def test_a_run_does_not_outlive_its_worker(tmp_path):
    """Closing the cluster (an interrupted sweep) kills the runs its workers started."""
    import psutil

    command = ["run", "--scenario", "pull-apart", "--grid", "40", "--steps", "100000", "--out", str(tmp_path / "r"),
               "--quiet"]
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=":0") as c, \
            distributed.Client(c) as client:
        worker_pid = next(iter(client.run(os.getpid).values()))
        future = client.submit(sweep_cluster.run_point, "long", command, [], pure=False)
        deadline = time.monotonic() + 60
        runs = []
        while not runs and time.monotonic() < deadline:
            runs = [p for p in psutil.Process(worker_pid).children() if "warp_paper" in " ".join(p.cmdline())]
            time.sleep(0.05)
        assert runs, "the run did not start"
        del future
    _, alive = psutil.wait_procs(runs, timeout=10)
    for p in alive:  # leave no process behind, even when the test fails
        p.kill()
    assert not alive, f"runs outlived their worker: {alive}"


def test_each_local_worker_gets_its_own_gpu(monkeypatch):
    """The GPU hand-out, without GPUs: this machine has none, so no CUDA sweep runs in the suite."""
    monkeypatch.setenv("CUDA_VISIBLE_DEVICES", "2,3")
    assert sweep_cluster.local_gpus("cuda") == sweep_cluster.local_gpus(None) == ["2", "3"]
    assert sweep_cluster.local_gpus("cpu") == sweep_cluster.local_gpus("cuda:1") == []
    assert [sweep_cluster.run_env(["2", "3"], k)["CUDA_VISIBLE_DEVICES"] for k in range(3)] == ["2", "3", "2"]
    monkeypatch.setenv("OMP_NUM_THREADS", "4")
    env = sweep_cluster.run_env([], None)
    assert env["CUDA_VISIBLE_DEVICES"] == "2,3" and env["OMP_NUM_THREADS"] == "4" and env["MKL_NUM_THREADS"] == "1"


def test_a_summary_row_reads_the_first_fracture_and_the_failure_load():
    steps = [{"step": k, "load_factor": 0.5 * (k + 1), "pieces": 1 if k < 3 else 2,
              "timings": {"solve": 0.001 * (k + 1), "rebuild": 0.001}} for k in range(5)]
    summary = {"steps": steps, "events": [{"step": 1}, {"step": 2}], "final": {"pieces": 2}, "steps_run": 5,
               "solver": "cholmod", "provenance": {"warp": "1.0", "device": "cpu"}}
    row = summary_row(summary)
    assert (row["first_fracture_step"], row["first_fracture_load_factor"]) == (1, 1.0)
    assert (row["separated_step"], row["failure_load"], row["events"], row["pieces"]) == (3, 2.0, 2, 2)
    assert row["step_ms_median"] == pytest.approx(4.0) and row["warp"] == "1.0"
    whole = summary_row(dict(summary, steps=[dict(s, pieces=1) for s in steps], events=[]))
    assert whole["failure_load"] is None and whole["first_fracture_step"] is None


def test_arrow_columns_get_one_type():
    assert arrow_column([1, 2.5, None]) == [1.0, 2.5, None]
    assert arrow_column([1, 2, None]) == [1, 2, None]
    assert arrow_column([1, "cst"]) == ["1", "cst"]
    assert arrow_column([[1, 2], None]) == ["[1, 2]", None]
