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
    """A grid held at its bottom under a random load: (the mesh, its linear system, a function
    assembling the values at given positions)."""
    from warp_paper import grid_mesh
    from warp_paper.fem.assembly import stiffness_values
    from warp_paper.fem.device import resolve_device
    from warp_paper.fem.device_mesh import DeviceMesh
    from warp_paper.fem.pattern import StiffnessPattern
    from warp_paper.model import Material
    from warp_paper.solvers import LinearSystem

    n = grid_side(tris)
    mesh = grid_mesh(1.0, 1.0, n, n)
    fixed = mesh.node_position[:, 1] <= 1e-12
    pattern = StiffnessPattern.build(mesh.tri_nodes, ~fixed)
    dm = DeviceMesh(resolve_device(device))
    mat = Material()
    assemble = lambda pos: stiffness_values(dm, pos, mesh.tri_nodes, mat, "truss", pattern)  # noqa: E731
    load = pattern.expand(np.random.default_rng(0).normal(size=pattern.free_count))
    linear = LinearSystem(pattern, dm, mesh.node_position, mesh.tri_nodes, mat, "truss", load, None,
                          np.ones(mesh.node_count, bool), None)
    return mesh, linear, assemble


def _ready(system):
    """``system`` with its values and right-hand side assembled (kept by it: not timed again)."""
    system.values, system.rhs  # noqa: B018
    return system


def main(argv=None) -> None:
    from dataclasses import replace

    from warp_paper.fem.device import resolve_device
    from warp_paper.solvers import CholmodSolver, ScipySolver, SolverConfig, WarpCGSolver

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--device", default="cpu")
    add_results_option(ap)
    args = ap.parse_args(argv)
    sizes = [10 ** k for k in range(3, 6 if args.quick else 7)]
    rows = []
    for size in sizes:
        mesh, linear, assemble = system(size, args.device)
        device = resolve_device(args.device)
        pos = mesh.node_position
        jitter = 1 + 1e-4 * np.random.default_rng(1).normal(size=pos.shape)
        moved = _ready(replace(linear, node_position=pos * jitter))
        linear, kept = _ready(linear), _ready(replace(linear, version=("k",)))
        reps = 3 if size >= 1e5 else 7
        row = {"triangles": mesh.tri_count, "dofs": linear.pattern.free_count,
               "assemble_ms": 1e3 * median_time(lambda: assemble(pos), repeat=reps)}
        fresh = CholmodSolver(device, SolverConfig(cholmod_refactor_below=0))
        row["cholmod_factor_solve_ms"] = 1e3 * median_time(lambda: CholmodSolver(device).solve(linear), repeat=reps)
        fresh.solve(kept)
        row["cholmod_reuse_ms"] = 1e3 * median_time(lambda: fresh.solve(kept), repeat=reps)

        def stale():
            s = CholmodSolver(device, SolverConfig(cholmod_refactor_below=0))
            s.solve(linear)
            t0 = time.perf_counter()
            s.solve(moved)
            stale.iterations = s.stats.last_iterations
            return time.perf_counter() - t0

        row["cholmod_stale_cg_ms"] = 1e3 * float(np.median([stale() for _ in range(reps)]))
        row["stale_cg_iterations"] = stale.iterations
        if size <= 2e5:  # SuperLU on 1e6 triangles (1e6 DOFs) takes many minutes
            row["scipy_spsolve_ms"] = 1e3 * median_time(lambda: ScipySolver(device).solve(linear), repeat=1, warmup=0)
        if device.is_cuda or size <= 1e4:
            cg = WarpCGSolver(device, SolverConfig(cg_rtol=1e-8))
            tight = SolverConfig(cg_rtol=1e-8)
            row["warp_cg_ms"] = 1e3 * median_time(lambda: WarpCGSolver(device, tight).solve(linear), repeat=3, warmup=1)
            cg.solve(linear)
            row["warp_cg_iterations"] = cg.stats.last_iterations
        rows.append(row)
        print(f"  {mesh.tri_count} triangles done", file=sys.stderr, flush=True)
    table = print_table(rows, [("triangles", "triangles", "d"), ("dofs", "DOFs", "d"),
                               ("assemble_ms", "assemble ms", ".3f"),
                               ("cholmod_factor_solve_ms", "cholmod factor+solve", ".2f"),
                               ("cholmod_reuse_ms", "cholmod reuse", ".3f"),
                               ("cholmod_stale_cg_ms", "stale-factor CG", ".2f"),
                               ("stale_cg_iterations", "CG its", "d"), ("scipy_spsolve_ms", "scipy spsolve", ".1f"),
                               ("warp_cg_ms", "warp CG", ".1f"), ("warp_cg_iterations", "warp CG its", "")])
    write_results(f"solve_{args.device.split(':')[0]}", {"machine": machine(args.device), "rows": rows}, table,
                  results=args.results)


if __name__ == "__main__":
    main()
