"""Which smoothed-aggregation options precondition the paper scene's K best: cold CG iterations to
a relative residual of 1e-9 with PyAMG's own V-cycle, its convergence factor, level sizes,
operator complexity and set-up time, for the options warp-amg can take.

Iteration counts do not depend on the device, so this runs on the host; warp-amg's V-cycle is the
same cycle (damped Jacobi with omega = 4/3 / rho(D^-1 A) on each level, one sweep each side unless
stated), run on the Warp device. Symmetric Gauss-Seidel, PyAMG's default smoother, is listed as a
reference only: it is sequential, so warp-amg does not use it.

    python bench/bench_amg.py [--quick] [--grids 100,317,708]
    python bench/bench_amg.py --precision [--grids 317,708] [--device cpu]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from bench.bench_analysis import simulator  # noqa: E402
from bench.common import add_results_option, machine, print_table, write_results  # noqa: E402
from warp_paper.solvers.amg import rigid_body_modes  # noqa: E402


def jacobi(fine: int = 1, coarse: int = 1) -> dict:
    """PyAMG smoother lists: ``fine`` sweeps on the finest level, ``coarse`` on the others."""
    def sweeps(k):
        return ("jacobi", {"omega": 4.0 / 3.0, "iterations": k, "withrho": True})
    return {"presmoother": [sweeps(fine), sweeps(coarse)], "postsmoother": [sweeps(fine), sweeps(coarse)]}


OPTIONS = [
    ("theta 0, 1 sweep (warp-amg before)", {"strength": ("symmetric", {"theta": 0.0}), **jacobi()}),
    ("theta 0, 2 fine sweeps", {"strength": ("symmetric", {"theta": 0.0}), **jacobi(fine=2)}),
    ("theta 0.1, 1 sweep (warp-amg now)", {"strength": ("symmetric", {"theta": 0.1}), **jacobi()}),
    ("theta 0.1, 2 coarse sweeps", {"strength": ("symmetric", {"theta": 0.1}), **jacobi(coarse=2)}),
    ("theta 0.1, 2 sweeps everywhere", {"strength": ("symmetric", {"theta": 0.1}), **jacobi(2, 2)}),
    ("theta 0, Gauss-Seidel (reference)", {"strength": ("symmetric", {"theta": 0.0})}),
]


def system(grid: int):
    """The reduced K of the paper scene after one step, with its rigid-body modes."""
    sim = simulator(grid, "paper", "cpu", "cholmod")
    sim.step()
    system = sim.next_system()
    K = system.matrix().copy()  # a copy: the pattern keeps its CSR
    K.sum_duplicates()
    return K, rigid_body_modes(system.node_position)[system.pattern.dof_free >= 0]


def measure(grid: int, name: str, options: dict, K, B) -> dict:
    import pyamg

    t0 = time.perf_counter()
    ml = pyamg.smoothed_aggregation_solver(K, B=B, max_coarse=300, max_levels=12, keep=False, **options)
    setup = time.perf_counter() - t0
    b = np.random.default_rng(0).normal(size=K.shape[0])
    residuals: list = []
    ml.solve(b, tol=1e-9, accel="cg", residuals=residuals, maxiter=300)
    its = len(residuals) - 1
    return {"grid": grid, "dofs": K.shape[0], "options": name, "iterations": its,
            "factor": (residuals[-1] / residuals[0]) ** (1.0 / max(its, 1)),
            "levels": " ".join(str(lv.A.shape[0]) for lv in ml.levels),
            "operator_complexity": ml.operator_complexity(), "setup_s": setup}


def warp_amg_precision(grid: int, device: str) -> list:
    """warp-amg's own V-cycle, its hierarchy's values in float64 and in float32: cold CG
    iterations to 1e-9 on the paper scene after one step, and the stored bytes of its matrices."""
    import warp as wp

    from warp_paper.solvers import SolverConfig, WarpAMGSolver

    sim = simulator(grid, "paper", device, "cholmod")
    sim.step()
    system = sim.next_system()
    pattern = system.pattern
    system.values  # noqa: B018  (assembled once, outside the timings)
    rows, solutions = [], {}
    for precision in ("float64", "float32"):
        solver = WarpAMGSolver(sim.device, SolverConfig(amg_precision=precision))
        t0 = time.perf_counter()
        solutions[precision] = solver.solve(system).node_displacement
        wp.synchronize_device(sim.device)
        hierarchy = solver.hierarchy
        mats = [m for lv in hierarchy.levels for m in (lv.A, lv.P, lv.R) if m is not None] + [hierarchy.P0_device]
        stored = sum(m.data.shape[0] * (4 if precision == "float32" else 8) + 4 * m.indices.shape[0] for m in mats)
        rows.append({"grid": grid, "dofs": pattern.free_count, "precision": precision,
                     "iterations": solver.stats.last_iterations, "residual": solver.stats.last_residual,
                     "hierarchy_MB": stored / 1e6, "solve_s": time.perf_counter() - t0})
    ref = solutions["float64"]
    rows[1]["rel_diff_to_float64"] = float(np.abs(solutions["float32"] - ref).max() / np.abs(ref).max())
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="grid 100 only")
    ap.add_argument("--grids", default="100,317,708")
    ap.add_argument("--device", default="cpu", help="the options table runs on the host whatever this is (iteration "
                    "counts do not depend on the device); --precision runs warp-amg on this device")
    ap.add_argument("--precision", action="store_true",
                    help="instead: warp-amg's V-cycle with its hierarchy in float64 against float32")
    add_results_option(ap)
    args = ap.parse_args(argv)
    grids = [100] if args.quick else [int(g) for g in args.grids.split(",")]
    if args.precision:
        device = "cpu" if args.device == "cpu" else args.device
        rows = [r for g in grids for r in warp_amg_precision(g, device)]
        table = print_table(rows, [("grid", "grid", "d"), ("dofs", "DOFs", "d"), ("precision", "hierarchy", ""),
                                   ("iterations", "CG its", "d"), ("residual", "rel. residual", ".2e"),
                                   ("rel_diff_to_float64", "max diff to float64", ".1e"),
                                   ("hierarchy_MB", "hierarchy MB", ".1f"), ("solve_s", "solve s", ".1f")])
        write_results(f"amg_precision_{device.split(':')[0]}", {"machine": machine(device), "rtol": 1e-9,
                                                                "rows": rows}, table, results=args.results)
        return
    rows = []
    for grid in grids:
        K, B = system(grid)
        for name, options in OPTIONS:
            rows.append(measure(grid, name, options, K, B))
            print(f"  {grid}: {name}: {rows[-1]['iterations']} iterations", file=sys.stderr, flush=True)
    table = print_table(rows, [("grid", "grid", "d"), ("dofs", "DOFs", "d"), ("options", "options", ""),
                               ("iterations", "CG its", "d"), ("factor", "factor", ".3f"),
                               ("levels", "level sizes", ""), ("operator_complexity", "op. complexity", ".2f"),
                               ("setup_s", "set-up s", ".1f")])
    write_results("amg_options_cpu", {"machine": machine("cpu"), "rtol": 1e-9, "rows": rows}, table,
                  results=args.results)


if __name__ == "__main__":
    main()
