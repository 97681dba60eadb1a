"""Parameter sweeps: ``warp-paper sweep --config BASE.toml --vary KEY=VALUES ... --out S``.

The sweep is the product of the ``--vary`` lists over the base scenario (a preset or a TOML file,
with ``--set`` and the scenario flags applied). Each point is one ``warp-paper run`` process of its
own (so a crash or a Warp error cannot take a worker down), run on Dask distributed
(``sweep_cluster.py``). The sweep folder S holds:

- ``manifest.jsonl``: one line per run: ``id``, ``overrides`` (varied key -> value), ``config_hash``
  (SHA-256 of the resolved configuration as the run reads it), ``config`` (``configs/<id>.toml``,
  that configuration) and ``out`` (``runs/<id>``, the run's output folder). The id is a hash of the
  overrides, so a point keeps its folder when other values are added to the sweep.
- ``results.jsonl``: per run its exit code, the tail of its stderr, its wall time, and whether it
  was skipped as already finished.
- ``sweep.csv`` (and ``sweep.parquet`` with pyarrow): one row per run (``sweep_table.py``).

A rerun into the same S resumes: a run is finished when its ``summary.json`` holds a
configuration whose hash is the manifest's and is marked neither errored nor interrupted;
finished runs are skipped, the others (missing, failed, or run with another configuration) run
again. VALUES is a comma list of TOML values (``1.5,2.0``, ``"cst","truss"``, ``[1, 2],[3, 4]``;
bare words are strings), an integer range ``a..b`` (both ends included) or a float range
``lo:hi:n`` (n evenly spaced values, both ends included).
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import hashlib
import itertools
import json
import re
import sys
from pathlib import Path
from typing import Optional

from ..errors import InputError

__all__ = ["add_sweep_options", "require_dask", "parse_vary", "expand", "config_hash", "read_summary", "is_finished",
           "run_sweep"]

INT_RANGE = re.compile(r"^\s*(-?\d+)\s*\.\.\s*(-?\d+)\s*$")
FLOAT_RANGE = re.compile(r"^\s*([-+0-9.eE]+)\s*:\s*([-+0-9.eE]+)\s*:\s*(\d+)\s*$")
MAX_RUNS = 100_000
"""A product larger than this is refused as a typo rather than queued."""


def add_sweep_options(p: argparse.ArgumentParser) -> None:
    """The sweep's own options (the scenario options come from the CLI's ``run``)."""
    p.add_argument("--vary", action="append", default=[], metavar="SECTION.KEY=VALUES", required=True,
                   help="values of one config key: a,b,c (TOML values), an integer range a..b, or lo:hi:n "
                        "(repeatable; the sweep is the product)")
    p.add_argument("--out", type=Path, required=True, help="the sweep folder (manifest, runs/, sweep.csv)")
    p.add_argument("--jobs", type=int, help="workers of the local cluster (default: one per core, or per GPU)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="a running Dask scheduler, e.g. tcp://host:8786")
    p.add_argument("--save-states", action="store_true", help="each run writes states/ (see 'run')")
    p.add_argument("--save-every", type=int, default=1, help="with --save-states/--export: every k-th step")
    p.add_argument("--export", default="", help="each run's exports (see 'run --export')")
    p.add_argument("--quiet", action="store_true", help="no line per finished run")


def require_dask() -> None:
    """Fail before any work when Dask distributed is not installed."""
    import importlib.util

    if importlib.util.find_spec("distributed") is None:
        raise InputError("sweep needs dask distributed: pip install 'warp-paper[sweep]'")


def parse_vary(text: str) -> tuple[str, list]:
    """'section.key=VALUES' -> (key, values) (see the module docstring for VALUES)."""
    from .config import validate_keys

    lhs, sep, rhs = text.partition("=")
    key = lhs.strip()
    if not sep or "." not in key or not rhs.strip():
        raise InputError(f"--vary {text!r}: expected section.key=VALUES, e.g. material.tau=1.5,2.0")
    section, name = key.split(".", 1)
    validate_keys({section: {name: None}})
    values = _values(rhs, f"--vary {key}")
    # 1 and 1.0 are one value to the simulation, so a duplicate too.
    canonical = [json.dumps(float(v) if isinstance(v, int) and not isinstance(v, bool) else v, sort_keys=True)
                 for v in values]
    if len(set(canonical)) != len(canonical):
        dup = next(c for c in canonical if canonical.count(c) > 1)
        raise InputError(f"--vary {key}: the value {dup} is given twice")
    return key, values


def _values(text: str, where: str) -> list:
    m = INT_RANGE.match(text)
    if m:
        lo, hi = int(m.group(1)), int(m.group(2))
        if hi < lo:
            raise InputError(f"{where}={text}: the range ends below its start")
        return list(range(lo, hi + 1))
    m = FLOAT_RANGE.match(text)
    if m:
        try:
            lo, hi = float(m.group(1)), float(m.group(2))
        except ValueError:
            raise InputError(f"{where}={text}: lo:hi:n needs two numbers and a count") from None
        n = int(m.group(3))
        if n < 1:
            raise InputError(f"{where}={text}: lo:hi:n needs n >= 1")
        return [lo] if n == 1 else [lo + (hi - lo) * k / (n - 1) for k in range(n)]
    return [_toml_value(item, where) for item in _split_top_level(text, where)]


def _toml_value(text: str, where: str):
    """A TOML value, or the bare text as a string (as ``--set`` does)."""
    from .config import tomllib

    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        if any(c in text for c in "[]{}\"'"):
            raise InputError(f"{where}: {text!r} is not a TOML value") from None
        return text


def _split_top_level(text: str, where: str) -> list[str]:
    """Split at the commas outside brackets, braces and quotes."""
    items, depth, quote, start = [], 0, None, 0
    for i, c in enumerate(text):
        if quote:
            quote = None if c == quote else quote
        elif c in "\"'":
            quote = c
        elif c in "[{":
            depth += 1
        elif c in "]}":
            depth -= 1
        elif c == "," and depth == 0:
            items.append(text[start:i])
            start = i + 1
    items.append(text[start:])
    items = [s.strip() for s in items]
    if any(not s for s in items):
        raise InputError(f"{where}: an empty value in {text!r}")
    return items


def config_hash(config: dict) -> str:
    """SHA-256 of a configuration's canonical JSON (key order does not matter)."""
    return hashlib.sha256(json.dumps(config, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def expand(base: dict, varies: list[tuple[str, list]]) -> list[dict]:
    """The manifest entries of the product of ``varies`` over ``base``; each entry also holds the
    TOML text of its configuration under ``config_text`` (not written to the manifest)."""
    from .config import dump_config, tomllib

    count = 1
    for _, values in varies:
        count *= len(values)
    if count > MAX_RUNS:
        raise InputError(f"--vary: the product has {count} runs; at most {MAX_RUNS}")
    entries = []
    for point in itertools.product(*(values for _, values in varies)):
        overrides = {key: value for (key, _), value in zip(varies, point)}
        config = copy.deepcopy(base)
        for key, value in overrides.items():
            section, name = key.split(".", 1)
            config.setdefault(section, {})[name] = value
        text = dump_config(config)
        run_id = hashlib.sha256(json.dumps(overrides, sort_keys=True).encode()).hexdigest()[:12]
        entries.append({"id": run_id, "overrides": overrides, "config_hash": config_hash(tomllib.loads(text)),
                        "config": f"configs/{run_id}.toml", "out": f"runs/{run_id}", "config_text": text})
    return entries


def read_summary(sweep_dir: Path, entry: dict) -> Optional[dict]:
    """The run's summary.json when it holds the manifest's configuration, else None."""
    try:
        summary = json.loads((Path(sweep_dir) / entry["out"] / "summary.json").read_text())
    except (OSError, ValueError):
        return None
    ok = isinstance(summary, dict) and isinstance(summary.get("config"), dict)
    return summary if ok and config_hash(summary["config"]) == entry["config_hash"] else None


def is_finished(sweep_dir: Path, entry: dict) -> bool:
    """Whether the run of ``entry`` finished with the manifest's configuration (module docstring)."""
    summary = read_summary(sweep_dir, entry)
    return summary is not None and not summary.get("error") and not summary.get("interrupted")


def run_sweep(args, scenario) -> int:
    """The ``sweep`` command: ``scenario`` is the built base scenario. Everything is checked (the
    --vary keys, the options, the folder, the scheduler) before anything is written. Exit 0 when
    every run finished, 1 when any failed (their exit codes are in results.jsonl and the table)."""
    from . import sweep_cluster, sweep_table
    from .runner import RunOptions

    varies = [parse_vary(text) for text in args.vary]
    keys = [key for key, _ in varies]
    if len(set(keys)) != len(keys):
        raise InputError(f"--vary {next(k for k in keys if keys.count(k) > 1)} is given twice")
    export = tuple(f for f in args.export.split(",") if f)
    RunOptions(out_dir=args.out, save_states=args.save_states, save_every=args.save_every, export=export)
    jobs = sweep_cluster.check_jobs(args.jobs, args.scheduler)
    sweep_dir = _check_sweep_dir(args.out)
    entries = expand(_absolute_paths(scenario.config), varies)
    todo = [entry for entry in entries if not is_finished(sweep_dir, entry)]
    gpus = [] if args.scheduler else sweep_cluster.local_gpus(scenario.run.device)
    say = (lambda line: None) if args.quiet else (lambda line: print(line, file=sys.stderr, flush=True))
    with contextlib.ExitStack() as stack:
        client = stack.enter_context(sweep_cluster.connect(args.scheduler, jobs, gpus, len(todo))) if todo else None
        _write_inputs(sweep_dir, entries)
        results = _carried_results(sweep_table.read_results(sweep_dir), entries, todo)
        sweep_table.write_results(sweep_dir, entries, results)
        say(f"warp-paper sweep: {len(entries)} runs, {len(entries) - len(todo)} already finished")
        ran = sweep_cluster.execute(client, sweep_dir, todo, _run_args(args, export), gpus) if todo else ()
        try:
            for done, result in enumerate(ran, start=1):
                results[result["id"]] = result
                sweep_table.write_results(sweep_dir, entries, results)
                say(f"[{done}/{len(todo)}] {result['id']} exit {result['exit_code']} "
                    f"({result['wall_seconds']:.1f} s)")
        except KeyboardInterrupt:  # the cluster closes, its workers kill their runs
            print(f"warp-paper sweep: interrupted; the same command resumes it ({sweep_dir})", file=sys.stderr)
            return 130
    summaries = {entry["id"]: read_summary(sweep_dir, entry) for entry in entries}
    table = sweep_table.write_table(sweep_dir, entries, results, summaries, keys)
    failed = sum(results.get(e["id"], {}).get("exit_code") != 0 for e in entries)
    say(f"warp-paper sweep: {len(entries) - failed} finished, {failed} failed; table in {table}")
    return 1 if failed else 0


def _carried_results(previous: dict, entries: list[dict], todo: list[dict]) -> dict:
    """The results kept from an earlier sweep: those of the runs skipped now as finished (marked
    ``skipped``); the runs to do start without one."""
    pending = {entry["id"] for entry in todo}
    out = {}
    for entry in entries:
        if entry["id"] not in pending:
            out[entry["id"]] = dict(previous.get(entry["id"], {"exit_code": 0, "wall_seconds": 0.0}),
                                    id=entry["id"], skipped=True)
    return out


def _check_sweep_dir(sweep_dir: Path) -> Path:
    """S may be new, empty, or an earlier sweep's folder (it has a manifest); nothing else."""
    sweep_dir = Path(sweep_dir)
    if sweep_dir.exists() and not sweep_dir.is_dir():
        raise InputError(f"--out {str(sweep_dir)!r} exists and is not a directory")
    if sweep_dir.exists() and any(sweep_dir.iterdir()) and not (sweep_dir / "manifest.jsonl").is_file():
        raise InputError(f"--out {str(sweep_dir)!r} is not empty and holds no sweep (no manifest.jsonl)")
    return sweep_dir


def _absolute_paths(config: dict) -> dict:
    """The base configuration with a relative mesh.file made absolute, so that runs started in
    another working directory (a worker's) read the same file."""
    mesh = config.get("mesh", {})
    if "file" not in mesh or Path(str(mesh["file"])).is_absolute():
        return config
    out = copy.deepcopy(config)
    out["mesh"]["file"] = str(Path(str(mesh["file"])).resolve())
    return out


def _run_args(args, export: tuple) -> list[str]:
    """The output options every run gets."""
    out = ["--save-every", str(args.save_every)]
    if args.save_states:
        out.append("--save-states")
    if export:
        out += ["--export", ",".join(export)]
    return out


def _write_inputs(sweep_dir: Path, entries: list[dict]) -> None:
    """manifest.jsonl and configs/<id>.toml, each written atomically."""
    from ..files import atomic_write_text

    for entry in entries:
        path = sweep_dir / entry["config"]
        if not path.is_file() or path.read_text() != entry["config_text"]:
            atomic_write_text(path, entry["config_text"])
    lines = [json.dumps({k: v for k, v in e.items() if k != "config_text"}) for e in entries]
    atomic_write_text(sweep_dir / "manifest.jsonl", "\n".join(lines) + "\n")
