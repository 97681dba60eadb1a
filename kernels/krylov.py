"""Kernels of the device-resident conjugate-gradient solve with an algebraic-multigrid V-cycle.

Vectors are float64 arrays over all 2N DOFs (node-major, x then y). A DOF that is not solved for
(fixed, or on a piece taken out of the solve) has ``dof_mask`` 0 and an identity row, so the full
system is blockdiag(K_ff, I) and the reduced solution is its solved rows.

The fine-level product ``K v`` is matrix-free and gathered: one thread per node walks the node's
triangle corners (the node-to-corner table the analysis keeps through rebuilds) and sums the rows of each element
matrix, recomputed from the positions (no atomics, no assembled matrix to rebuild after a mesh
change). The coarse levels are CSR matrices. Every product kernel has a ``mode``:

    0: out = A v        1: out = b - A v        2: out = v + w * (b - A v)  (a damped Jacobi sweep)
    3: out = b + A v    (prolongation added to a level's iterate, b being that iterate)

The CG scalars (alpha, beta, the residual norm) stay on the device, so an iteration needs no host
synchronisation and can be captured once as a CUDA graph and replayed.
"""


import functools

import warp as wp

from .material import material_struct
from .stiffness import tri_stiffness_func
from .types import linalg

__all__ = ["CHUNK", "fine_apply", "fine_diagonal", "csr_apply", "dense_apply", "scale", "dot", "cg_step",
           "cg_direction", "copy_scalar"]

CHUNK = 1024
"""Items each block of a reduction sums before one atomic add (REDUCE_LANES lanes, coalesced reads)."""
REDUCE_LANES = 256

f64 = wp.float64
vec2d, mat22d = linalg(f64).vec2, linalg(f64).mat22
Params = material_struct(f64)


@wp.func
def _combine(mode: int, av: f64, v: f64, b: f64, w: f64) -> f64:
    out = av
    if mode == 1:
        out = b - av
    elif mode == 2:
        out = v + w * (b - av)
    elif mode == 3:
        out = b + av
    return out


@wp.func
def _row_result(mode: int, av: f64, v: wp.array(dtype=f64), b: wp.array(dtype=f64), w: wp.array(dtype=f64),
                i: int) -> f64:
    # Row i of a CSR product in ``mode``: reads v[i], b[i], w[i] only where the mode uses them
    # (v and the output have different lengths in a restriction or prolongation).
    vi = f64(0.0)
    wi = f64(0.0)
    if mode == 2:
        vi = v[i]
        wi = w[i]
    bi = f64(0.0)
    if mode != 0:
        bi = b[i]
    return _combine(mode, av, vi, bi, wi)


@wp.func
def _masked(v: wp.array(dtype=f64), mask: wp.array(dtype=wp.int32), i: int) -> vec2d:
    return vec2d(v[2 * i] * f64(mask[2 * i]), v[2 * i + 1] * f64(mask[2 * i + 1]))


@functools.lru_cache(maxsize=None)
def _fine_kernels():
    blocks = tri_stiffness_func(f64)

    @wp.func
    def row_block(x: wp.array(dtype=vec2d), tri: wp.array2d(dtype=wp.int32), p: Params, corner: int,
                  v: wp.array(dtype=f64), mask: wp.array(dtype=wp.int32)) -> vec2d:
        # Row block of the corner's node in its element matrix, times the element's masked v.
        t = corner // 3
        k = corner - 3 * t
        i0 = tri[t, 0]
        i1 = tri[t, 1]
        i2 = tri[t, 2]
        k00, k11, k22, k01, k12, k20 = blocks(x[i0], x[i1], x[i2], p)
        v0 = _masked(v, mask, i0)
        v1 = _masked(v, mask, i1)
        v2 = _masked(v, mask, i2)
        out = k00 * v0 + k01 * v1 + wp.transpose(k20) * v2
        if k == 1:
            out = wp.transpose(k01) * v0 + k11 * v1 + k12 * v2
        elif k == 2:
            out = k20 * v0 + wp.transpose(k12) * v1 + k22 * v2
        return out

    @wp.kernel(module="unique")
    def fine_apply_kernel(x: wp.array(dtype=vec2d), tri: wp.array2d(dtype=wp.int32), p: Params,
                          count: wp.array(dtype=wp.int32), corners: wp.array2d(dtype=wp.int32),
                          mask: wp.array(dtype=wp.int32), v: wp.array(dtype=f64), b: wp.array(dtype=f64),
                          w: wp.array(dtype=f64), mode: int, out: wp.array(dtype=f64)):
        i = wp.tid()
        s = vec2d(f64(0.0))
        for c in range(count[i]):
            s = s + row_block(x, tri, p, corners[i, c], v, mask)
        for r in range(2):
            d = 2 * i + r
            av = v[d]  # an unsolved DOF has an identity row
            if mask[d] != 0:
                av = s[r]
            out[d] = _combine(mode, av, v[d], b[d], w[d])

    @wp.kernel(module="unique")
    def fine_diagonal_kernel(x: wp.array(dtype=vec2d), tri: wp.array2d(dtype=wp.int32), p: Params,
                             count: wp.array(dtype=wp.int32), corners: wp.array2d(dtype=wp.int32),
                             mask: wp.array(dtype=wp.int32), weight: f64, out: wp.array(dtype=f64)):
        # out = weight / diag(A): the damped Jacobi scaling of the fine level.
        i = wp.tid()
        s = vec2d(f64(0.0))
        for c in range(count[i]):
            corner = corners[i, c]
            t = corner // 3
            k = corner - 3 * t
            k00, k11, k22, k01, k12, k20 = blocks(x[tri[t, 0]], x[tri[t, 1]], x[tri[t, 2]], p)
            m = k00
            if k == 1:
                m = k11
            elif k == 2:
                m = k22
            s = s + vec2d(m[0, 0], m[1, 1])
        for r in range(2):
            d = 2 * i + r
            diag = f64(1.0)
            if mask[d] != 0:
                diag = s[r]
            out[d] = weight / diag

    return fine_apply_kernel, fine_diagonal_kernel


