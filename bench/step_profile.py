"""Where a full step's host time goes: cProfile over torn steps of the paper's scene, the functions
with the most own time and the most cumulative time, beside the step's phase timings.

The toughness is set, as in bench_step, to 0.9 of the first step's largest separation eigenvalue
so that the sheet tears every step. The device is synchronised inside the timed phases already
(every phase ends with a host copy), so cProfile's times are wall-clock times of the step.

    python bench/step_profile.py [--grid 708] [--steps 4] [--device cuda] [--solver warp-amg]
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from bench.bench_analysis import simulator, solver_phases, tear_every_step  # noqa: E402
from bench.common import add_results_option, machine, write_results  # noqa: E402
from warp_paper.solvers import SOLVERS  # noqa: E402


def profile(grid: int, steps: int, device: str, solver: str | None, top: int) -> tuple[dict, str]:
    sim = simulator(grid, "paper", device, solver)
    tear_every_step(sim, sim.step())
    sim.step()  # the first torn step compiles what tearing needs
    prof, times, phases = cProfile.Profile(), [], {}
    for _ in range(steps):
        t0 = time.perf_counter()
        prof.enable()
        rec = sim.step()
        prof.disable()
        times.append(time.perf_counter() - t0)
        for k, v in rec.timings.items():
            phases.setdefault(k, []).append(v)
        for k, v in solver_phases(sim.solver.stats).items():
            phases.setdefault(f"solve_{k}", []).append(v)
        del rec  # as the runner does: an unread record copies nothing to the host
    stats = pstats.Stats(prof)
    rows = []
    for (file, line, name), (cc, nc, tt, ct, _) in stats.stats.items():
        rows.append({"function": f"{Path(file).name}:{line}({name})", "calls": nc,
                     "own_ms": 1e3 * tt / steps, "cum_ms": 1e3 * ct / steps})
    by_own = sorted(rows, key=lambda r: -r["own_ms"])[:top]
    by_cum = sorted(rows, key=lambda r: -r["cum_ms"])[:top]
    result = {"grid": grid, "triangles": sim.model.tri_count, "steps": steps, "solver": sim.solver.name,
              "step_ms": 1e3 * statistics.median(times),
              "phases_ms": {k: 1e3 * statistics.median(v) for k, v in phases.items()},
              "by_own": by_own, "by_cum": by_cum}
    out = io.StringIO()
    out.write(f"grid {grid} ({result['triangles']} triangles), solver {result['solver']}, "
              f"step {result['step_ms']:.1f} ms (median of {steps})\n\n")
    out.write("| phase | ms |\n| --- | --- |\n")
    for k, v in result["phases_ms"].items():
        out.write(f"| {k} | {v:.2f} |\n")
    for title, table in (("most own time", by_own), ("most cumulative time", by_cum)):
        out.write(f"\n{title} (ms per step)\n\n| function | calls | own | cumulative |\n| --- | --- | --- | --- |\n")
        for r in table:
            out.write(f"| {r['function']} | {r['calls'] // steps} | {r['own_ms']:.2f} | {r['cum_ms']:.2f} |\n")
    return result, out.getvalue()


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--grid", type=int, default=708)
    ap.add_argument("--steps", type=int, default=4)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--solver", choices=list(SOLVERS))
    ap.add_argument("--top", type=int, default=30)
    add_results_option(ap)
    args = ap.parse_args(argv)
    if args.grid < 2 or args.steps < 1 or args.top < 1:
        raise SystemExit("--grid must be >= 2, --steps and --top >= 1")
    result, table = profile(args.grid, args.steps, args.device, args.solver, args.top)
    print(table)
    name = f"step_profile_{args.device.split(':')[0]}" + (f"_{args.solver}" if args.solver else "")
    write_results(name, {"machine": machine(args.device), **result}, table, results=args.results)


if __name__ == "__main__":
    main()
