"""Solvers side by side on the full tearing step: bench_step.py run several times per variant,
the variants interleaved (the machine being shared, a slow spell falls on both), and the median
over the runs of each run's median step.

A variant is a solver name, optionally with --set overrides after a colon
(``sksparse:solver.sksparse_adaptive=false``). Each run of each variant is one bench_step.py
call (each grid in its own process), with its results kept under --runs DIR; the table gives per
grid and variant the median wall and process-CPU step and solve times, the runs' own medians, and
in how many of the paired runs (the same repetition) each variant was the faster.

    python bench/step_compare.py --grids 24,100 --reps 5 cholmod sksparse [--results DIR]
    python bench/step_compare.py --grids 24,100 --from DIR cholmod sksparse   # aggregate runs already made
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench.common import add_results_option, machine, print_table, write_results  # noqa: E402


def _folder(variant: str) -> str:
    return variant.replace(":", "_").replace("=", "-").replace(",", "+")


def run_variant(variant: str, grids: str, out: Path) -> float:
    """One bench_step.py run of ``variant`` into ``out``; returns the load average after it."""
    solver, _, sets = variant.partition(":")
    cmd = [sys.executable, str(ROOT / "bench" / "bench_step.py"), "--grids", grids, "--no-peers",
           "--solver", solver, "--results", str(out)]
    for override in filter(None, sets.split(",")):
        cmd += ["--set", override]
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    if done.returncode:
        print(done.stderr[-2000:], file=sys.stderr)
        raise SystemExit(f"{variant} failed")
    return os.getloadavg()[0]


def runs_of(folder: Path, variant: str) -> list[dict]:
    """Every run of ``variant`` under ``folder`` (rep<k>/<variant>/step_*.json), by repetition."""
    out = []
    for rep in sorted(folder.glob("rep*"), key=lambda p: int(p.name[3:])):
        for path in sorted((rep / _folder(variant)).glob("step_*.json")):
            for row in json.loads(path.read_text())["rows"]:
                out.append(dict(row, rep=int(rep.name[3:])))
    return out


def _median(rows: list[dict], key: str):
    """The median of ``key`` over the rows that have it (runs of an older bench_step lack the CPU
    time), None when none has."""
    values = [r[key] for r in rows if key in r]
    return statistics.median(values) if values else None


def aggregate(runs: dict) -> list[dict]:
    """Per grid and variant: medians over runs, the runs' medians, paired wins on wall time."""
    rows = []
    grids = sorted({r["grid"] for rs in runs.values() for r in rs})
    for grid in grids:
        by_variant = {v: {r["rep"]: r for r in rs if r["grid"] == grid} for v, rs in runs.items()}
        for variant, reps in by_variant.items():
            if not reps:
                continue
            rs = list(reps.values())
            wins = sum(all(reps[k]["step_ms"] < other[k]["step_ms"] for o, other in by_variant.items()
                           if o != variant and k in other) for k in reps)
            rows.append({"grid": grid, "triangles": rs[0]["triangles"], "variant": variant, "runs": len(rs),
                         "steps": rs[0]["steps"], "events": statistics.median(r["events"] for r in rs),
                         **{k: _median(rs, k) for k in ("step_ms", "step_cpu_ms", "solve_ms", "iterations",
                                                         "peak_rss_mb")},
                         "step_ms_runs": [round(r["step_ms"], 1) for r in rs],
                         "step_cpu_ms_runs": [round(r["step_cpu_ms"], 1) for r in rs if "step_cpu_ms" in r],
                         "wins": wins})
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("variants", nargs="+", help="solver[:table.key=value,...]")
    ap.add_argument("--grids", default="24,100")
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--runs", type=Path, default=Path("bench-runs"), help="where each run's results go")
    ap.add_argument("--from", dest="source", type=Path, help="aggregate the runs already in this folder")
    ap.add_argument("--name", default="step_cpu_compare")
    add_results_option(ap)
    args = ap.parse_args(argv)
    folder, loads = args.source or args.runs, []
    if args.source is None:
        for rep in range(1, args.reps + 1):
            for variant in args.variants:
                loads.append(run_variant(variant, args.grids, folder / f"rep{rep}" / _folder(variant)))
                print(f"  rep {rep} {variant} done, load {loads[-1]:.1f}", file=sys.stderr, flush=True)
    wanted = {int(g) for g in args.grids.split(",")}
    runs = {v: [r for r in runs_of(folder, v) if r["grid"] in wanted] for v in args.variants}
    rows = aggregate(runs)
    table = print_table(rows, [
        ("grid", "grid", "d"), ("triangles", "triangles", "d"), ("variant", "solver", ""), ("runs", "runs", "d"),
        ("step_ms", "step ms", ".1f"), ("step_cpu_ms", "step CPU ms", ".1f"), ("solve_ms", "solve ms", ".1f"),
        ("iterations", "CG its", ".1f"), ("wins", "faster in runs", "d"), ("step_ms_runs", "step ms, runs", ""),
        ("step_cpu_ms_runs", "step CPU ms, runs", ""), ("events", "events", ".0f"), ("peak_rss_mb", "peak MiB", ".0f")])
    write_results(args.name, {"machine": machine("cpu"), "variants": args.variants, "grids": args.grids,
                              "load_after_runs": loads, "rows": rows}, table, results=args.results)


if __name__ == "__main__":
    main()