@wp.kernel
def _csr_apply_kernel(indptr: wp.array(dtype=wp.int32), indices: wp.array(dtype=wp.int32), data: wp.array(dtype=f64),
                      v: wp.array(dtype=f64), b: wp.array(dtype=f64), w: wp.array(dtype=f64), mode: int,
                      out: wp.array(dtype=f64)):
    i = wp.tid()
    av = f64(0.0)
    for k in range(indptr[i], indptr[i + 1]):
        av += data[k] * v[indices[k]]
    out[i] = _row_result(mode, av, v, b, w, i)


@wp.kernel
def _csr_apply_lanes_kernel(indptr: wp.array(dtype=wp.int32), indices: wp.array(dtype=wp.int32),
                            data: wp.array(dtype=f64), v: wp.array(dtype=f64), b: wp.array(dtype=f64),
                            w: wp.array(dtype=f64), mode: int, out: wp.array(dtype=f64)):
    # A block of lanes per row: the lanes read the row's entries side by side (coalesced), and the
    # block sums their partial sums. For long rows (the coarse levels, the restriction).
    i, lane = wp.tid()
    lanes = wp.block_dim()
    s = f64(0.0)
    for k in range(indptr[i] + lane, indptr[i + 1], lanes):
        s += data[k] * v[indices[k]]
    total = wp.tile_sum(wp.tile(s))
    if lane == 0:
        out[i] = _row_result(mode, total[0], v, b, w, i)


@wp.kernel
def _dense_apply_kernel(a: wp.array2d(dtype=f64), v: wp.array(dtype=f64), out: wp.array(dtype=f64)):
    i = wp.tid()
    s = f64(0.0)
    for j in range(a.shape[1]):
        s += a[i, j] * v[j]
    out[i] = s


@wp.kernel
def _scale_kernel(w: wp.array(dtype=f64), b: wp.array(dtype=f64), out: wp.array(dtype=f64)):
    i = wp.tid()
    out[i] = w[i] * b[i]


@wp.kernel
def _dot_kernel(a: wp.array(dtype=f64), b: wp.array(dtype=f64), n: int, out: wp.array(dtype=f64)):
    # Block k sums items [k CHUNK, (k + 1) CHUNK), its lanes side by side (coalesced), then adds the
    # block's total once. On the CPU a block has one lane, which walks the whole chunk.
    k, lane = wp.tid()
    s = f64(0.0)
    for j in range(lane, CHUNK, wp.block_dim()):
        i = k * CHUNK + j
        if i < n:
            s += a[i] * b[i]
    total = wp.tile_sum(wp.tile(s))
    if lane == 0:
        wp.atomic_add(out, 0, total[0])


@wp.func
def _ratio(num: f64, den: f64) -> f64:
    r = f64(0.0)
    if den != f64(0.0):
        r = num / den
    return r


