"""Nodal tensile / compressive forces (PAPER.md section 5) and their per-node accumulation.

f+_{e,i} = -s t sigma+ grad N_i, with grad N_i from the positions K was assembled on, so the
forces of a triangle sum to zero and, summed over the triangles of a node, balance its load.
Besides f+_i = sum_e f+_{e,i} the kernel accumulates sum_e m(f+_{e,i}) (and the same for f-),
the two sums the separation tensor needs (section 6).

Two ways to sum: ``accumulate_node_forces`` scatters with atomics (one thread per triangle);
``gather_node_forces`` has one thread per node walk its corners in a fixed order (a node-to-corner
table the host keeps up to date through rebuilds), so its sums are bitwise reproducible on a GPU too.
"""


import functools

import warp as wp

from .material import material_struct
from .types import linalg

__all__ = ["accumulate_node_forces", "gather_node_forces", "VARIANTS"]


@functools.lru_cache(maxsize=None)
def _kernel(scalar):
    la = linalg(scalar)
    vec2, mat22 = la.vec2, la.mat22
    Params = material_struct(scalar)

    @wp.func
    def add_corner(i: int, fp: vec2, fm: vec2, node_force_tensile: wp.array(dtype=vec2),
                   node_force_compressive: wp.array(dtype=vec2), node_tensile_outer: wp.array(dtype=mat22),
                   node_compressive_outer: wp.array(dtype=mat22)):
        wp.atomic_add(node_force_tensile, i, fp)
        wp.atomic_add(node_force_compressive, i, fm)
        wp.atomic_add(node_tensile_outer, i, la.outer_over_norm(fp))
        wp.atomic_add(node_compressive_outer, i, la.outer_over_norm(fm))

    @wp.kernel(module="unique")
    def accumulate_node_forces_kernel(node_position: wp.array(dtype=vec2), tri_nodes: wp.array2d(dtype=wp.int32),
                                      params: Params, tri_stress_tensile: wp.array(dtype=mat22),
                                      tri_stress_compressive: wp.array(dtype=mat22),
                                      node_force_tensile: wp.array(dtype=vec2),
                                      node_force_compressive: wp.array(dtype=vec2),
                                      node_tensile_outer: wp.array(dtype=mat22),
                                      node_compressive_outer: wp.array(dtype=mat22)):
        t = wp.tid()
        i0 = tri_nodes[t, 0]
        i1 = tri_nodes[t, 1]
        i2 = tri_nodes[t, 2]
        g0, g1, g2, area = la.shape_gradients(node_position[i0], node_position[i1], node_position[i2])
        st = -area * params.t
        sp = tri_stress_tensile[t] * st
        sm = tri_stress_compressive[t] * st
        add_corner(i0, sp * g0, sm * g0, node_force_tensile, node_force_compressive, node_tensile_outer,
                   node_compressive_outer)
        add_corner(i1, sp * g1, sm * g1, node_force_tensile, node_force_compressive, node_tensile_outer,
                   node_compressive_outer)
        add_corner(i2, sp * g2, sm * g2, node_force_tensile, node_force_compressive, node_tensile_outer,
                   node_compressive_outer)

    @wp.func
    def corner_gradient(x0: vec2, x1: vec2, x2: vec2, k: int):
        g0, g1, g2, area = la.shape_gradients(x0, x1, x2)
        g = g0
        if k == 1:
            g = g1
        elif k == 2:
            g = g2
        return g, area

    @wp.func
    def node_sums(node_position: wp.array(dtype=vec2), tri_nodes: wp.array2d(dtype=wp.int32), params: Params,
                  tri_stress_tensile: wp.array(dtype=mat22), tri_stress_compressive: wp.array(dtype=mat22),
                  node_corner_count: wp.array(dtype=wp.int32), node_corners: wp.array2d(dtype=wp.int32), i: int):
        # node i's f+, f-, m(f+), m(f-) summed over its corners in table order
        fp_sum = vec2(scalar(0.0))
        fm_sum = vec2(scalar(0.0))
        op_sum = mat22(scalar(0.0))
        om_sum = mat22(scalar(0.0))
        for c in range(node_corner_count[i]):
            corner = node_corners[i, c]
            t = corner // 3
            g, area = corner_gradient(node_position[tri_nodes[t, 0]], node_position[tri_nodes[t, 1]],
                                      node_position[tri_nodes[t, 2]], corner - 3 * t)
            st = -area * params.t
            fp = (tri_stress_tensile[t] * st) * g
            fm = (tri_stress_compressive[t] * st) * g
            fp_sum = fp_sum + fp
            fm_sum = fm_sum + fm
            op_sum = op_sum + la.outer_over_norm(fp)
            om_sum = om_sum + la.outer_over_norm(fm)
        return fp_sum, fm_sum, op_sum, om_sum

    @wp.kernel(module="unique")
    def gather_node_forces_kernel(node_position: wp.array(dtype=vec2), tri_nodes: wp.array2d(dtype=wp.int32),
                                  params: Params, tri_stress_tensile: wp.array(dtype=mat22),
                                  tri_stress_compressive: wp.array(dtype=mat22),
                                  node_corner_count: wp.array(dtype=wp.int32),
                                  node_corners: wp.array2d(dtype=wp.int32),
                                  node_force_tensile: wp.array(dtype=vec2),
                                  node_force_compressive: wp.array(dtype=vec2),
                                  node_tensile_outer: wp.array(dtype=mat22),
                                  node_compressive_outer: wp.array(dtype=mat22)):
        i = wp.tid()
        fp, fm, op, om = node_sums(node_position, tri_nodes, params, tri_stress_tensile, tri_stress_compressive,
                                   node_corner_count, node_corners, i)
        node_force_tensile[i] = fp
        node_force_compressive[i] = fm
        node_tensile_outer[i] = op
        node_compressive_outer[i] = om

    return accumulate_node_forces_kernel, gather_node_forces_kernel, node_sums


