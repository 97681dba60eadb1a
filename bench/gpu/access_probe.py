"""How a kernel's memory access shape limits it on a GPU: the same bytes moved by wp.copy, by a
thread per mat22 (the analysis kernels' shape: four 8-byte accesses per thread, 32 bytes apart
across a warp), by a thread per scalar, and through a block tile (tile_load / tile_store, which
the block's threads copy side by side); then the tensile/compressive split kernel as it is and
staged through tiles the same way.

An H200 copies faster than an H100, yet ran the per-triangle kernels in the same time
(bench/results/README.md): this tells whether the per-thread access shape is what bounds them.

    python bench/gpu/access_probe.py [--triangles 1e7] [--device cuda] [--block 256]
"""

import argparse
import sys
from pathlib import Path

import numpy as np
import warp as wp

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from bench.common import add_results_option, machine, median_time, write_results  # noqa: E402
from warp_paper.kernels.fracture import split  # noqa: E402
from warp_paper.kernels.types import linalg  # noqa: E402

la = linalg(wp.float64)
mat22d = la.mat22


@wp.kernel
def copy_mat22(a: wp.array(dtype=mat22d), out: wp.array(dtype=mat22d)):
    t = wp.tid()
    out[t] = a[t]


@wp.kernel
def copy_scalar(a: wp.array(dtype=wp.float64), out: wp.array(dtype=wp.float64)):
    k = wp.tid()
    out[k] = a[k]


def tiled_kernels(block: int):
    """Kernels that move a block's rows of an (M, 4) float64 view through a (block, 4) tile."""
    vec4d = wp.types.vector(4, wp.float64)

    @wp.kernel(module="unique")
    def copy_tiled(a: wp.array2d(dtype=wp.float64), out: wp.array2d(dtype=wp.float64)):
        i, _ = wp.tid()
        tile = wp.tile_load(a, shape=(block, 4), offset=(i * block, 0), storage="shared")
        wp.tile_store(out, tile, offset=(i * block, 0))

    @wp.kernel(module="unique")
    def split_tiled(a: wp.array2d(dtype=wp.float64), plus_out: wp.array2d(dtype=wp.float64),
                    minus_out: wp.array2d(dtype=wp.float64)):
        i, _ = wp.tid()
        tile = wp.tile_load(a, shape=(block, 4), offset=(i * block, 0), storage="shared")
        row = wp.untile(wp.tile_transpose(tile))  # this thread's 4 values
        plus, minus = la.split_sym2(mat22d(row[0], row[1], row[2], row[3]))
        p = wp.tile_transpose(wp.tile(vec4d(plus[0, 0], plus[0, 1], plus[1, 0], plus[1, 1])))
        m = wp.tile_transpose(wp.tile(vec4d(minus[0, 0], minus[0, 1], minus[1, 0], minus[1, 1])))
        wp.tile_store(plus_out, p, offset=(i * block, 0))
        wp.tile_store(minus_out, m, offset=(i * block, 0))

    return copy_tiled, split_tiled


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--triangles", type=float, default=1e7)
    ap.add_argument("--device", default="cuda")
    ap.add_argument("--block", type=int, default=256)
    add_results_option(ap)
    args = ap.parse_args(argv)
    device, m = args.device, int(args.triangles)
    block = args.block if device.startswith("cuda") else 1  # a CPU block is one thread wide
    wp.init()
    rng = np.random.default_rng(0)
    host = rng.normal(size=(m, 2, 2))
    host = host + host.transpose(0, 2, 1)  # symmetric, as stresses are
    a = wp.array(host, dtype=mat22d, device=device)
    out, out2 = wp.zeros_like(a), wp.zeros_like(a)

    def flat(arr, shape):
        return wp.array(ptr=arr.ptr, dtype=wp.float64, shape=shape, device=device, copy=False)

    a1, o1 = flat(a, (4 * m,)), flat(out, (4 * m,))
    a2, o2, o22 = flat(a, (m, 4)), flat(out, (m, 4)), flat(out2, (m, 4))
    copy_tiled, split_tiled = tiled_kernels(block)
    blocks = (m + block - 1) // block
    cases = {
        "wp.copy": (lambda: wp.copy(o1, a1), 2 * 32 * m),
        "thread per mat22": (lambda: wp.launch(copy_mat22, dim=m, inputs=[a, out], device=device), 2 * 32 * m),
        "thread per scalar": (lambda: wp.launch(copy_scalar, dim=4 * m, inputs=[a1, o1], device=device), 2 * 32 * m),
        "block tile copy": (lambda: wp.launch_tiled(copy_tiled, dim=[blocks], inputs=[a2, o2], block_dim=block,
                                                    device=device), 2 * 32 * m),
        "split, thread per mat22": (lambda: split.split_tri_stress(a, out, out2), 3 * 32 * m),
        "split, block tiles": (lambda: wp.launch_tiled(split_tiled, dim=[blocks], inputs=[a2, o2, o22],
                                                       block_dim=block, device=device), 3 * 32 * m),
    }
    split.split_tri_stress(a, out, out2)
    want = out.numpy(), out2.numpy()
    rows = []
    for name, (fn, moved) in cases.items():
        out.zero_()
        out2.zero_()
        try:
            fn()
            wp.synchronize_device(device)
        except Exception as e:  # a variant this Warp cannot build is reported, the rest still run
            print(f"{name:26s} failed: {type(e).__name__}: {str(e).splitlines()[-1][:200]}", flush=True)
            rows.append({"case": name, "error": f"{type(e).__name__}: {e}"[:500]})
            continue
        if name.startswith("split"):
            ok = all(np.array_equal(g, w) for g, w in zip((out.numpy(), out2.numpy()), want))
        else:
            ok = np.array_equal(out.numpy(), host)
        t = median_time(fn, repeat=21, warmup=3, sync=lambda: wp.synchronize_device(device), min_seconds=0.1)
        rows.append({"case": name, "median_ms": 1e3 * t, "GB_per_s": moved / t / 1e9, "correct": bool(ok)})
        print(f"{name:26s} {1e3 * t:8.4f} ms {moved / t / 1e9:8.1f} GB/s correct={ok}", flush=True)
    result = {"machine": machine(device), "triangles": m, "block": block, "rows": rows}
    write_results(f"access_probe_{device.split(':')[0]}", result, results=args.results)


if __name__ == "__main__":
    main()