@wp.kernel
def _cg_step_kernel(x: wp.array(dtype=f64), r: wp.array(dtype=f64), p: wp.array(dtype=f64), ap: wp.array(dtype=f64),
                    rz: wp.array(dtype=f64), pap: wp.array(dtype=f64), n: int, rr: wp.array(dtype=f64)):
    # x += alpha p, r -= alpha Ap with alpha = rz / pAp; rr accumulates |r|^2 (blocks as in _dot_kernel).
    k, lane = wp.tid()
    alpha = _ratio(rz[0], pap[0])
    s = f64(0.0)
    for j in range(lane, CHUNK, wp.block_dim()):
        i = k * CHUNK + j
        if i < n:
            x[i] = x[i] + alpha * p[i]
            ri = r[i] - alpha * ap[i]
            r[i] = ri
            s += ri * ri
    total = wp.tile_sum(wp.tile(s))
    if lane == 0:
        wp.atomic_add(rr, 0, total[0])


@wp.kernel
def _cg_direction_kernel(p: wp.array(dtype=f64), z: wp.array(dtype=f64), rz_new: wp.array(dtype=f64),
                         rz_old: wp.array(dtype=f64)):
    i = wp.tid()
    p[i] = z[i] + _ratio(rz_new[0], rz_old[0]) * p[i]


@wp.kernel
def _copy_scalar_kernel(src: wp.array(dtype=f64), dst: wp.array(dtype=f64)):
    dst[0] = src[0]


def fine_apply(x, tri, params, count, corners, mask, v, b, w, mode: int, out) -> None:
    """The fine-level product (module docstring's modes) on (2N,) float64 vectors; x: (N,) vec2d
    positions, tri: (M, 3), count/corners: the node-to-corner table (warp_paper.corners),
    mask: (2N,) int32."""
    wp.launch(_fine_kernels()[0], dim=x.shape[0], inputs=[x, tri, params, count, corners, mask, v, b, w, mode, out],
              device=out.device)


def fine_diagonal(x, tri, params, count, corners, mask, weight: float, out) -> None:
    """out = weight / diag(blockdiag(K_ff, I)) over the 2N DOFs."""
    wp.launch(_fine_kernels()[1], dim=x.shape[0], inputs=[x, tri, params, count, corners, mask, f64(weight), out],
              device=out.device)


LANES_FROM = 16
"""Rows of this many entries on average or more get a block of :data:`LANES` lanes each on a GPU."""
LANES = 32


def csr_apply(indptr, indices, data, v, b, w, mode: int, out, lanes: bool | None = None) -> None:
    """A CSR product (module docstring's modes): one thread per row of ``out``, or (``lanes``, by
    default for long rows on a GPU) a block of lanes per row."""
    rows = out.shape[0]
    if lanes is None:
        lanes = out.device.is_cuda and data.shape[0] >= LANES_FROM * rows
    if lanes:
        wp.launch_tiled(_csr_apply_lanes_kernel, dim=[rows], inputs=[indptr, indices, data, v, b, w, mode, out],
                        block_dim=LANES, device=out.device)
    else:
        wp.launch(_csr_apply_kernel, dim=rows, inputs=[indptr, indices, data, v, b, w, mode, out], device=out.device)


def dense_apply(a, v, out) -> None:
    """out = a v for a small dense (n, n) matrix (the coarsest level's inverse)."""
    wp.launch(_dense_apply_kernel, dim=out.shape[0], inputs=[a, v, out], device=out.device)


def scale(w, b, out) -> None:
    """out = w * b elementwise (a Jacobi sweep from a zero iterate)."""
    wp.launch(_scale_kernel, dim=out.shape[0], inputs=[w, b, out], device=out.device)


def _threads(n: int) -> int:
    return max(1, (n + CHUNK - 1) // CHUNK)


def dot(a, b, out, n: int | None = None) -> None:
    """out[0] = a . b (zeroes out first) over the first n items."""
    n = a.shape[0] if n is None else n
    out.zero_()
    wp.launch_tiled(_dot_kernel, dim=[_threads(n)], inputs=[a, b, n, out], block_dim=REDUCE_LANES, device=out.device)


def cg_step(x, r, p, ap, rz, pap, rr) -> None:
    """x += alpha p, r -= alpha Ap (alpha = rz / pAp, read on the device); rr[0] = |r|^2."""
    n = x.shape[0]
    rr.zero_()
    wp.launch_tiled(_cg_step_kernel, dim=[_threads(n)], inputs=[x, r, p, ap, rz, pap, n, rr], block_dim=REDUCE_LANES,
                    device=x.device)


def cg_direction(p, z, rz_new, rz_old) -> None:
    """p = z + (rz_new / rz_old) p."""
    wp.launch(_cg_direction_kernel, dim=p.shape[0], inputs=[p, z, rz_new, rz_old], device=p.device)


def copy_scalar(src, dst) -> None:
    """dst[0] = src[0] on the device."""
    wp.launch(_copy_scalar_kernel, dim=1, inputs=[src, dst], device=dst.device)
