"""Element stiffness: the paper's truss triangle and the plane-stress CST (docs/method.md section 2).

Each triangle contributes six 2x2 blocks, K_00, K_11, K_22 (diagonal) and K_01, K_12, K_20; the
global K is their sum, so an edge shared by two triangles carries two bars, as in the paper.
``eval_tri_stiffness`` writes them as COO values, 24 per triangle (warp_paper.fem.pattern's layout);
``apply_stiffness`` multiplies K by a vector without forming it (reactions, CG on the GPU).
"""


import functools

import numpy as np
import warp as wp

from .. import parallel
from ..types import TRUSS, linalg
from .material import lame_func, material_struct

__all__ = ["tri_stiffness_func", "eval_tri_stiffness", "apply_stiffness", "BLOCK_PAIRS"]

BLOCK_PAIRS = np.array([[0, 0], [1, 1], [2, 2], [0, 1], [1, 2], [2, 0]], dtype=np.int32)
"""Local node pair (i, j) of each of the six blocks a triangle emits, in emission order."""


@functools.lru_cache(maxsize=None)
def tri_stiffness_func(scalar):
    """``wp.func`` (x0, x1, x2, params) -> (K00, K11, K22, K01, K12, K20) at positions x."""
    la = linalg(scalar)
    vec2, mat22 = la.vec2, la.mat22
    Params = material_struct(scalar)
    lame = lame_func(scalar)

    @wp.func
    def bar(xa: vec2, xb: vec2, p: Params) -> mat22:
        d = xb - xa
        length = wp.length(d)
        n = d / length
        return wp.outer(n, n) * (p.E * p.A / length)

    @wp.func
    def cst_block(gi: vec2, gj: vec2, lam: scalar, mu: scalar, st: scalar) -> mat22:
        # K_ij = s t [lam g_i g_j^T + mu g_j g_i^T + mu (g_i . g_j) I], plane-stress Lame constants.
        eye = wp.identity(n=2, dtype=scalar)
        return (wp.outer(gi, gj) * lam + wp.outer(gj, gi) * mu + eye * (mu * wp.dot(gi, gj))) * st

    @wp.func
    def blocks(x0: vec2, x1: vec2, x2: vec2, p: Params):
        if p.model == TRUSS:
            b0 = bar(x1, x2, p)  # the bar opposite node 0
            b1 = bar(x2, x0, p)
            b2 = bar(x0, x1, p)
            return b1 + b2, b0 + b2, b0 + b1, -b2, -b0, -b1
        g0, g1, g2, area = la.shape_gradients(x0, x1, x2)
        lam, mu = lame(p)
        st = area * p.t
        return (cst_block(g0, g0, lam, mu, st), cst_block(g1, g1, lam, mu, st), cst_block(g2, g2, lam, mu, st),
                cst_block(g0, g1, lam, mu, st), cst_block(g1, g2, lam, mu, st), cst_block(g2, g0, lam, mu, st))

    return blocks


