"""Kernel microbenchmarks: each Warp kernel at 1e3 ... 1e6 triangles (1e7 with --device cuda).

Reports the median time of a launch, elements per second, and the achieved bandwidth against
the bytes the kernel must move at least (its compulsory reads and writes); compilation and the
first launch are timed separately and never inside the medians.

Beside the separate kernels, the fused analysis (kernels/fracture/fused.py): its passes alone
(fused_*), and a whole analysis as FractureAnalysis.evaluate runs it (analysis_*: the accumulator
zeroing, the inversion check and every launch), separate kernels against fused passes, in the
scatter (atomic) and the gather (fixed-order) variant. An analysis row's bytes are those the whole
analysis must move, the same for its separate and fused rows.

    python bench/bench_kernels.py [--quick] [--device cpu|cuda] [--dtype float64|float32]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.common import add_results_option, grid_side, machine, median_time, print_table, write_results  # noqa: E402


def bytes_moved(kernel: str, tris: int, nodes: int, s: int) -> int:
    """Compulsory bytes of one launch, s = bytes per scalar: every input array read once and
    every output written once (node arrays once per node, not per triangle corner; atomics
    counted as a read and a write of the node accumulators)."""
    v2, m22 = 2 * s, 4 * s
    tri = 12 * tris
    analysis = tri + 2 * v2 * nodes + 3 * m22 * tris + (3 * v2 + m22 + s) * nodes  # read x, u; write all
    scatter, gather = 2 * (2 * v2 + 2 * m22) * nodes, 4 * (3 * tris + nodes)  # accumulators; corner table
    table = {
        "eval_tri_stiffness": tri + v2 * nodes + 4 * 2 * nodes + 24 * s * tris,
        "eval_tri_stiffness_blocks": tri + v2 * nodes + 4 * 2 * nodes + 24 * s * tris,
        "eval_tri_stiffness_tiled": tri + v2 * nodes + 4 * 2 * nodes + 24 * s * tris,
        "eval_tri_stress": tri + 2 * v2 * nodes + m22 * tris,
        "split_tri_stress": 3 * m22 * tris,
        "accumulate_node_forces": tri + v2 * nodes + 2 * m22 * tris + 2 * (2 * v2 + 2 * m22) * nodes,
        "gather_node_forces": tri + v2 * nodes + 2 * m22 * tris + 4 * (3 * tris + nodes) + (2 * v2 + 2 * m22) * nodes,
        "stiffness_product": tri + 8 * 2 * nodes + 4 * (3 * tris + nodes) + 4 * 2 * nodes + 2 * 8 * 2 * nodes,
        "eval_node_separation": (2 * v2 + 2 * m22 + m22 + s + v2) * nodes,
        "score_fracture_nodes": (2 * s + 4 + s) * nodes,
        "fused_tri_analysis": tri + 2 * v2 * nodes + 3 * m22 * tris,
        "fused_tri_analysis_scatter": tri + 2 * v2 * nodes + 3 * m22 * tris + scatter,
        "fused_node_gather_separation": tri + v2 * nodes + 2 * m22 * tris + gather + (3 * v2 + m22 + s) * nodes,
        "analysis_separate_scatter": analysis + scatter,
        "analysis_fused_scatter": analysis + scatter,
        "analysis_separate_gather": analysis + gather,
        "analysis_fused_gather": analysis + gather,
    }
    return table[kernel]


def whole_analysis(a: SimpleNamespace, fused_passes: bool, deterministic: bool):
    """A callable running one FractureAnalysis.evaluate's device work on the arrays ``a``: the
    accumulator zeroing (scatter variant), the inversion check's reset and either the separate
    kernels or the fused passes."""
    from warp_paper.kernels.fem import stress
    from warp_paper.kernels.fracture import forces, fused, separation, split

    def separate():
        stress.eval_tri_stress(a.x, a.tri, a.u, a.params, a.s)
        split.split_tri_stress(a.s, a.sp, a.sm)
        if deterministic:
            forces.gather_node_forces(a.x, a.tri, a.params, a.sp, a.sm, *a.corners, *a.sums)
        else:
            forces.accumulate_node_forces(a.x, a.tri, a.params, a.sp, a.sm, *a.sums)
        stress.first_inverted_triangle(a.x, a.tri, a.u, a.first)
        separation.eval_node_separation(*a.sums, *a.separation)

    def fused_pass():
        if deterministic:
            fused.eval_tri_analysis(a.x, a.tri, a.u, a.params, a.s, a.sp, a.sm, a.first)
            fused.gather_node_separation(a.x, a.tri, a.params, a.sp, a.sm, *a.corners, *a.sums[:2], *a.separation)
        else:
            fused.eval_tri_analysis(a.x, a.tri, a.u, a.params, a.s, a.sp, a.sm, a.first, node_sums=a.sums)
            separation.eval_node_separation(*a.sums, *a.separation)

    def run():
        a.first.fill_(a.s.shape[0])
        if not deterministic:
            for buf in a.sums:
                buf.zero_()
        (fused_pass if fused_passes else separate)()
    return run


def setup(tris: int, device: str, dtype: str):
    import warp as wp

    from warp_paper import grid_mesh
    from warp_paper.fem.device import resolve_device
    from warp_paper.fem.device_mesh import DeviceMesh
    from warp_paper.fem.pattern import StiffnessPattern
    from warp_paper.kernels.fem import stiffness, stress
    from warp_paper.kernels.fem.material import make_material_params
    from warp_paper.kernels.fracture import forces, fused, selection, separation, split
    from warp_paper.kernels.solvers import krylov
    from warp_paper.model import Material

    n = grid_side(tris)
    mesh = grid_mesh(1.0, 1.0, n, n)
    an = DeviceMesh(resolve_device(device), dtype)
    rng = np.random.default_rng(0)
    N, M = mesh.node_count, mesh.tri_count
    x = wp.array(mesh.node_position.astype(dtype), dtype=an.vec2, device=device)
    u = wp.array((rng.normal(size=(N, 2)) * 1e-3).astype(dtype), dtype=an.vec2, device=device)
    tri = wp.array(mesh.tri_nodes, dtype=wp.int32, device=device)
    params = an.params(Material(), "truss")
    fixed = np.zeros(N, bool)
    fixed[:n] = True
    pattern = StiffnessPattern.build(mesh.tri_nodes, ~fixed)
    dof_free = wp.array(pattern.dof_free, dtype=wp.int32, device=device)
    z = lambda dt, count: wp.zeros(count, dtype=dt, device=device)  # noqa: E731
    values, s, sp, sm = z(an.scalar, pattern.nnz), z(an.mat22, M), z(an.mat22, M), z(an.mat22, M)
    fp, fm, op, om = z(an.vec2, N), z(an.vec2, N), z(an.mat22, N), z(an.mat22, N)
    zeta, value, normal = z(an.mat22, N), z(an.scalar, N), z(an.vec2, N)
    tau, score = wp.full(N, 1.0, dtype=an.scalar, device=device), z(an.scalar, N)
    eligible = wp.ones(N, dtype=wp.int32, device=device)
    offset, corner = an.corners(mesh.tri_nodes, N).arrays()
    first = wp.zeros(1, dtype=wp.int32, device=device)
    # the solver's matrix-free K v (float64 whatever the analysis precision)
    x64 = wp.array(mesh.node_position, dtype=krylov.vec2d, device=device)
    p64 = make_material_params(wp.float64, 3e9, 1e-6, 1e-4, 0.3, "truss")
    mask = wp.array((pattern.dof_free >= 0).astype(np.int32), dtype=wp.int32, device=device)
    v64, kv = wp.array(rng.normal(size=2 * N), dtype=wp.float64, device=device), z(wp.float64, 2 * N)
    launches = {
        "eval_tri_stiffness": lambda: stiffness.eval_tri_stiffness(x, tri, params, dof_free, values,
                                                                   variant="triangle"),
        "eval_tri_stiffness_blocks": lambda: stiffness.eval_tri_stiffness(x, tri, params, dof_free, values,
                                                                          variant="block"),
        "eval_tri_stiffness_tiled": lambda: stiffness.eval_tri_stiffness(x, tri, params, dof_free, values,
                                                                         variant="tiled"),
        "eval_tri_stress": lambda: stress.eval_tri_stress(x, tri, u, params, s),
        "split_tri_stress": lambda: split.split_tri_stress(s, sp, sm),
        "accumulate_node_forces": lambda: forces.accumulate_node_forces(x, tri, params, sp, sm, fp, fm, op, om),
        "gather_node_forces": lambda: forces.gather_node_forces(x, tri, params, sp, sm, offset, corner, fp, fm, op, om),
        "stiffness_product": lambda: krylov.fine_apply(x64, tri, p64, offset, corner, mask, v64, v64, v64,
                                                              krylov.Product.MULTIPLY, kv),
        "eval_node_separation": lambda: separation.eval_node_separation(fp, fm, op, om, zeta, value, normal),
        "score_fracture_nodes": lambda: selection.score_fracture_nodes(value, tau, eligible, score),
        "fused_tri_analysis": lambda: fused.eval_tri_analysis(x, tri, u, params, s, sp, sm, first),
        "fused_tri_analysis_scatter": lambda: fused.eval_tri_analysis(x, tri, u, params, s, sp, sm, first,
                                                                      node_sums=(fp, fm, op, om)),
        "fused_node_gather_separation": lambda: fused.gather_node_separation(x, tri, params, sp, sm, offset, corner,
                                                                             fp, fm, zeta, value, normal),
    }

    arrays = SimpleNamespace(x=x, tri=tri, u=u, params=params, s=s, sp=sp, sm=sm, sums=(fp, fm, op, om),
                             corners=(offset, corner), separation=(zeta, value, normal), first=first)
    for variant, deterministic in (("scatter", False), ("gather", True)):
        for kind, fused_passes in (("separate", False), ("fused", True)):
            launches[f"analysis_{kind}_{variant}"] = whole_analysis(arrays, fused_passes, deterministic)
    return launches, N, M, lambda: wp.synchronize_device(device)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--dtype", default="float64", choices=["float32", "float64"])
    ap.add_argument("--sizes", help="comma list of triangle counts")
    add_results_option(ap)
    args = ap.parse_args(argv)
    sizes = [10 ** k for k in range(3, 8 if args.device.startswith("cuda") else 7)]
    if args.quick:
        sizes = sizes[:3]
    if args.sizes:
        sizes = [int(float(v)) for v in args.sizes.split(",")]
    scalar_bytes = 8 if args.dtype == "float64" else 4
    rows, first = [], {}
    for size in sizes:
        launches, N, M, sync = setup(size, args.device, args.dtype)
        for name, fn in launches.items():
            if name not in first:  # compile + first launch, reported apart
                t0 = time.perf_counter()
                fn()
                sync()
                first[name] = time.perf_counter() - t0
            t = median_time(fn, repeat=5 if args.quick else 11, warmup=2, sync=sync, min_seconds=0.05)
            count = M if any(k in name for k in ("tri", "forces", "product", "analysis")) else N
            moved = bytes_moved(name, M, N, scalar_bytes)
            rows.append({"kernel": name, "triangles": M, "nodes": N, "median_ms": 1e3 * t,
                         "elements_per_s": count / t, "GB_per_s": moved / t / 1e9, "bytes": moved})
        print(f"  {M} triangles done", file=sys.stderr, flush=True)
    table = print_table(rows, [("kernel", "kernel", ""), ("triangles", "triangles", "d"),
                               ("median_ms", "median ms", ".4f"),
                               ("elements_per_s", "elements/s", ".3g"), ("GB_per_s", "GB/s", ".2f")])
    print("first launch (compile or cache load + launch), s:", {k: round(v, 3) for k, v in first.items()})
    write_results(f"kernels_{args.device.split(':')[0]}_{args.dtype}", {
        "machine": machine(args.device), "dtype": args.dtype, "rows": rows, "first_launch_s": first}, table,
        results=args.results)


if __name__ == "__main__":
    main()
