"""Tensile / compressive split of the element stress (PAPER.md section 4, O'Brien & Hodgins 1999):
sigma+ = sum_i max(0, v_i) n_i n_i^T, sigma- = sum_i min(0, v_i) n_i n_i^T.
"""


import functools

import warp as wp

from .types import linalg

__all__ = ["split_tri_stress", "VARIANTS"]

VARIANTS = ("thread", "tiled")
TILE_BLOCK = 256
"""Triangles per block of the 'tiled' variant on a GPU (three (256, 4) tiles of float64: 24 KiB)."""


@functools.lru_cache(maxsize=None)
def _kernel(scalar):
    la = linalg(scalar)
    mat22 = la.mat22

    @wp.kernel(module="unique")
    def split_tri_stress_kernel(tri_stress: wp.array(dtype=mat22), tri_stress_tensile: wp.array(dtype=mat22),
                                tri_stress_compressive: wp.array(dtype=mat22)):
        t = wp.tid()
        plus, minus = la.split_sym2(tri_stress[t])
        tri_stress_tensile[t] = plus
        tri_stress_compressive[t] = minus

    return split_tri_stress_kernel


@functools.lru_cache(maxsize=None)
def _tiled_kernel(scalar, block: int):
    """The split of ``block`` triangles per block through (block, 4) tiles of the (M, 4) entry
    table: the block loads and stores its rows side by side, each thread splits its own row."""
    la = linalg(scalar)
    mat22 = la.mat22
    vec4 = wp.types.vector(4, dtype=scalar)

    @wp.func
    def entries(m: mat22) -> vec4:
        return vec4(m[0, 0], m[0, 1], m[1, 0], m[1, 1])

    @wp.kernel(module="unique")
    def split_tri_stress_tiled_kernel(tri_stress: wp.array2d(dtype=scalar), tri_stress_tensile: wp.array2d(dtype=scalar),
                                      tri_stress_compressive: wp.array2d(dtype=scalar)):
        i, _ = wp.tid()
        rows = wp.tile_load(tri_stress, shape=(block, 4), offset=(i * block, 0), storage="shared")
        row = wp.untile(wp.tile_transpose(rows))  # this thread's four entries (0 past the end)
        plus, minus = la.split_sym2(mat22(row[0], row[1], row[2], row[3]))
        wp.tile_store(tri_stress_tensile, wp.tile_transpose(wp.tile(entries(plus))), offset=(i * block, 0))
        wp.tile_store(tri_stress_compressive, wp.tile_transpose(wp.tile(entries(minus))), offset=(i * block, 0))

    return split_tri_stress_tiled_kernel


def split_tri_stress(tri_stress: wp.array, tri_stress_tensile: wp.array, tri_stress_compressive: wp.array,
                     variant: str | None = None) -> None:
    """Split each (M,) mat22 stress [Pa] into its tensile and compressive parts.

    variant, the same result either way: 'thread' (a thread per triangle reading and writing its
    mat22s; the default on the CPU) or 'tiled' (a block's triangles staged through shared-memory
    tiles, so the block's loads and stores are contiguous runs; the default on a GPU: 0.47 against
    0.58 ms at 1e7 triangles on an H100, bench/results/gpu/h100/access_probe_cuda.json)."""
    device = tri_stress.device
    variant = variant or ("tiled" if device.is_cuda else "thread")
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {', '.join(VARIANTS)}, got {variant!r}")
    scalar = tri_stress.dtype._wp_scalar_type_
    m = tri_stress.shape[0]
    if variant == "thread":
        wp.launch(_kernel(scalar), dim=m, inputs=[tri_stress, tri_stress_tensile, tri_stress_compressive],
                  device=device)
        return
    if not all(a.is_contiguous for a in (tri_stress, tri_stress_tensile, tri_stress_compressive)):
        raise ValueError("split_tri_stress: the tiled variant reads and writes contiguous arrays only")
    block = TILE_BLOCK if device.is_cuda else 1  # a CPU block is one thread wide
    tables = [wp.array(ptr=a.ptr, dtype=scalar, shape=(m, 4), device=device, copy=False)
              for a in (tri_stress, tri_stress_tensile, tri_stress_compressive)]
    wp.launch_tiled(_tiled_kernel(scalar, block), dim=[(m + block - 1) // block], inputs=tables, block_dim=block,
                    device=device)
