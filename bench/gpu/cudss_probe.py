"""cuDSS's phases on the step's stiffness matrix (issue: speed, the GPU direct solver): for each
grid, the seconds of the analysis (reordering and symbolic factorisation), the factorisation, a
refactorisation on the kept analysis and a solve, the solve's relative residual, and the factor's
diagonal beside K's (what the singular-system test reads), for the cudss solver's choices.

Usage: python bench/gpu/cudss_probe.py --grids 100,317,708 [--results DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))


def probe(grid: int, repeats: int = 5) -> dict:
    from bench.bench_analysis import simulator
    from warp_paper.solvers.cudss import CudssFactor
    from warp_paper.solvers.lower_matrix import LowerMatrix

    sim = simulator(grid, "paper", "cuda", "warp-amg")
    system = sim.next_system()
    n = system.pattern.free_count
    lower = LowerMatrix(system.pattern).csc(system.values)
    full = system.summed_matrix()  # K_ff whole, for the residuals
    t0 = time.perf_counter()
    factor = CudssFactor(sim.device, lower, n)
    first = time.perf_counter() - t0
    phases = dict(factor.seconds)
    refactor, solve = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        factor.refactor(lower)
        refactor.append(time.perf_counter() - t0)
    rhs = system.rhs
    for _ in range(repeats):
        t0 = time.perf_counter()
        x = factor.solve(rhs)
        solve.append(time.perf_counter() - t0)
    residual = float(np.linalg.norm(full @ x - rhs) / np.linalg.norm(rhs))
    diagonal = factor.diagonal()
    row = {"grid": grid, "dofs": n, "lower_nnz": int(lower.nnz), "first_s": first, "phases_s": phases,
           "refactor_s": float(np.median(refactor)), "refactor_phase_s": factor.seconds.get("refactorization"),
           "solve_s": float(np.median(solve)), "solve_phase_s": factor.seconds.get("solve"), "residual": residual,
           "diag_min": float(np.abs(diagonal).min()), "diag_max": float(np.abs(diagonal).max()),
           "k_diag_max": float(lower.diagonal().max())}
    # The analysis given the first one's order (no reordering of its own).
    perm = factor.permutation()
    again = CudssFactor(sim.device, lower, n, permutation=perm)
    x2 = again.solve(rhs)
    row.update(user_perm_phases_s=dict(again.seconds), user_perm_residual=float(
        np.linalg.norm(full @ x2 - rhs) / np.linalg.norm(rhs)), perm_is_permutation=bool(
        np.array_equal(np.sort(perm), np.arange(factor.size))))
    again.free()
    factor.free()
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grids", default="100,317,708")
    ap.add_argument("--results", default=None)
    args = ap.parse_args()
    rows = []
    for grid in (int(g) for g in args.grids.split(",")):
        row = probe(grid)
        rows.append(row)
        print(json.dumps(row), flush=True)
    if args.results:
        os.makedirs(args.results, exist_ok=True)
        with open(os.path.join(args.results, "cudss_probe_cuda.json"), "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
