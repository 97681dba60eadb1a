"""The full step (analysis + selection + rebuild) on the paper's scene, beside the paper's own
timings and the obvious peers (bench/peers.py), with the peak memory of each size.

Each size runs in its own process so its peak resident memory is its own: the table gives the
process's peak and the part above the process's memory once Python, NumPy and Warp are loaded
(bench.common.SizeMemory), per triangle; on a GPU also the device's peak (the high-water mark of
Warp's memory pool there), per triangle. The toughness is set
to 0.9 of the first step's largest separation eigenvalue, so that the sheet tears, and the step's
figures are the medians of the timed steps that tore (column 'torn': how many of the timed steps;
at a fixed toughness the sheet relaxes and stops tearing, at grid 100 after about ten of its
twenty steps), the other steps' median beside them ('untorn ms'); with ``--tears none`` the
toughness stays out of reach, and the steps only move the nodes (the steps of a run between its
tears, where a solver that keeps a factor pays no rebuild). Where fewer than 10 steps are timed,
two run untimed first (the costs a run pays once, at its first tear: WARMUP_STEPS; their times are
the JSON's 'warmup_s'). 'mean ms' is the mean of every timed step, torn or not, those that factored
included: what a long run (``--steps 40``) costs a step.

    python bench/bench_step.py [--quick] [--device cpu|cuda] [--grids 8,24,317] [--tears every|none]
                               [--steps N] [--results DIR]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench.common import SizeMemory, add_results_option, machine, print_table, write_results  # noqa: E402
from warp_paper.solvers import SOLVERS  # noqa: E402

GRIDS = [8, 12, 16, 20, 24, 100, 317, 708, 1000]
WARMUP_STEPS, WARMUP_BELOW = 2, 10
"""Where fewer than WARMUP_BELOW steps are timed (the sizes above grid 317), WARMUP_STEPS steps run
untimed first, after the toughness is set: the sheet's first tear (whose rebuild builds the mesh's
edge topology: 0.85 s at 1e6 triangles) and the first rank update (where a supernodal factor turns
simplicial: that step's solve took 3.5 s at 1e6, the next ones 1.0-1.4 s) happen once a run, and
two such steps of three set the median. Of 10 or 20 they do not, and a small sheet at a fixed
toughness tears in its first steps alone (grid 8 once in 20)."""
PAPER_SECONDS = {8: 0.7, 12: 1.8, 16: 4.9, 20: 12.2, 24: 22.2}  # docs/method.md section 9
LOOP_PEER_MAX, VECTOR_PEER_MAX = 24, 317


def worker(grid: int, steps: int, device: str, peers: bool, solver: str | None = None,
           sweeps: int | None = None, dtype: str = "float64", amg_precision: str | None = None,
           sets: tuple = (), tears: str = "every") -> dict:
    import warp as wp

    import warp_paper.simulation  # noqa: F401  (loaded before the baseline, as are NumPy and Warp)
    from bench.bench_analysis import simulator, solver_phases, tear_every_step
    from bench.peers import loop_analysis, vectorised_analysis
    from warp_paper.solvers.amg import AMGStats

    wp.init()
    memory = SizeMemory()
    amg = [f"solver.amg_sweeps={sweeps}"] if sweeps is not None else []
    amg += [f'solver.amg_precision="{amg_precision}"'] if amg_precision is not None else []
    amg += list(sets)
    sim = simulator(grid, "paper", device, solver, dtype, amg)
    t0 = time.perf_counter()
    first = sim.step()
    first_s = time.perf_counter() - t0
    if tears == "every":
        ours_node, ours_value = tear_every_step(sim, first)
    else:  # the toughness stays out of reach: steps that only move the nodes (paper mode's drift)
        value = np.linalg.eigvalsh(first.state.node_separation)[:, 1]
        ours_node, ours_value = int(np.argmax(value)), float(value.max())
    warmup = []
    for _ in range(WARMUP_STEPS if steps < WARMUP_BELOW else 0):
        t0 = time.perf_counter()
        sim.step()
        warmup.append(time.perf_counter() - t0)
    timed = []  # per step: seconds, CPU seconds, events, CG iterations, phases
    for _ in range(steps):
        t0, c0 = time.perf_counter(), time.process_time()
        rec = sim.step()
        seconds, cpu_seconds = time.perf_counter() - t0, time.process_time() - c0
        phases = {f"solve_{k}": v for k, v in solver_phases(sim.solver.stats).items()} | dict(rec.timings)
        timed.append((seconds, cpu_seconds, len(rec.events), sim.solver.stats.last_iterations, phases))
        del rec  # as the runner does: an unread record copies nothing to the host
    # With tears: the medians of the steps that tore (a fixed toughness stops tearing once the
    # sheet has relaxed: at grid 100 after about ten steps), the others' step time beside them.
    torn = [t for t in timed if t[2]]
    chosen = torn if tears == "every" and torn else timed
    phase_names = dict.fromkeys(k for t in chosen for k in t[4])
    iterations = [t[3] for t in chosen]
    row = {"grid": grid, "nodes": first.node_count, "triangles": first.tri_count, "steps": steps,
           "events": sum(t[2] for t in timed), "torn_steps": len(torn), "timed_steps": len(chosen),
           "torn": f"{len(torn)}/{steps}",
           "step_ms": 1e3 * statistics.median(t[0] for t in chosen),
           "step_cpu_ms": 1e3 * statistics.median(t[1] for t in chosen), "first_step_s": first_s,
           "mean_step_ms": 1e3 * statistics.fmean(t[0] for t in timed), "iterations_last": timed[-1][3],
           "warmup_s": warmup,
           **{f"{k}_ms": 1e3 * statistics.median(t[4][k] for t in chosen if k in t[4]) for k in phase_names},
           **memory.row(first.tri_count), "paper_s": PAPER_SECONDS.get(grid), "solver": sim.solver.name,
           "iterations": statistics.median(iterations), "iterations_max": max(iterations)}
    if tears == "every" and len(torn) < len(timed):
        row["untorn_step_ms"] = 1e3 * statistics.median(t[0] for t in timed if not t[2])
    if sim.device.is_cuda:  # the GPU's own peak: the high-water mark of Warp's memory pool on it
        peak = wp.get_mempool_used_mem_high(sim.device) / 2 ** 20
        row.update(device_peak_mb=peak, device_bytes_per_triangle=peak * 2 ** 20 / first.tri_count)
    if isinstance(sim.solver.stats, AMGStats):
        row.update(setups=sim.solver.stats.setups, setup_s=sim.solver.stats.setup_seconds,
                   levels=list(sim.solver.stats.level_sizes))
    if row["paper_s"]:
        row["vs_paper"] = row["paper_s"] / (row["step_ms"] / 1e3)
    if peers:
        sim.reset()  # the initial model and control
        m, model, control = sim.model.material, sim.model, sim.control
        args = (model.node_rest_position, model.tri_nodes, control.node_fixed, control.node_load, m.E, m.A, m.t)
        peers = (("loop", loop_analysis, LOOP_PEER_MAX), ("scipy", vectorised_analysis, VECTOR_PEER_MAX))
        for name, fn, limit in peers:
            if grid > limit:
                continue
            t0 = time.perf_counter()
            peer_value = fn(*args)
            row[f"{name}_ms"] = 1e3 * (time.perf_counter() - t0)
            row[f"{name}_same_node"] = int(np.argmax(peer_value)) == ours_node
            row[f"{name}_value_rel_err"] = abs(float(peer_value.max()) - ours_value) / ours_value
            row[f"vs_{name}"] = row[f"{name}_ms"] / row["step_ms"]
    return row


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="grids up to 100, few steps")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--grids")
    ap.add_argument("--no-peers", action="store_true")
    ap.add_argument("--solver", choices=list(SOLVERS), help="default: the run's (run.solver unset)")
    ap.add_argument("--sweeps", type=int, help="warp-amg: fine-level Jacobi sweeps per side of the V-cycle")
    ap.add_argument("--amg-precision", choices=["float32", "float64"],
                    help="warp-amg: the hierarchy matrices' value precision (default: the solver's, float32)")
    ap.add_argument("--dtype", choices=["float64", "float32"], default="float64",
                    help="the analysis kernels' precision (the solve is float64 either way)")
    ap.add_argument("--set", action="append", default=[], metavar="TABLE.KEY=VALUE",
                    help="a configuration override, as warp-paper run's --set (repeatable): solver options")
    ap.add_argument("--tears", choices=["every", "none"], default="every",
                    help="every: the toughness is set below the first step's largest separation value, so that "
                         "the sheet tears, and the figures are the medians of the steps that tore (the issue's "
                         "step); none: it stays out of reach, so the steps only move the nodes")
    ap.add_argument("--worker", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--steps", type=int, help="timed steps per size (default: 20 up to grid 100, 10 up to 317, "
                                             "3 above; 3 with --quick): a long run shows how CG's iterations "
                                             "grow as the crack does (the 'mean ms' column)")
    add_results_option(ap)
    args = ap.parse_args(argv)
    if args.steps is not None and args.steps < 1:
        ap.error("--steps needs a count >= 1")
    if args.sweeps is not None and (args.solver != "warp-amg" or args.sweeps < 1):
        ap.error("--sweeps needs --solver warp-amg and a count >= 1")
    if args.amg_precision is not None and args.solver != "warp-amg":
        ap.error("--amg-precision needs --solver warp-amg")
    if args.worker:
        print("RESULT " + json.dumps(worker(args.worker, args.steps, args.device, not args.no_peers, args.solver,
                                            args.sweeps, args.dtype, args.amg_precision, tuple(args.set),
                                            args.tears)))
        return
    grids = [int(g) for g in args.grids.split(",")] if args.grids else [g for g in GRIDS if not args.quick or g <= 100]
    rows = []
    for grid in grids:
        steps = args.steps or (3 if args.quick else (20 if grid <= 100 else 10 if grid <= 317 else 3))
        cmd = [sys.executable, str(Path(__file__)), "--worker", str(grid), "--steps", str(steps),
               "--device", args.device]
        if args.no_peers:
            cmd.append("--no-peers")
        if args.solver:
            cmd += ["--solver", args.solver]
        if args.sweeps is not None:
            cmd += ["--sweeps", str(args.sweeps)]
        cmd += ["--dtype", args.dtype]
        if args.amg_precision is not None:
            cmd += ["--amg-precision", args.amg_precision]
        for override in args.set:
            cmd += ["--set", override]
        cmd += ["--tears", args.tears]
        out = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
        lines = [line for line in out.stdout.splitlines() if line.startswith("RESULT ")]
        if not lines:
            print(out.stderr[-2000:], file=sys.stderr)
            raise SystemExit(f"grid {grid} failed")
        rows.append(json.loads(lines[-1][7:]))
        print(f"  {grid} x {grid}: {rows[-1]['step_ms']:.2f} ms/step", file=sys.stderr, flush=True)
    table = print_table(rows, [
        ("grid", "grid", "d"), ("triangles", "triangles", "d"), ("torn", "torn", ""),
        ("step_ms", "step ms", ".3f"), ("step_cpu_ms", "step CPU ms", ".3f"),
        ("untorn_step_ms", "untorn ms", ".3f"),
        ("prepare_ms", "prepare", ".3f"), ("assemble_ms", "assemble", ".3f"), ("solve_ms", "solve", ".3f"),
        ("iterations", "CG its", ".0f"), ("mean_step_ms", "mean ms", ".3f"),
        ("kernels_ms", "kernels", ".3f"),
        ("rebuild_ms", "rebuild", ".3f"), ("paper_s", "paper s", ""), ("vs_paper", "x paper", ".0f"),
        ("loop_ms", "loop peer ms", ".1f"), ("vs_loop", "x loop", ".0f"), ("scipy_ms", "scipy peer ms", ".1f"),
        ("vs_scipy", "x scipy", ".1f"), ("peak_rss_mb", "peak MiB", ".0f"), ("bytes_per_triangle", "B/tri", ".0f"),
        ("size_peak_mb", "own MiB", ".0f"), ("size_bytes_per_triangle", "own B/tri", ".0f"),
        *([("device_peak_mb", "GPU peak MiB", ".0f"), ("device_bytes_per_triangle", "GPU B/tri", ".0f")]
          if args.device.startswith("cuda") else [])])
    agree = all(r.get(f"{p}_same_node", True) and r.get(f"{p}_value_rel_err", 0) < 1e-6
                for r in rows for p in ("loop", "scipy"))
    print(f"peers agree (same fracture node, eigenvalue to 1e-6): {agree}")
    name = (f"step_{args.device.split(':')[0]}" + (f"_{args.solver}" if args.solver else "")
            + (f"_sweeps{args.sweeps}" if args.sweeps is not None else "")
            + ("_float32" if args.dtype == "float32" else "")
            + (f"_amg{args.amg_precision}" if args.amg_precision is not None else "")
            + ("_notears" if args.tears == "none" else ""))
    write_results(name, {"machine": machine(args.device), "solver": args.solver, "sweeps": args.sweeps,
                         "amg_precision": args.amg_precision, "sets": args.set, "tears": args.tears,
                         "dtype": args.dtype, "rows": rows,
                         "peers_agree": agree},
                  table, results=args.results)


if __name__ == "__main__":
    main()