TILE_BLOCK = 256
"""Nodes per block of the tiled gather on a GPU (its four output tiles of float64: 24 KiB)."""
VARIANTS = ("thread", "tiled")


@functools.lru_cache(maxsize=None)
def _tiled_gather(scalar, block: int):
    """The fixed-order gather for ``block`` nodes per block, its four outputs stored through
    (block, 2) and (block, 4) tiles so that the block's stores are contiguous runs."""
    la = linalg(scalar)
    vec2, mat22 = la.vec2, la.mat22
    Params = material_struct(scalar)
    node_sums = _kernel(scalar)[2]
    vec4 = wp.types.vector(4, dtype=scalar)

    @wp.func
    def entries(m: mat22) -> vec4:
        return vec4(m[0, 0], m[0, 1], m[1, 0], m[1, 1])

    @wp.kernel(module="unique")
    def gather_node_forces_tiled_kernel(node_position: wp.array(dtype=vec2), tri_nodes: wp.array2d(dtype=wp.int32),
                                        params: Params, tri_stress_tensile: wp.array(dtype=mat22),
                                        tri_stress_compressive: wp.array(dtype=mat22),
                                        node_corner_count: wp.array(dtype=wp.int32),
                                        node_corners: wp.array2d(dtype=wp.int32),
                                        node_force_tensile: wp.array2d(dtype=scalar),
                                        node_force_compressive: wp.array2d(dtype=scalar),
                                        node_tensile_outer: wp.array2d(dtype=scalar),
                                        node_compressive_outer: wp.array2d(dtype=scalar)):
        b, lane = wp.tid()
        i = b * block + lane
        fp = vec2()
        fm = vec2()
        op = mat22()
        om = mat22()
        if i < node_force_tensile.shape[0]:  # the last block's spare threads add zeros the store leaves out
            fp, fm, op, om = node_sums(node_position, tri_nodes, params, tri_stress_tensile, tri_stress_compressive,
                                       node_corner_count, node_corners, i)
        start = b * block
        wp.tile_store(node_force_tensile, wp.tile_transpose(wp.tile(fp)), offset=(start, 0))
        wp.tile_store(node_force_compressive, wp.tile_transpose(wp.tile(fm)), offset=(start, 0))
        wp.tile_store(node_tensile_outer, wp.tile_transpose(wp.tile(entries(op))), offset=(start, 0))
        wp.tile_store(node_compressive_outer, wp.tile_transpose(wp.tile(entries(om))), offset=(start, 0))

    return gather_node_forces_tiled_kernel


