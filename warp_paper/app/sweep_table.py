"""The sweep's results file and its table.

``results.jsonl`` holds one line per run that has a result (manifest order): ``id``,
``exit_code`` (None when the run could not be started or its worker was lost), ``stderr_tail``,
``wall_seconds``, and ``skipped`` for a run found finished by an earlier sweep.

``sweep.csv`` (and ``sweep.parquet`` when pyarrow is importable) has one row per manifest entry:
its id, the varied values (a column per key), the exit code and status, then from its
``summary.json`` (when it holds the manifest's configuration): the first fracture's step and load
factor (the event's own, the load at which it happened under equilibrium propagation; the step's
in older summaries), the events, the final pieces, the step at which the sheet separated and the load factor
there (the failure load; empty when it did not separate), the median step time [ms], the wall
time [s], and the provenance (versions, git commit, device, solver).
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Optional

import numpy as np

from ..files import atomic_write_bytes, atomic_write_text

__all__ = ["read_results", "write_results", "table_rows", "write_table", "summary_row", "arrow_column"]

PROVENANCE_COLUMNS = ("warp_paper", "git_commit", "warp", "device", "device_name", "python", "numpy", "scipy",
                      "cholespy", "pyamg", "host")
SUMMARY_COLUMNS = ("steps_run", "first_fracture_step", "first_fracture_load_factor", "events", "pieces",
                   "separated_step", "failure_load", "step_ms_median", "wall_seconds", "solver")


def read_results(sweep_dir: Path) -> dict:
    """id -> result of ``results.jsonl`` (empty when there is none or it cannot be read)."""
    path = Path(sweep_dir) / "results.jsonl"
    out = {}
    try:
        for line in path.read_text().splitlines():
            if line.strip():
                result = json.loads(line)
                out[result["id"]] = result
    except (OSError, ValueError, KeyError, TypeError):
        return {}
    return out


def write_results(sweep_dir: Path, entries: list[dict], results: dict) -> None:
    """``results.jsonl``, atomically: the results of the manifest's runs, in manifest order."""
    lines = [json.dumps(results[e["id"]]) for e in entries if e["id"] in results]
    atomic_write_text(Path(sweep_dir) / "results.jsonl", "".join(line + "\n" for line in lines))


def summary_row(summary: dict) -> dict:
    """The table's columns taken from one run's summary.json."""
    steps = summary.get("steps", [])
    by_step = {s["step"]: s for s in steps}
    events = summary.get("events", [])
    first = events[0]["step"] if events else None
    separated = next((s for s in steps if s.get("pieces", 1) > 1), None)
    step_ms = [1e3 * sum(s.get("timings", {}).values()) for s in steps]
    prov = summary.get("provenance", {})
    row = {"steps_run": summary.get("steps_run"), "first_fracture_step": first,
           "first_fracture_load_factor": _first_load(events, by_step),
           "events": len(events), "pieces": summary.get("final", {}).get("pieces"),
           "separated_step": separated["step"] if separated else None,
           "failure_load": separated["load_factor"] if separated else None,
           "step_ms_median": float(np.median(step_ms)) if step_ms else None,
           "wall_seconds": summary.get("wall_seconds"), "solver": summary.get("solver")}
    row.update({key: prov.get(key) for key in PROVENANCE_COLUMNS})
    row["device"] = prov.get("device", summary.get("device"))
    return row


def table_rows(entries: list[dict], results: dict, summaries: dict, keys: list[str]) -> list[dict]:
    """One row per manifest entry (see the module docstring); ``summaries``: id -> the run's
    summary.json when it holds the manifest's configuration, else None."""
    rows = []
    for entry in entries:
        result = results.get(entry["id"], {})
        summary = summaries.get(entry["id"])
        code = result.get("exit_code", 0 if summary is not None and "error" not in summary else None)
        row = {"id": entry["id"], **{key: entry["overrides"][key] for key in keys}, "exit_code": code,
               "status": "not run" if not result and summary is None else ("ok" if code == 0 else "failed"),
               "error": _error_line(summary, result, code)}
        row.update(summary_row(summary) if summary is not None
                   else dict.fromkeys(SUMMARY_COLUMNS + PROVENANCE_COLUMNS))
        row.update({"config_hash": entry["config_hash"], "out": entry["out"]})
        rows.append(row)
    return rows


def _error_line(summary: Optional[dict], result: dict, code) -> Optional[str]:
    """Why a run failed, in one line: its summary's error, else the last of warp-paper's lines on its
    stderr, else its last line."""
    if summary is not None and summary.get("error"):
        return str(summary["error"]).splitlines()[0]
    lines = (result.get("stderr_tail") or "").splitlines() if code != 0 else []
    own = [line for line in lines if line.startswith("warp-paper:")]  # the CLI's one-line errors
    return (own or lines or [None])[-1]


def write_table(sweep_dir: Path, entries: list[dict], results: dict, summaries: dict, keys: list[str]) -> Path:
    """``sweep.csv`` (and ``sweep.parquet`` when pyarrow is importable), atomically; returns the CSV."""
    rows = table_rows(entries, results, summaries, keys)
    columns = list(rows[0]) if rows else ["id", *keys, "exit_code", "status"]
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    writer.writerows({k: _csv_value(v) for k, v in row.items()} for row in rows)
    path = Path(sweep_dir) / "sweep.csv"
    atomic_write_text(path, buf.getvalue())
    _write_parquet(Path(sweep_dir) / "sweep.parquet", rows, columns)
    return path


def _csv_value(value):
    if value is None:
        return ""
    return json.dumps(value) if isinstance(value, (list, dict)) else value


def _write_parquet(path: Path, rows: list[dict], columns: list[str]) -> None:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return
    table = pa.table({c: arrow_column([row[c] for row in rows]) for c in columns})
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    atomic_write_bytes(path, sink.getvalue().to_pybytes())


def arrow_column(values: list) -> list:
    """Values of one column in one Arrow type: ints and floats together as floats; anything
    mixed with text (or a list or table) as text."""
    present = [v for v in values if v is not None]
    if all(isinstance(v, bool) for v in present) or all(isinstance(v, str) for v in present):
        return values
    numbers = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present)
    if numbers and any(isinstance(v, float) for v in present):
        return [None if v is None else float(v) for v in values]
    if numbers:
        return values
    return [None if v is None else (v if isinstance(v, str) else json.dumps(v)) for v in values]


def _first_load(events: list, by_step: dict):
    """The first fracture's load factor: its event's, else (an older summary) its step's."""
    if not events:
        return None
    if "load_factor" in events[0]:
        return events[0]["load_factor"]
    step = by_step.get(events[0]["step"])
    return step["load_factor"] if step else None
