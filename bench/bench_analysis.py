"""One analysis (assemble K + solve + the fracture kernels) on the paper's scene at the paper's
grids and at 100 x 100 and 317 x 317, in paper mode (K changes every step) and elastic mode.

    python bench/bench_analysis.py [--quick] [--device cpu|cuda] [--grids 8,24,317]
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.common import add_results_option, machine, print_table, write_results  # noqa: E402

GRIDS = [8, 12, 16, 20, 24, 100, 317]
GOALS_MS = {24: 1.0, 317: 250.0}


def simulator(grid: int, mode: str, device: str, solver: str | None = None, dtype: str = "float64", extra=()):
    """The paper's scene (paper-fig1b) on a grid x grid mesh, toughness out of reach, with the
    further overrides ``extra`` ('table.key=value')."""
    from warp_paper.app.config import apply_overrides, build, load_config

    name, cfg = load_config("paper-fig1b")
    sets = [f"mesh.grid={grid}", "material.tau=1e30", f'run.mode="{mode}"', f'run.device="{device}"',
            f'run.dtype="{dtype}"']
    if solver:
        sets.append(f'run.solver="{solver}"')
    sc = build(name, apply_overrides(cfg, [*sets, *extra]))
    return sc.simulator()


def solver_phases(stats) -> dict:
    """Seconds of the last solve's phases where the solver times them (warp-amg, sksparse), else none."""
    from warp_paper.solvers.amg import AMGStats
    from warp_paper.solvers.cholmod_update import UpdateStats

    return stats.last_phases if isinstance(stats, (AMGStats, UpdateStats)) else {}


def tear_every_step(sim, first) -> tuple[int, float]:
    """Set the toughness to 0.9 of the largest separation eigenvalue of ``first`` (the record of
    ``sim``'s first step), so that the sheet tears every step; returns that node and eigenvalue."""
    value = np.linalg.eigvalsh(first.state.node_separation)[:, 1]
    node, largest = int(np.argmax(value)), float(value.max())
    sim.model.material = dataclasses.replace(sim.model.material, tau=0.9 * largest)  # the toughness follows it
    return node, largest


def measure(grid: int, mode: str, device: str, steps: int) -> dict:
    sim = simulator(grid, mode, device)
    sim.step()  # compile and first factorization outside the timings
    phases = {"assemble": [], "solve": [], "kernels": []}
    for _ in range(steps):
        rec = sim.step()
        for k in phases:
            phases[k].append(rec.timings[k])
    total = [sum(v) for v in zip(*phases.values())]
    return {"grid": grid, "mode": mode, "nodes": sim.model.node_count, "triangles": sim.model.tri_count,
            "analysis_ms": 1e3 * statistics.median(total),
            **{f"{k}_ms": 1e3 * statistics.median(v) for k, v in phases.items()},
            "goal_ms": GOALS_MS.get(grid), "factorizations": sim.solver.stats.factorizations}  # CHOLMOD's


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="fewer steps per size")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--grids", default=",".join(map(str, GRIDS)))
    add_results_option(ap)
    args = ap.parse_args(argv)
    rows = []
    for grid in map(int, args.grids.split(",")):
        for mode in ("paper", "elastic"):
            steps = 3 if args.quick else (5 if grid >= 300 else 20)
            rows.append(measure(grid, mode, args.device, steps))
            print(f"  {grid} x {grid} {mode}: {rows[-1]['analysis_ms']:.2f} ms", file=sys.stderr, flush=True)
    table = print_table(rows, [("grid", "grid", "d"), ("mode", "mode", ""), ("nodes", "nodes", "d"),
                               ("triangles", "triangles", "d"), ("analysis_ms", "analysis ms", ".3f"),
                               ("assemble_ms", "assemble", ".3f"), ("solve_ms", "solve", ".3f"),
                               ("kernels_ms", "kernels", ".3f"), ("goal_ms", "goal ms", "")])
    write_results(f"analysis_{args.device}", {"machine": machine(args.device), "rows": rows,
                                              "time": time.strftime("%Y-%m-%d %H:%M:%S")}, table,
                  results=args.results)


if __name__ == "__main__":
    main()