def accumulate_node_forces(node_position: wp.array, tri_nodes: wp.array, params, tri_stress_tensile: wp.array,
                           tri_stress_compressive: wp.array, node_force_tensile: wp.array,
                           node_force_compressive: wp.array, node_tensile_outer: wp.array,
                           node_compressive_outer: wp.array) -> None:
    """Add every triangle's f+ and f- [N] and m(f+), m(f-) [N] to its nodes' (N,) accumulators.

    The four outputs are accumulated into: zero them first.
    """
    kernel = _kernel(node_force_tensile.dtype._wp_scalar_type_)[0]
    wp.launch(kernel, dim=tri_nodes.shape[0],
              inputs=[node_position, tri_nodes, params, tri_stress_tensile, tri_stress_compressive,
                      node_force_tensile, node_force_compressive, node_tensile_outer, node_compressive_outer],
              device=node_force_tensile.device)


def gather_node_forces(node_position: wp.array, tri_nodes: wp.array, params, tri_stress_tensile: wp.array,
                       tri_stress_compressive: wp.array, node_corner_count: wp.array, node_corners: wp.array,
                       node_force_tensile: wp.array, node_force_compressive: wp.array, node_tensile_outer: wp.array,
                       node_compressive_outer: wp.array, variant: str | None = None) -> None:
    """The same sums as :func:`accumulate_node_forces`, written (not accumulated), in a fixed order.

    node_corner_count: (N,) int32; node_corners: (N, W) int32, row i holding the corner ids 3 t + k
    of node i's triangles, ascending (so that on the CPU the sums equal the atomic ones bit for
    bit), then padding (warp_paper.corners.NodeCorners).
    variant, the same sums either way: 'thread' (a thread per node stores its four sums; the
    default on the CPU) or 'tiled' (a block's sums staged in shared-memory tiles and stored
    together; the default on a GPU).
    """
    device = node_force_tensile.device
    variant = variant or ("tiled" if device.is_cuda else "thread")
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {', '.join(VARIANTS)}, got {variant!r}")
    scalar = node_force_tensile.dtype._wp_scalar_type_
    inputs = [node_position, tri_nodes, params, tri_stress_tensile, tri_stress_compressive, node_corner_count,
              node_corners]
    outputs = (node_force_tensile, node_force_compressive, node_tensile_outer, node_compressive_outer)
    n = node_force_tensile.shape[0]
    if variant == "thread":
        wp.launch(_kernel(scalar)[1], dim=n, inputs=inputs + list(outputs), device=device)
        return
    if not all(a.is_contiguous and a.shape[0] == n for a in outputs):
        raise ValueError("gather_node_forces: the tiled variant writes four contiguous arrays of N items")
    tables = [wp.array(ptr=a.ptr, dtype=scalar, shape=(n, width), device=device, copy=False)
              for a, width in zip(outputs, (2, 2, 4, 4))]
    block = TILE_BLOCK if device.is_cuda else 1  # a CPU block is one thread wide
    wp.launch_tiled(_tiled_gather(scalar, block), dim=[(n + block - 1) // block], inputs=inputs + tables,
                    block_dim=block, device=device)
