"""Where the warp-amg solve spends its time at 1e6 triangles on a GPU: each kernel of a CG
iteration and of the V-cycle (per level, thread-per-row against lanes-per-row CSR), the coarsest
level's dense product inside a CUDA graph (a thread per row against blocks of lanes), an eager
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
from bench.common import add_results_option, machine, median_time, write_results  # noqa: E402
from warp_paper.kernels.solvers import krylov  # noqa: E402
from warp_paper.kernels.solvers.krylov import Product  # noqa: E402
from warp_paper.solvers.amg.cg import CGVectors  # noqa: E402
from warp_paper.solvers.amg.hierarchy import Hierarchy  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--grids", default="24,708")
    ap.add_argument("--device", default="cuda")
    add_results_option(ap)
    args = ap.parse_args(argv)
    results = [profile(int(g), args) for g in args.grids.split(",")]
    print(json.dumps(results, indent=1))
    write_results(f"solve_profile_{args.device.split(':')[0]}", results, results=args.results)


LAYOUTS = ("sell", "lanes", "csr")


def hierarchy_products(solver, system, device, t) -> list:
    """Each hierarchy matrix's product (Product.MULTIPLY) in every layout and value precision: the
    solver sets its hierarchy up once more while the host matrices it uploads are recorded."""
    host = []
    upload = Hierarchy.matrix
    Hierarchy.matrix = lambda self, M, layout=None: host.append(M.tocsr()) or upload(self, M, layout)
    try:
        solver.set_up(system)
    finally:
        Hierarchy.matrix = upload
    rows = []
    for i, M in enumerate(host):
        entry = {"matrix": i, "shape": list(M.shape), "nnz": int(M.nnz), "nnz_per_row": M.nnz / max(M.shape[0], 1)}
        vin = wp.array(np.ones(M.shape[1]), dtype=wp.float64, device=device)
        vout = wp.zeros(M.shape[0], dtype=wp.float64, device=device)
        for layout in LAYOUTS:
            for dtype in (np.float64, np.float32):
                dm = krylov.DeviceMatrix(M, device, dtype=dtype, layout=layout)
                ms = t(lambda: dm.apply(vin, vout, vout, Product.MULTIPLY, vout))
                moved = dm.stored * (4 + np.dtype(dtype).itemsize) + 4 * len(dm.ptr) + 8 * (M.shape[1] + M.shape[0])
                entry[f"{layout}_{np.dtype(dtype).name}_ms"] = ms
                entry[f"{layout}_{np.dtype(dtype).name}_GB_per_s"] = moved / (ms * 1e-3) / 1e9
        entry["default_layout"] = krylov.DeviceMatrix(M, device, dtype=np.float32).layout
        rows.append(entry)
        print(json.dumps(entry))
    return rows


LANE_COUNTS = (0, 32, 64, 128)


def coarse_dense_graph(hierarchy, device, t, launches: int = 50) -> dict:
    """The coarsest level's dense product inside a CUDA graph of ``launches`` of them, per launch,
    with a thread per row (lanes 0) and with blocks of 32, 64 and 128 lanes per row
    (krylov.dense_apply): an eager launch's own overhead hides the difference."""
    a = hierarchy.coarse_inverse
    rng = np.random.default_rng(1)
    v = wp.array(rng.normal(size=a.shape[1]), dtype=wp.float64, device=device)
    out = wp.zeros(a.shape[0], dtype=wp.float64, device=device)
    want = a.numpy() @ v.numpy()
    rows = {}
    for lanes in LANE_COUNTS:
        krylov.dense_apply(a, v, out, lanes=lanes)  # loads the kernel outside the capture
        err = float(np.abs(out.numpy() - want).max() / max(np.abs(want).max(), 1e-300))
        with wp.ScopedCapture(device=device, force_module_load=False) as cap:
            for _ in range(launches):
                krylov.dense_apply(a, v, out, lanes=lanes)
        rows[f"coarse_dense_graph_lanes{lanes}"] = t(lambda: wp.capture_launch(cap.graph)) / launches
        rows[f"coarse_dense_lanes{lanes}_rel_err"] = err
    return rows