@functools.lru_cache(maxsize=None)
def _kernels(scalar):
    la = linalg(scalar)
    vec2, mat22 = la.vec2, la.mat22
    Params = material_struct(scalar)
    blocks = tri_stiffness_func(scalar)

    @wp.func
    def triangle_blocks(node_position: wp.array(dtype=vec2), tri_nodes: wp.array2d(dtype=wp.int32), params: Params,
                        t: int):
        i0 = tri_nodes[t, 0]
        i1 = tri_nodes[t, 1]
        i2 = tri_nodes[t, 2]
        k00, k11, k22, k01, k12, k20 = blocks(node_position[i0], node_position[i1], node_position[i2], params)
        return i0, i1, i2, k00, k11, k22, k01, k12, k20

    @wp.func
    def masked_block(k: mat22, row0: int, row1: int, col0: int, col1: int, diagonal: int) -> mat22:
        # The block's four entries in layout order (row-major), 0 where a row or column DOF is
        # eliminated (its flag 0) or above the diagonal of a diagonal block (stored once).
        zero = scalar(0.0)
        return mat22(wp.where(row0 != 0 and col0 != 0, k[0, 0], zero),
                     wp.where(row0 != 0 and col1 != 0 and diagonal == 0, k[0, 1], zero),
                     wp.where(row1 != 0 and col0 != 0, k[1, 0], zero),
                     wp.where(row1 != 0 and col1 != 0, k[1, 1], zero))

    @wp.func
    def free_flags(dof_free: wp.array(dtype=wp.int32), i: int):
        # 1 where the node's x / y DOF is solved for, 0 where it is eliminated
        return wp.where(dof_free[2 * i] >= 0, 1, 0), wp.where(dof_free[2 * i + 1] >= 0, 1, 0)

    @wp.func
    def masked_blocks(node_position: wp.array(dtype=vec2), tri_nodes: wp.array2d(dtype=wp.int32), params: Params,
                      dof_free: wp.array(dtype=wp.int32), t: int):
        # Triangle t's six blocks as they are stored: the six DOF flags read once, not per entry.
        i0, i1, i2, k00, k11, k22, k01, k12, k20 = triangle_blocks(node_position, tri_nodes, params, t)
        a0, a1 = free_flags(dof_free, i0)
        b0, b1 = free_flags(dof_free, i1)
        c0, c1 = free_flags(dof_free, i2)
        return (masked_block(k00, a0, a1, a0, a1, 1), masked_block(k11, b0, b1, b0, b1, 1),
                masked_block(k22, c0, c1, c0, c1, 1), masked_block(k01, a0, a1, b0, b1, 0),
                masked_block(k12, b0, b1, c0, c1, 0), masked_block(k20, c0, c1, a0, a1, 0))

    @wp.func
    def emit(vals: wp.array(dtype=scalar), t: int, b: int, k: mat22):
        for r in range(2):
            for c in range(2):
                vals[24 * t + 4 * b + 2 * r + c] = k[r, c]

    @wp.kernel(module="unique")
    def eval_tri_stiffness_kernel(node_position: wp.array(dtype=vec2), tri_nodes: wp.array2d(dtype=wp.int32),
                                  params: Params, dof_free: wp.array(dtype=wp.int32),
                                  values: wp.array(dtype=scalar), first: int):
        # One thread per triangle writing its 24 entries as scalar stores (the launch's triangles
        # start at ``first``: kernels.parallel)
        t = wp.tid() + first
        m00, m11, m22, m01, m12, m20 = masked_blocks(node_position, tri_nodes, params, dof_free, t)
        emit(values, t, 0, m00)
        emit(values, t, 1, m11)
        emit(values, t, 2, m22)
        emit(values, t, 3, m01)
        emit(values, t, 4, m12)
        emit(values, t, 5, m20)

    @wp.kernel(module="unique")
    def apply_stiffness_kernel(node_position: wp.array(dtype=vec2), tri_nodes: wp.array2d(dtype=wp.int32),
                               params: Params, u: wp.array(dtype=vec2), out: wp.array(dtype=vec2), first: int):
        t = wp.tid() + first
        i0, i1, i2, k00, k11, k22, k01, k12, k20 = triangle_blocks(node_position, tri_nodes, params, t)
        u0 = u[i0]
        u1 = u[i1]
        u2 = u[i2]
        wp.atomic_add(out, i0, k00 * u0 + k01 * u1 + wp.transpose(k20) * u2)
        wp.atomic_add(out, i1, wp.transpose(k01) * u0 + k11 * u1 + k12 * u2)
        wp.atomic_add(out, i2, k20 * u0 + wp.transpose(k12) * u1 + k22 * u2)

    @wp.kernel(module="unique")
    def eval_tri_stiffness_blocks_kernel(node_position: wp.array(dtype=vec2), tri_nodes: wp.array2d(dtype=wp.int32),
                                         params: Params, dof_free: wp.array(dtype=wp.int32),
                                         blocks_out: wp.array(dtype=mat22)):
        # One thread per triangle writing its six 2x2 blocks as six whole-matrix stores (the values
        # array seen as mat22: entry 4 b + 2 r + c is element [r, c] of block b).
        t = wp.tid()
        m00, m11, m22, m01, m12, m20 = masked_blocks(node_position, tri_nodes, params, dof_free, t)
        blocks_out[6 * t + 0] = m00
        blocks_out[6 * t + 1] = m11
        blocks_out[6 * t + 2] = m22
        blocks_out[6 * t + 3] = m01
        blocks_out[6 * t + 4] = m12
        blocks_out[6 * t + 5] = m20

    return eval_tri_stiffness_kernel, apply_stiffness_kernel, eval_tri_stiffness_blocks_kernel, masked_blocks


TILE_BLOCK = 128
"""Threads (triangles) per block of the 'tiled' variant on a GPU: its (block, 24) staging tile of
float64 values takes 24 KiB of shared memory."""


