"""Assembly and solve at 1e3 ... 1e6 triangles for each solver the project offers.

For each size: the stiffness assembly (Warp kernel into COO slots), a fresh factorization and
solve (cholmod), a solve reusing the kept factor for the same matrix, a CG solve preconditioned
by the factor of a slightly different matrix (paper mode's next step), scipy's spsolve, and
Warp's Jacobi-CG (on the CPU only up to 1e4 triangles: its dot product is slow there);
spsolve up to 1e5 triangles.

    python bench/bench_solve.py [--quick] [--device cpu|cuda]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.common import add_results_option, grid_side, machine, median_time, print_table, write_results  # noqa: E402


def system(tris: int, device: str):
    from warp_paper import grid_mesh
    from warp_paper.fracture.analysis import FractureAnalysis
    from warp_paper.fem.pattern import StiffnessPattern
    from warp_paper.model import Material

    n = grid_side(tris)
    mesh = grid_mesh(1.0, 1.0, n, n)
    fixed = mesh.node_position[:, 1] <= 1e-12
    pattern = StiffnessPattern.build(mesh.tri_nodes, ~fixed)
    an = FractureAnalysis(device)
    mat = Material()
    assemble = lambda pos: an.stiffness_values(pos, mesh.tri_nodes, mat, "truss", pattern)  # noqa: E731
    rhs = np.random.default_rng(0).normal(size=pattern.free_count)
    return mesh, pattern, assemble, rhs


def main(argv=None) -> None:
    from warp_paper.solvers import CholmodSolver, ScipySolver, WarpCGSolver

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--device", default="cpu")
    add_results_option(ap)
    args = ap.parse_args(argv)
    sizes = [10 ** k for k in range(3, 6 if args.quick else 7)]
    rows = []
    for size in sizes:
        mesh, pattern, assemble, rhs = system(size, args.device)
        pos = mesh.node_position
        moved = pos * (1 + 1e-4 * np.random.default_rng(1).normal(size=pos.shape))
        values, values_moved = assemble(pos), assemble(moved)
        reps = 3 if size >= 1e5 else 7
        row = {"triangles": mesh.tri_count, "dofs": pattern.free_count,
               "assemble_ms": 1e3 * median_time(lambda: assemble(pos), repeat=reps)}
        fresh = CholmodSolver(refactor_below=0)
        row["cholmod_factor_solve_ms"] = 1e3 * median_time(lambda: CholmodSolver().solve(pattern, values, rhs), repeat=reps)
        fresh.solve(pattern, values, rhs, key="k")
        row["cholmod_reuse_ms"] = 1e3 * median_time(lambda: fresh.solve(pattern, values, rhs, key="k"), repeat=reps)

        def stale():
            s = CholmodSolver(refactor_below=0)
            s.solve(pattern, values, rhs)
            t0 = time.perf_counter()
            s.solve(pattern, values_moved, rhs)
            stale.iterations = s.stats.last_iterations
            return time.perf_counter() - t0

        row["cholmod_stale_cg_ms"] = 1e3 * float(np.median([stale() for _ in range(reps)]))
        row["stale_cg_iterations"] = stale.iterations
        if size <= 2e5:  # SuperLU on 1e6 triangles (1e6 DOFs) takes many minutes
            row["scipy_spsolve_ms"] = 1e3 * median_time(lambda: ScipySolver().solve(pattern, values, rhs), repeat=1, warmup=0)
        if args.device.startswith("cuda") or size <= 1e4:
            cg = WarpCGSolver(device=args.device, rtol=1e-8)
            row["warp_cg_ms"] = 1e3 * median_time(lambda: WarpCGSolver(device=args.device, rtol=1e-8).solve(pattern, values, rhs),
                                                  repeat=3, warmup=1)
            cg.solve(pattern, values, rhs)
            row["warp_cg_iterations"] = cg.stats.last_iterations
        rows.append(row)
        print(f"  {mesh.tri_count} triangles done", file=sys.stderr, flush=True)
    table = print_table(rows, [("triangles", "triangles", "d"), ("dofs", "DOFs", "d"), ("assemble_ms", "assemble ms", ".3f"),
                               ("cholmod_factor_solve_ms", "cholmod factor+solve", ".2f"),
                               ("cholmod_reuse_ms", "cholmod reuse", ".3f"), ("cholmod_stale_cg_ms", "stale-factor CG", ".2f"),
                               ("stale_cg_iterations", "CG its", "d"), ("scipy_spsolve_ms", "scipy spsolve", ".1f"),
                               ("warp_cg_ms", "warp CG", ".1f"), ("warp_cg_iterations", "warp CG its", "")])
    write_results(f"solve_{args.device.split(':')[0]}", {"machine": machine(args.device), "rows": rows}, table,
                  results=args.results)


if __name__ == "__main__":
    main()