def profile(grid: int, args) -> dict:
    sim = simulator(grid, "paper", args.device, "warp-amg")
    for _ in range(2):
        sim.step()
    solver, system = sim.solver, sim.next_system()
    mask = system.pattern.solved.astype(np.int32)
    fine = solver.fine_level(system, mask)
    hierarchy = solver.hierarchy
    ext = hierarchy.appended(mask) if len(hierarchy.levels) > 1 else None
    n = mask.shape[0]
    sync = lambda: wp.synchronize_device(args.device)  # noqa: E731
    t = lambda fn: 1e3 * median_time(fn, repeat=15, warmup=2, sync=sync, min_seconds=0.02)  # noqa: E731
    v = wp.array(np.random.default_rng(0).normal(size=n), dtype=wp.float64, device=args.device)
    out = wp.zeros(n, dtype=wp.float64, device=args.device)
    rows = {"fine_apply": t(lambda: fine.apply(v, v, v, Product.MULTIPLY, out)),
            "fine_diagonal": t(lambda: fine.set_weight(1.0)),
            "dot": t(lambda: krylov.dot(v, v, solver.vectors.get("rr", 1)))}
    sweeps = solver.cg.settings.sweeps
    r, z = solver.vectors.get("r", n), solver.vectors.get("z", n)
    wp.copy(r, v)
    rows["vcycle"] = t(lambda: hierarchy.vcycle(fine, r, z, ext, solver.vectors, sweeps))
    # one CG iteration, eager and as a replayed CUDA graph (on a copy of the solver's vectors)
    work = CGVectors.of(solver.vectors, n)
    work = CGVectors(*(wp.clone(a) for a in (work.r, work.z, work.p, work.ap)),
                     {k: wp.clone(a) for k, a in work.s.items()})
    x = wp.clone(solver.vectors.get("x_cg", n))
    it = lambda: solver.cg.iteration(hierarchy, solver.vectors, fine, x, work, ext)  # noqa: E731
    rows["iteration_eager"] = t(it)
    if wp.get_device(args.device).is_cuda:
        with wp.ScopedCapture(device=args.device, force_module_load=False) as cap:
            it()
        rows["iteration_graph"] = t(lambda: wp.capture_launch(cap.graph))
        rows["iteration_graph_x10"] = t(lambda: [wp.capture_launch(cap.graph) for _ in range(10)]) / 10
        rows.update(coarse_dense_graph(hierarchy, args.device, t))
        default, krylov.DENSE_LANES = krylov.DENSE_LANES, 0  # the iteration with a thread per dense row
        try:
            with wp.ScopedCapture(device=args.device, force_module_load=False) as cap0:
                it()
            rows["iteration_graph_dense_lanes0"] = t(lambda: wp.capture_launch(cap0.graph))
        finally:
            krylov.DENSE_LANES = default
    rows["sync"] = t(lambda: None)
    levels = hierarchy_products(solver, system, args.device, t)
    # a whole solve, warm (from the last solution) and cold
    solves = {}
    for label in ("warm", "cold"):
        times, its = [], []
        for _ in range(3):
            if label == "cold":
                solver.warm_start.previous = None
            t0 = time.perf_counter()
            solver.solve(system)
            times.append(1e3 * (time.perf_counter() - t0))
            its.append(solver.stats.last_iterations)
        solves[label] = {"ms": statistics.median(times), "iterations": its}
    per_it = solves["cold"]["ms"] / max(solves["cold"]["iterations"][0], 1)
    return {"machine": machine(args.device), "grid": grid, "dofs": n, "kernels_ms": rows, "levels": levels,
            "solves": solves, "ms_per_iteration_cold": per_it, "level_sizes": solver.stats.level_sizes}


if __name__ == "__main__":
    main()