@functools.lru_cache(maxsize=None)
def _tiled_kernel(scalar, block: int):
    """The 'tiled' variant for ``block`` triangles per block (the launch's block_dim, which must be
    1 on the CPU, where a tile is one thread wide): each thread computes its triangle's
    24 entries, the block gathers them in a (block, 24) tile and stores it as one contiguous run,
    which the block's threads write side by side (a thread per triangle alone writes 8-byte
    pieces 192 bytes apart across a warp)."""
    la = linalg(scalar)
    vec2 = la.vec2
    Params = material_struct(scalar)
    masked_blocks = _kernels(scalar)[3]
    vec24 = wp.types.vector(24, dtype=scalar)

    @wp.func
    def put(v: vec24, b: int, k: la.mat22) -> vec24:
        out = v
        out[4 * b + 0] = k[0, 0]
        out[4 * b + 1] = k[0, 1]
        out[4 * b + 2] = k[1, 0]
        out[4 * b + 3] = k[1, 1]
        return out

    @wp.kernel(module="unique")
    def eval_tri_stiffness_tiled_kernel(node_position: wp.array(dtype=vec2), tri_nodes: wp.array2d(dtype=wp.int32),
                                        params: Params, dof_free: wp.array(dtype=wp.int32),
                                        values: wp.array2d(dtype=scalar)):
        i, lane = wp.tid()
        t = i * block + lane
        v = vec24()
        if t < tri_nodes.shape[0]:  # the last block's spare threads add zeros the store leaves out
            m00, m11, m22, m01, m12, m20 = masked_blocks(node_position, tri_nodes, params, dof_free, t)
            v = put(put(put(put(put(put(v, 0, m00), 1, m11), 2, m22), 3, m01), 4, m12), 5, m20)
        wp.tile_store(values, wp.tile_transpose(wp.tile(v)), offset=(i * block, 0))

    return eval_tri_stiffness_tiled_kernel


VARIANTS = ("triangle", "block", "tiled")


def eval_tri_stiffness(node_position: wp.array, tri_nodes: wp.array, params, dof_free: wp.array,
                       values: wp.array, variant: str | None = None) -> None:
    """Write each triangle's 24 stiffness entries into ``values`` (24 M,) [N/m].

    node_position: (N,) vec2 configuration K is assembled on [m]. tri_nodes: (M, 3) int32.
    dof_free: (2N,) int32 reduced index of each DOF, -1 when eliminated (its entries are 0).
    variant: how threads write the entries, with the same result: 'triangle' (a thread per
    triangle, 24 scalar stores; the default on the CPU), 'block' (a thread per triangle, six 2x2
    stores) or 'tiled' (a thread per triangle, a block's entries staged in a shared-memory tile
    and stored together; the default on a GPU, where it is the fastest:
    bench/results/kernels_cuda_float64.md).
    """
    variant = variant or ("tiled" if values.device.is_cuda else "triangle")
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {', '.join(VARIANTS)}, got {variant!r}")
    kernels = _kernels(values.dtype)
    m = tri_nodes.shape[0]
    if variant == "tiled":
        block = TILE_BLOCK if values.device.is_cuda else 1  # a CPU block is one thread wide
        table = wp.array(ptr=values.ptr, dtype=values.dtype, shape=(m, 24), device=values.device, copy=False)
        wp.launch_tiled(_tiled_kernel(values.dtype, block), dim=[(m + block - 1) // block],
                        inputs=[node_position, tri_nodes, params, dof_free, table], block_dim=block,
                        device=values.device)
    elif variant == "block":
        mat22 = linalg(values.dtype).mat22
        view = wp.array(ptr=values.ptr, dtype=mat22, shape=(6 * m,), device=values.device, copy=False)
        wp.launch(kernels[2], dim=m, inputs=[node_position, tri_nodes, params, dof_free, view], device=values.device)
    else:  # on the CPU cut into ranges run side by side (kernels.parallel): the same bits
        device = values.device
        parallel.launch(kernels[0], device, parallel.ranges(device, m),
                        lambda k, first, count: [node_position, tri_nodes, params, dof_free, values, first])


def apply_stiffness(node_position: wp.array, tri_nodes: wp.array, params, u: wp.array, out: wp.array,
                    scratch: wp.array | None = None) -> None:
    """Accumulate out += K u over all triangles (u, out: (N,) vec2). Rows of DOFs that are not
    solved for (a detached piece's) receive only their own piece's terms: callers drop them.

    On the CPU from kernels.parallel.SPLIT_FROM triangles the triangles are cut into ranges run on
    host threads at once; the first adds into ``out``, each other one into its own N rows of
    ``scratch`` (a vec2 array of the same device and dtype, at least (ranges - 1) N long, zeroed
    here; made when None), added to ``out`` in range order after (a CPU atomic is no atomic across
    threads). The sums' order, so their bits, depend on the size alone."""
    device, n = out.device, out.shape[0]
    kernel = _kernels(out.dtype._wp_scalar_type_)[1]
    parts = parallel.ranges(device, tri_nodes.shape[0])
    extra = (len(parts) - 1) * n
    if extra and (scratch is None or scratch.shape[0] < extra):
        scratch = wp.empty(extra, dtype=out.dtype, device=device)
    targets = [out] + [scratch[k * n:(k + 1) * n] for k in range(len(parts) - 1)]
    if extra:
        scratch[:extra].zero_()
    parallel.launch(kernel, device, parts, lambda k, first, count: [node_position, tri_nodes, params, u,
                                                                    targets[k], first])
    if extra:
        host = out.numpy()  # on the CPU a view of out
        for part in targets[1:]:
            host += part.numpy()
