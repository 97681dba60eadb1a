"""Which smoothed-aggregation options precondition the paper scene's K best: cold CG iterations to
a relative residual of 1e-9 with PyAMG's own V-cycle, its convergence factor, level sizes,
operator complexity and set-up time, for the options warp-amg can take.

Iteration counts do not depend on the device, so this runs on the host; warp-amg's V-cycle is the
same cycle (damped Jacobi with omega = 4/3 / rho(D^-1 A) on each level, one sweep each side unless
stated), run on the Warp device. Symmetric Gauss-Seidel, PyAMG's default smoother, is listed as a
reference only: it is sequential, so warp-amg does not use it.

    python bench/bench_amg.py [--quick] [--grids 100,317,708]
    python bench/bench_amg.py --precision [--grids 317,708] [--device cpu]
    python bench/bench_amg.py --tears 8 [--grids 100,317]

``--tears N``: which part of warp-amg's hierarchy goes stale as the sheet tears. The paper scene
tears N steps under warp-amg (its hierarchy set up once, before them); then cold CG iterations
(PyAMG's V-cycle with warp-amg's smoothing) on the torn system, preconditioned by: the set-up's
hierarchy with the appended DOFs' interpolated prolongation rows (what warp-amg holds); the same
prolongations with every coarse operator recomputed from the current K (Galerkin); the fine
prolongation also smoothed anew with the current K; the set-up's fine aggregates split where the
crack cut them (connected pieces in the current K's graph), fitted and smoothed anew, with the
coarser levels either set up afresh or the set-up's (with the pieces taking their aggregate's
rows); and a fresh set-up.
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


WARP_AMG = {"strength": ("symmetric", {"theta": 0.1}), **jacobi()}
"""warp-amg's options in PyAMG's terms (its V-cycle smooths the same way)."""

OPTIONS = [
    ("theta 0, 1 sweep (warp-amg before)", {"strength": ("symmetric", {"theta": 0.0}), **jacobi()}),
    ("theta 0, 2 fine sweeps", {"strength": ("symmetric", {"theta": 0.0}), **jacobi(fine=2)}),
    ("theta 0.1, 1 sweep (warp-amg now)", WARP_AMG),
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


def staleness(grid: int, tears: int) -> list:
    """The rows of ``--tears`` (module docstring) at ``grid`` after ``tears`` torn steps."""
    import pyamg
    import scipy.sparse as sp
    from pyamg.aggregation.tentative import fit_candidates
    from pyamg.multilevel import MultilevelSolver
    from pyamg.relaxation.smoothing import change_smoothers
    from pyamg.util.linalg import approximate_spectral_radius
    from scipy.sparse.csgraph import connected_components

    from bench.bench_analysis import tear_every_step
    from warp_paper.solvers.amg import Hierarchy
    from warp_paper.solvers.amg.solver import OMEGA

    setup, follows, build = {}, [], pyamg.smoothed_aggregation_solver
    follow = Hierarchy.follow

    def recorded_build(*args, **kwargs):  # warp-amg's set-up, its levels kept for the study
        ml = build(*args, **{**kwargs, "keep": True})
        setup.update(P=[lv.P.tocsr().copy() for lv in ml.levels[:-1]], A=[lv.A.tocsr().copy() for lv in ml.levels],
                     T=ml.levels[0].T.tocsr().copy(), aggregate=ml.levels[0].AggOp.tocsr().indices.copy())
        return ml

    def recorded_follow(hierarchy, S, n_old):
        follows.append((S.copy(), n_old))
        return follow(hierarchy, S, n_old)

    state = np.random.get_state()  # the study seeds NumPy's global generator (below): restored at the end
    pyamg.smoothed_aggregation_solver, Hierarchy.follow = recorded_build, recorded_follow
    try:
        # one set-up before the tears (the study is of that hierarchy): the count rule kept off
        sim = simulator(grid, "paper", "cpu", "warp-amg", extra=("solver.amg_resetup_after=1000000000",))
        tear_every_step(sim, sim.step())
        torn = 0
        while torn < tears:
            torn += bool(sim.step().events)
    finally:
        pyamg.smoothed_aggregation_solver, Hierarchy.follow = build, follow
    in_step = sim.solver.stats.last_iterations
    set_up_mask = sim.solver.hierarchy.mask
    system = sim.next_system()
    K = system.matrix().copy()
    K.sum_duplicates()
    K = K.tocsr()
    solved = np.flatnonzero(system.pattern.solved)
    B = rigid_body_modes(system.node_position)[solved]

    def full_rows(M):
        """The set-up's reduced rows M (one per solved DOF then) over its 2N DOFs, and the rows of
        the DOFs the rebuilds appended since (their sources' interpolated rows, as Hierarchy.follow
        gives them), for the DOFs solved now."""
        counts = np.zeros(set_up_mask.shape[0], dtype=np.int64)
        counts[np.flatnonzero(set_up_mask)] = np.diff(M.indptr)
        full = sp.csr_matrix((M.data, M.indices, np.concatenate([[0], np.cumsum(counts)])),
                             shape=(set_up_mask.shape[0], M.shape[1]))
        for S, n_old in follows:  # each rebuild's sources are among the rows before it (n_old of them)
            full = sp.vstack([full, S @ full[:n_old]]).tocsr()
        return full[solved]

    def cycle(As, Ps):
        levels = []
        for k, A in enumerate(As):
            lv = MultilevelSolver.Level()
            lv.A = A.tocsr()
            if k < len(Ps):
                lv.P = Ps[k].tocsr()
                lv.R = lv.P.T.tocsr()
            levels.append(lv)
        ml = MultilevelSolver(levels, coarse_solver="pinv")
        np.random.seed(0)  # the Jacobi weights' spectral radii start from random vectors: each variant alike
        change_smoothers(ml, **jacobi())
        return ml

    def fresh(A, B, levels):
        np.random.seed(0)
        return build(A, B=B, max_coarse=300, max_levels=levels, keep=False, **WARP_AMG)

    def galerkin(Ps):
        As = [K]
        for P in Ps:
            As.append((P.T @ As[-1] @ P).tocsr())
        return As

    def smoothed(T):
        Dinv = sp.diags(1.0 / K.diagonal())
        np.random.seed(0)
        return (T - (OMEGA / approximate_spectral_radius(Dinv @ K)) * (Dinv @ (K @ T))).tocsr()

    P0 = full_rows(setup["P"][0])
    coarse_P = setup["P"][1:]
    resmoothed = [smoothed(full_rows(setup["T"]))] + coarse_P
    # The set-up's aggregates (an appended DOF in a source's), split into connected pieces
    aggregate = np.full(set_up_mask.shape[0], -1, dtype=np.int64)
    aggregate[np.flatnonzero(set_up_mask)] = setup["aggregate"]
    for S, n_old in follows:
        aggregate = np.concatenate([aggregate, aggregate[S.indices[S.indptr[:-1]]]])
    aggregate = aggregate[solved]
    K_coo = K.tocoo()
    inside = aggregate[K_coo.row] == aggregate[K_coo.col]
    graph = sp.csr_matrix((np.ones(inside.sum()), (K_coo.row[inside], K_coo.col[inside])), shape=K.shape)
    pieces, piece = connected_components(graph, directed=False)
    T_split, B_coarse = fit_candidates(sp.csr_matrix((np.ones(K.shape[0]), (np.arange(K.shape[0]), piece)),
                                                     shape=(K.shape[0], pieces)), B)
    P_split = smoothed(T_split)
    A1 = (P_split.T @ K @ P_split).tocsr()
    below = fresh(A1, B_coarse, 11)
    parent = np.zeros(pieces, dtype=np.int64)
    parent[piece] = aggregate
    per = setup["P"][0].shape[1] // (int(setup["aggregate"].max()) + 1)  # coarse DOFs per aggregate
    P1_split = setup["P"][1][(per * parent[:, None] + np.arange(per)).ravel()] if len(setup["P"]) > 1 else None
    variants = [
        ("the set-up's, appended rows interpolated (warp-amg)", cycle([K] + setup["A"][1:], [P0] + coarse_P)),
        ("the same P, coarse operators from the current K", cycle(galerkin([P0] + coarse_P), [P0] + coarse_P)),
        ("fine P smoothed anew with the current K, Galerkin", cycle(galerkin(resmoothed), resmoothed)),
        ("cut aggregates split, coarser levels set up afresh",
         cycle([K] + [lv.A for lv in below.levels], [P_split] + [lv.P for lv in below.levels[:-1]])),
    ]
    if P1_split is not None:
        split_P = [P_split, P1_split] + setup["P"][2:]
        variants.append(("cut aggregates split, the set-up's coarser levels", cycle(galerkin(split_P), split_P)))
    variants.append(("a fresh set-up", fresh(K, B, 12)))
    b = np.random.default_rng(0).normal(size=K.shape[0])
    rows = []
    for name, ml in variants:
        residuals: list = []
        ml.solve(b, tol=1e-9, accel="cg", residuals=residuals, maxiter=500)
        rows.append({"grid": grid, "dofs": K.shape[0], "tears": tears, "hierarchy": name,
                     "iterations": len(residuals) - 1, "in_step": in_step,
                     "pieces_added": pieces - int(parent.max()) - 1})
        print(f"  {grid}: {name}: {rows[-1]['iterations']} iterations", file=sys.stderr, flush=True)
    np.random.set_state(state)
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="grid 100 only")
    ap.add_argument("--grids", default="100,317,708")
    ap.add_argument("--device", default="cpu", help="the options table runs on the host whatever this is (iteration "
                    "counts do not depend on the device); --precision runs warp-amg on this device")
    ap.add_argument("--precision", action="store_true",
                    help="instead: warp-amg's V-cycle with its hierarchy in float64 against float32")
    ap.add_argument("--tears", type=int, default=0, metavar="N",
                    help="instead: which part of warp-amg's hierarchy goes stale over N torn steps")
    add_results_option(ap)
    args = ap.parse_args(argv)
    grids = [100] if args.quick else [int(g) for g in args.grids.split(",")]
    if args.tears:
        rows = [r for g in grids for r in staleness(g, args.tears)]
        table = print_table(rows, [("grid", "grid", "d"), ("dofs", "DOFs", "d"), ("tears", "torn steps", "d"),
                                   ("pieces_added", "aggregates cut", "d"), ("hierarchy", "hierarchy", ""),
                                   ("iterations", "CG its", "d"), ("in_step", "warp-amg's last step", "d")])
        write_results("amg_staleness_cpu", {"machine": machine("cpu"), "rtol": 1e-9, "rows": rows}, table,
                      results=args.results)
        return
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
