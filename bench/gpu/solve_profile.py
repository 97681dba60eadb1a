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
from bench.common import add_results_option, machine, median_time, write_results  # noqa: E402
from warp_paper.kernels.solvers import krylov  # noqa: E402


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


def hierarchy_products(solver, sim, pattern, device, t) -> list:
    """Each hierarchy matrix's product (mode 0) in every layout and value precision: the solver
    sets its hierarchy up once more while its host matrices are recorded."""
    host = []
    keep = solver._matrix
    solver._matrix = lambda M, layout=None: host.append(M.tocsr()) or keep(M, layout)
    solver._stale = True
    solver.solve(pattern, sim.analysis.stiffness_values(sim.state.node_position, sim.model.tri_nodes,
                                                        sim.model.material, sim.config.element, pattern),
                 pattern.reduce(sim.control.node_load),
                 operator=(sim.state.node_position, sim.model.tri_nodes, sim.model.material, sim.config.element))
    del solver._matrix
    rows = []
    for i, M in enumerate(host):
        entry = {"matrix": i, "shape": list(M.shape), "nnz": int(M.nnz), "nnz_per_row": M.nnz / max(M.shape[0], 1)}
        vin = wp.array(np.ones(M.shape[1]), dtype=wp.float64, device=device)
        vout = wp.zeros(M.shape[0], dtype=wp.float64, device=device)
        for layout in LAYOUTS:
            for dtype in (np.float64, np.float32):
                dm = krylov.DeviceMatrix(M, device, dtype=dtype, layout=layout)
                ms = t(lambda: dm.apply(vin, vout, vout, 0, vout))
                moved = dm.stored * (4 + np.dtype(dtype).itemsize) + 4 * len(dm.ptr) + 8 * (M.shape[1] + M.shape[0])
                entry[f"{layout}_{np.dtype(dtype).name}_ms"] = ms
                entry[f"{layout}_{np.dtype(dtype).name}_GB_per_s"] = moved / (ms * 1e-3) / 1e9
        entry["default_layout"] = krylov.DeviceMatrix(M, device, dtype=np.float32).layout
        rows.append(entry)
        print(json.dumps(entry))
    return rows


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
    levels = hierarchy_products(solver, sim, pattern, args.device, t)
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
