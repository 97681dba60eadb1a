"""warp-amg's set-up of the paper scene's first system against one CG iteration, on one host: what
a set-up costs in iterations there (the counts of ``RESETUP_GPU`` in warp_paper/solvers/amg/solver.py).

    python bench/gpu/setup_time.py GRID[,GRID...] LABEL [--steps N] [--results DIR]

Per grid: the set-up timed three times in one process (it runs PyAMG on the host; the device
holds the levels; the median, as the first also loads modules) and the level sizes it made; then
``--steps`` torn steps (the toughness at 0.9 of the first step's largest separation eigenvalue, as
bench_step.py tears), each solve's CG seconds over its iterations. The line per grid gives the
set-ups, the median seconds an iteration and their ratio, the set-up's worth in iterations;
--results writes them as setup_time_<LABEL>.json.
"""

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from bench.bench_analysis import simulator, tear_every_step  # noqa: E402


def measure(grid: int, steps: int, device: str) -> dict:
    sim = simulator(grid, "paper", device, "warp-amg")
    system = sim.next_system()
    setups = []
    for _ in range(3):
        t0 = time.perf_counter()
        sim.solver.set_up(system)
        setups.append(time.perf_counter() - t0)
    levels = list(sim.solver.hierarchy.sizes)
    tear_every_step(sim, sim.step())  # compiles the kernels and captures the graphs outside the timings
    per_iteration, iterations = [], []
    for _ in range(steps):
        sim.step()
        stats = sim.solver.stats
        if stats.last_iterations:
            iterations.append(stats.last_iterations)
            per_iteration.append(stats.last_phases["cg"] / stats.last_iterations)
    setup, it = statistics.median(setups), statistics.median(per_iteration)
    return {"grid": grid, "dofs": int(system.pattern.free_count), "setup_s": setups, "levels": levels,
            "iterations": iterations, "iteration_ms": 1e3 * it, "setup_iterations": round(setup / it),
            "setups_in_steps": sim.solver.stats.setups - 3}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("grids")
    ap.add_argument("label")
    ap.add_argument("--steps", type=int, default=6)
    ap.add_argument("--device", default="cuda")
    ap.add_argument("--results", type=Path, default=None)
    args = ap.parse_args(argv)
    rows = []
    for grid in map(int, args.grids.split(",")):
        row = measure(grid, args.steps, args.device)
        rows.append(row)
        print(args.label, grid, "dofs", row["dofs"], "set-up s", [round(s, 2) for s in row["setup_s"]],
              "levels", row["levels"], "iteration ms", round(row["iteration_ms"], 3), "its", row["iterations"],
              "set-up = iterations", row["setup_iterations"], flush=True)
    if args.results is not None:
        args.results.mkdir(parents=True, exist_ok=True)
        (args.results / f"setup_time_{args.label}.json").write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
