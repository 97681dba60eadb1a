"""Where the warp-amg solve spends its time at 1e6 triangles on a GPU: each kernel of a CG
iteration and of the V-cycle (per level, thread-per-row against lanes-per-row CSR), an eager
iteration against its CUDA-graph replay, and whole solves warm and cold.

    python bench/gpu/solve_profile.py [--grids 24,708] [--device cuda]
"""

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import warp as wp

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from bench.bench_analysis import simulator  # noqa: E402
from bench.common import RESULTS, machine, median_time  # noqa: E402
from warp_paper.kernels import krylov  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--grids", default="24,708")
    ap.add_argument("--device", default="cuda")
    args = ap.parse_args(argv)
    results = [profile(int(g), args) for g in args.grids.split(",")]
    print(json.dumps(results, indent=1))
    (RESULTS / f"solve_profile_{args.device.split(':')[0]}.json").write_text(json.dumps(results, indent=1))


def profile(grid: int, args) -> dict:
    sim = simulator(grid, "paper", args.device, "warp-amg")
    for _ in range(2):
        sim.step()
    solver, model = sim.solver, sim.model
    pattern = sim._pattern_cache[1]
    x = sim.state.node_position
    mask = (pattern.dof_free >= 0).astype(np.int32)
    fine = solver._fine(x, model.tri_nodes, model.material, sim.config.element, mask)
    ext = solver._prolongation_ext(mask) if len(solver._levels) > 1 else None
    n = mask.shape[0]
    sync = lambda: wp.synchronize_device(args.device)  # noqa: E731
    t = lambda fn: 1e3 * median_time(fn, repeat=15, warmup=2, sync=sync, min_seconds=0.02)  # noqa: E731
    v = wp.array(np.random.default_rng(0).normal(size=n), dtype=wp.float64, device=args.device)
    out = wp.zeros(n, dtype=wp.float64, device=args.device)
    rows = {"fine_apply": t(lambda: solver._apply_fine(fine, v, v, v, 0, out)),
            "fine_diagonal": t(lambda: krylov.fine_diagonal(*fine[:6], 1.0, out)),
            "dot": t(lambda: krylov.dot(v, v, solver._vector("rr", 1)))}
    levels = []
    for k, lv in enumerate(solver._levels if len(solver._levels) > 1 else []):
        entry = {"level": k, "size": int(lv.b.shape[0])}
        mats = {"R": lv.R, "A": lv.A, "P": lv.P if k > 0 else solver._P0_device}
        for name, csr in mats.items():
            if csr is None:
                continue
            rows_n = csr[0].shape[0] - 1
            if name == "R":
                vin, vout = (v if k == 0 else lv.r), solver._levels[k + 1].b
            elif name == "A":
                vin, vout = lv.x, lv.r
            else:
                vin, vout = solver._levels[k + 1].x2, (out[:rows_n] if k == 0 else lv.x)
            entry[f"{name}_nnz_per_row"] = csr[2].shape[0] / max(rows_n, 1)
            for lanes in (False, True):
                entry[f"{name}_{'lanes' if lanes else 'thread'}_ms"] = t(
                    lambda: krylov.csr_apply(*csr, vin, vout, vout, 0, vout, lanes=lanes))
        levels.append(entry)
    r, z = solver._vector("r", n), solver._vector("z", n)
    wp.copy(r, v)
    rows["vcycle"] = t(lambda: solver._vcycle(fine, r, z, ext))
    # one CG iteration, eager and as a replayed CUDA graph (on a copy of the solver's vectors)
    vecs = [wp.clone(solver._vector(k, n)) for k in ("x_cg", "r", "z", "p", "ap")]
    sc = {k: wp.clone(solver._vector(k, 1)) for k in ("rz", "rz_new", "pap", "rr", "bb")}
    it = lambda: solver._iteration(fine, *vecs, sc, ext)  # noqa: E731
    rows["iteration_eager"] = t(it)
    if wp.get_device(args.device).is_cuda:
        with wp.ScopedCapture(device=args.device, force_module_load=False) as cap:
            it()
        rows["iteration_graph"] = t(lambda: wp.capture_launch(cap.graph))
        rows["iteration_graph_x10"] = t(lambda: [wp.capture_launch(cap.graph) for _ in range(10)]) / 10
    rows["sync"] = t(lambda: None)
    # a whole solve, warm (from the last solution) and cold
    rhs = pattern.reduce(sim.control.node_load)
    op = (x, model.tri_nodes, model.material, sim.config.element)
    solves = {}
    for label in ("warm", "cold"):
        times, its = [], []
        for _ in range(3):
            if label == "cold":
                solver._previous = None
            t0 = time.perf_counter()
            solver.solve(pattern, None, rhs, operator=op)
            times.append(1e3 * (time.perf_counter() - t0))
            its.append(solver.stats.last_iterations)
        solves[label] = {"ms": statistics.median(times), "iterations": its}
    per_it = solves["cold"]["ms"] / max(solves["cold"]["iterations"][0], 1)
    return {"machine": machine(args.device), "grid": grid, "dofs": n, "kernels_ms": rows, "levels": levels,
            "solves": solves, "ms_per_iteration_cold": per_it, "level_sizes": solver.stats.level_sizes}


if __name__ == "__main__":
    main()
