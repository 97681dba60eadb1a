"""Kernels of the device-resident conjugate-gradient solve with an algebraic-multigrid V-cycle.

Vectors are float64 arrays over all 2N DOFs (node-major, x then y). A DOF that is not solved for
(fixed, or on a piece taken out of the solve) has ``dof_mask`` 0 and an identity row, so the full
system is blockdiag(K_ff, I) and the reduced solution is its solved rows.

The fine-level product ``K v`` is matrix-free and gathered: one thread per node walks the node's
triangle corners (the node-to-corner table the analysis keeps through rebuilds) and sums the rows of each element
matrix, recomputed from the positions (no atomics, no assembled matrix to rebuild after a mesh
change). The coarse levels are sparse matrices (:class:`DeviceMatrix`: sliced ELL, or CSR with a
block of lanes per row on small levels) whose values may be stored in float32 while vectors and
sums stay float64. Every product kernel has a mode, a :class:`Product`:

    MULTIPLY: out = A v        RESIDUAL: out = b - A v
    SWEEP: out = v + w * (b - A v)  (a damped Jacobi sweep)
    ADD: out = b + A v  (a prolongation added to a level's iterate, b being that iterate)

The CG scalars (alpha, beta, the residual norm) stay on the device, so an iteration needs no host
synchronisation and can be captured once as a CUDA graph and replayed.
"""


import functools
from enum import IntEnum

import numpy as np
import warp as wp

from ..fem.material import material_struct
from ..fem.stiffness import tri_stiffness_func
from ..types import linalg

__all__ = ["Product", "CHUNK", "fine_apply", "fine_diagonal", "csr_apply", "sell_layout", "default_layout",
           "DeviceMatrix",
           "dense_apply", "scale", "dot", "cg_step", "cg_direction", "zero_unmasked", "copy_scalar", "gram3",
           "combine3"]

CHUNK = 1024
"""Items each block of a reduction sums before one atomic add (REDUCE_LANES lanes, coalesced reads)."""
REDUCE_LANES = 256

f64 = wp.float64
vec2d, mat22d = linalg(f64).vec2, linalg(f64).mat22
Params = material_struct(f64)


class Product(IntEnum):
    """What a product kernel writes (module docstring), passed to the kernels as its int."""

    MULTIPLY = 0
    RESIDUAL = 1
    SWEEP = 2
    ADD = 3


_MULTIPLY = wp.constant(int(Product.MULTIPLY))
_RESIDUAL = wp.constant(int(Product.RESIDUAL))
_SWEEP = wp.constant(int(Product.SWEEP))
_ADD = wp.constant(int(Product.ADD))


@wp.func
def _combine(mode: int, av: f64, v: f64, b: f64, w: f64) -> f64:
    out = av
    if mode == _RESIDUAL:
        out = b - av
    elif mode == _SWEEP:
        out = v + w * (b - av)
    elif mode == _ADD:
        out = b + av
    return out


@wp.func
def _row_result(mode: int, av: f64, v: wp.array(dtype=f64), b: wp.array(dtype=f64), w: wp.array(dtype=f64),
                i: int) -> f64:
    # Row i of a CSR product in ``mode``: reads v[i], b[i], w[i] only where the mode uses them
    # (v and the output have different lengths in a restriction or prolongation).
    vi = f64(0.0)
    wi = f64(0.0)
    if mode == _SWEEP:
        vi = v[i]
        wi = w[i]
    bi = f64(0.0)
    if mode != _MULTIPLY:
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


@functools.lru_cache(maxsize=None)
def _matrix_kernels(scalar):
    """The three sparse-product kernels for matrix values stored as ``scalar`` (float64, or
    float32 for the V-cycle's coarse levels): products accumulate in float64 either way."""

    @wp.kernel(module="unique")
    def csr_apply_kernel(indptr: wp.array(dtype=wp.int32), indices: wp.array(dtype=wp.int32),
                         data: wp.array(dtype=scalar), v: wp.array(dtype=f64), b: wp.array(dtype=f64),
                         w: wp.array(dtype=f64), mode: int, out: wp.array(dtype=f64)):
        i = wp.tid()
        av = f64(0.0)
        for k in range(indptr[i], indptr[i + 1]):
            av += f64(data[k]) * v[indices[k]]
        out[i] = _row_result(mode, av, v, b, w, i)

    @wp.kernel(module="unique")
    def csr_apply_lanes_kernel(indptr: wp.array(dtype=wp.int32), indices: wp.array(dtype=wp.int32),
                               data: wp.array(dtype=scalar), v: wp.array(dtype=f64), b: wp.array(dtype=f64),
                               w: wp.array(dtype=f64), mode: int, out: wp.array(dtype=f64)):
        # A block of lanes per row: the lanes read the row's entries side by side (coalesced), and
        # the block sums their partial sums. For long rows on small levels.
        i, lane = wp.tid()
        lanes = wp.block_dim()
        s = f64(0.0)
        for k in range(indptr[i] + lane, indptr[i + 1], lanes):
            s += f64(data[k]) * v[indices[k]]
        total = wp.tile_sum(wp.tile(s))
        if lane == 0:
            out[i] = _row_result(mode, total[0], v, b, w, i)

    @wp.kernel(module="unique")
    def sell_apply_kernel(slice_start: wp.array(dtype=wp.int32), indices: wp.array(dtype=wp.int32),
                          data: wp.array(dtype=scalar), v: wp.array(dtype=f64), b: wp.array(dtype=f64),
                          w: wp.array(dtype=f64), mode: int, out: wp.array(dtype=f64)):
        # Sliced ELL (sell_layout): a thread per row; the SLICE threads of a slice read entry k of
        # their rows side by side, so every load of the warp is one contiguous run.
        i = wp.tid()
        s = i // SLICE
        av = f64(0.0)
        for k in range(slice_start[s] + i - s * SLICE, slice_start[s + 1], SLICE):
            av += f64(data[k]) * v[indices[k]]
        out[i] = _row_result(mode, av, v, b, w, i)

    @wp.kernel(module="unique")
    def rows_add_kernel(row: wp.array(dtype=wp.int32), indptr: wp.array(dtype=wp.int32),
                        indices: wp.array(dtype=wp.int32), data: wp.array(dtype=scalar), v: wp.array(dtype=f64),
                        out: wp.array(dtype=f64)):
        # Compressed rows: thread i adds stored row i's product into row row[i] of out (rows unique).
        i = wp.tid()
        s = f64(0.0)
        for k in range(indptr[i], indptr[i + 1]):
            s += f64(data[k]) * v[indices[k]]
        r = row[i]
        out[r] = out[r] + s

    return csr_apply_kernel, csr_apply_lanes_kernel, sell_apply_kernel, rows_add_kernel


@wp.kernel
def _dense_apply_kernel(a: wp.array2d(dtype=f64), v: wp.array(dtype=f64), out: wp.array(dtype=f64)):
    i = wp.tid()
    s = f64(0.0)
    for j in range(a.shape[1]):
        s += a[i, j] * v[j]
    out[i] = s


@wp.kernel
def _dense_apply_lanes_kernel(a: wp.array2d(dtype=f64), v: wp.array(dtype=f64), out: wp.array(dtype=f64)):
    # A block of lanes per row: the lanes read the row side by side (coalesced) and the block sums
    # their partial sums, so a few hundred rows still give the GPU thousands of threads.
    i, lane = wp.tid()
    lanes = wp.block_dim()
    s = f64(0.0)
    for j in range(lane, a.shape[1], lanes):
        s += a[i, j] * v[j]
    total = wp.tile_sum(wp.tile(s))
    if lane == 0:
        out[i] = total[0]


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
def _zero_unmasked_kernel(v: wp.array(dtype=f64), mask: wp.array(dtype=wp.int32)):
    i = wp.tid()
    if mask[i] == 0:
        v[i] = f64(0.0)


@wp.kernel
def _copy_scalar_kernel(src: wp.array(dtype=f64), dst: wp.array(dtype=f64)):
    dst[0] = src[0]


@wp.kernel
def _gram3_kernel(v0: wp.array(dtype=f64), v1: wp.array(dtype=f64), v2: wp.array(dtype=f64),
                  k0: wp.array(dtype=f64), k1: wp.array(dtype=f64), k2: wp.array(dtype=f64),
                  b: wp.array(dtype=f64), n: int, out: wp.array(dtype=f64)):
    # out = (v0.k0, v0.k1, v0.k2, v1.k1, v1.k2, v2.k2, v0.b, v1.b, v2.b), blocks as in _dot_kernel.
    k, lane = wp.tid()
    s00 = f64(0.0)
    s01 = f64(0.0)
    s02 = f64(0.0)
    s11 = f64(0.0)
    s12 = f64(0.0)
    s22 = f64(0.0)
    s0b = f64(0.0)
    s1b = f64(0.0)
    s2b = f64(0.0)
    for j in range(lane, CHUNK, wp.block_dim()):
        i = k * CHUNK + j
        if i < n:
            a0 = v0[i]
            a1 = v1[i]
            a2 = v2[i]
            s00 += a0 * k0[i]
            s01 += a0 * k1[i]
            s02 += a0 * k2[i]
            s11 += a1 * k1[i]
            s12 += a1 * k2[i]
            s22 += a2 * k2[i]
            s0b += a0 * b[i]
            s1b += a1 * b[i]
            s2b += a2 * b[i]
    t00 = wp.tile_sum(wp.tile(s00))
    t01 = wp.tile_sum(wp.tile(s01))
    t02 = wp.tile_sum(wp.tile(s02))
    t11 = wp.tile_sum(wp.tile(s11))
    t12 = wp.tile_sum(wp.tile(s12))
    t22 = wp.tile_sum(wp.tile(s22))
    t0b = wp.tile_sum(wp.tile(s0b))
    t1b = wp.tile_sum(wp.tile(s1b))
    t2b = wp.tile_sum(wp.tile(s2b))
    if lane == 0:
        wp.atomic_add(out, 0, t00[0])
        wp.atomic_add(out, 1, t01[0])
        wp.atomic_add(out, 2, t02[0])
        wp.atomic_add(out, 3, t11[0])
        wp.atomic_add(out, 4, t12[0])
        wp.atomic_add(out, 5, t22[0])
        wp.atomic_add(out, 6, t0b[0])
        wp.atomic_add(out, 7, t1b[0])
        wp.atomic_add(out, 8, t2b[0])


@wp.kernel
def _combine3_kernel(c0: f64, v0: wp.array(dtype=f64), c1: f64, v1: wp.array(dtype=f64), c2: f64,
                     v2: wp.array(dtype=f64), out: wp.array(dtype=f64)):
    i = wp.tid()
    out[i] = c0 * v0[i] + c1 * v1[i] + c2 * v2[i]


def fine_apply(x, tri, params, count, corners, mask, v, b, w, mode: Product, out) -> None:
    """The fine-level product (a :class:`Product`) on (2N,) float64 vectors; x: (N,) vec2d
    positions, tri: (M, 3), count/corners: the node-to-corner table (warp_paper.mesh.corners),
    mask: (2N,) int32."""
    wp.launch(_fine_kernels()[0], dim=x.shape[0],
              inputs=[x, tri, params, count, corners, mask, v, b, w, int(mode), out], device=out.device)


def fine_diagonal(x, tri, params, count, corners, mask, weight: float, out) -> None:
    """out = weight / diag(blockdiag(K_ff, I)) over the 2N DOFs."""
    wp.launch(_fine_kernels()[1], dim=x.shape[0], inputs=[x, tri, params, count, corners, mask, f64(weight), out],
              device=out.device)


LANES_FROM = 32
"""Rows of this many entries on average or more may get a block of :data:`LANES` lanes each on a
GPU (:func:`default_layout`): below it sliced ELL is the faster layout, above it lanes
(bench/gpu/solve_profile.py times every hierarchy matrix in each layout)."""
LANES = 32
SLICE = 32
"""Rows per slice of the sliced-ELL layout: one warp, each thread a row."""
LANES_BELOW_ROWS = 65536
"""DeviceMatrix on a GPU: a matrix with fewer rows than this and long rows (LANES_FROM) takes
the CSR lanes kernel, whose short loops suit a level too small to fill the GPU with a thread per
row; larger ones take sliced ELL."""


def csr_apply(indptr, indices, data, v, b, w, mode: Product, out, lanes: bool = False) -> None:
    """A CSR product (a :class:`Product`): one thread per row of ``out``, or with ``lanes`` a
    block of :data:`LANES` lanes per row. ``data``: float64 or float32."""
    rows = out.shape[0]
    kernels = _matrix_kernels(data.dtype)
    if lanes:
        wp.launch_tiled(kernels[1], dim=[rows], inputs=[indptr, indices, data, v, b, w, int(mode), out],
                        block_dim=LANES, device=out.device)
    else:
        wp.launch(kernels[0], dim=rows, inputs=[indptr, indices, data, v, b, w, int(mode), out], device=out.device)


def sell_layout(indptr: np.ndarray, indices: np.ndarray, data: np.ndarray, dtype=np.float64):
    """CSR -> sliced ELL with SLICE rows a slice: (slice_start (S + 1,), indices, data).

    Slice s holds rows [s SLICE, (s + 1) SLICE), each padded to the slice's longest row, column-
    major: entry k of row r sits at slice_start[s] + k SLICE + r mod SLICE. Padding entries have
    the value 0 and column 0.
    """
    n = len(indptr) - 1
    length = np.diff(indptr).astype(np.int64)
    slices = -(-n // SLICE)
    padded = np.zeros(slices * SLICE, dtype=np.int64)
    padded[:n] = length
    width = padded.reshape(slices, SLICE).max(axis=1, initial=0)
    start = np.zeros(slices + 1, dtype=np.int64)
    np.cumsum(width * SLICE, out=start[1:])
    if start[-1] >= 2**31:
        raise ValueError(f"sell_layout: {start[-1]} padded entries do not fit 32-bit offsets")
    # dest = start[row // SLICE] + k SLICE + row % SLICE for entry k of each row, in 32 bits and in
    # place: every term is below start[-1] < 2**31, and at 1e6 triangles the largest level's
    # temporaries are then 4 arrays of its entries in int32 instead of about 10 in int64 (0.5 GB)
    start32 = start.astype(np.int32)
    row = np.repeat(np.arange(n, dtype=np.int32), length)
    dest = np.arange(row.shape[0], dtype=np.int32)
    dest -= np.asarray(indptr, dtype=np.int32)[row]
    dest *= SLICE
    dest += row % SLICE
    np.floor_divide(row, SLICE, out=row)
    dest += start32[row]
    del row
    out_indices = np.zeros(start[-1], dtype=np.int32)
    out_indices[dest] = indices
    out_data = np.zeros(start[-1], dtype=dtype)
    out_data[dest] = data
    return start32, out_indices, out_data


def default_layout(rows: int, nnz: int, gpu: bool) -> str:
    """DeviceMatrix's layout when none is named: on a GPU, CSR with lanes for a matrix of fewer
    than LANES_BELOW_ROWS rows averaging LANES_FROM entries or more (too few rows to fill the GPU
    with a thread each, rows long enough to share among lanes); sliced ELL otherwise."""
    return "lanes" if gpu and nnz >= LANES_FROM * rows and rows < LANES_BELOW_ROWS else "sell"


LAYOUTS = ("sell", "lanes", "csr", "rows")


class DeviceMatrix:
    """A sparse matrix on the device for the V-cycle: sliced ELL (a thread per row, coalesced),
    or on a GPU CSR with a block of lanes per row for a small level of long rows
    (LANES_BELOW_ROWS). ``dtype``: the stored values, float64 or float32 (products accumulate in
    float64). ``apply`` takes a :class:`Product`.

    Layout 'rows' keeps only the nonempty rows (CSR plus their row numbers) of a matrix whose rows
    are mostly empty, as the restriction of the DOFs a rebuild appended is: its set-up and its
    product cost the entries, not the rows. It only adds into its output: Product.ADD with out = b.
    """

    def __init__(self, M, device, dtype=np.float64, layout: str | None = None):
        M = M.tocsr()
        M.sort_indices()
        shape, rows = M.shape, M.shape[0]
        if layout is None:
            layout = default_layout(rows, M.nnz, wp.get_device(device).is_cuda)
        if layout not in LAYOUTS:
            raise ValueError(f"DeviceMatrix layout must be one of {', '.join(LAYOUTS)}, got {layout!r}")
        nonempty = None
        if layout == "rows":
            nonempty = np.flatnonzero(np.diff(M.indptr))
            M = M[nonempty]
        if layout == "sell":
            ptr, indices, data = sell_layout(M.indptr, M.indices, M.data, dtype)
        else:
            ptr, indices, data = M.indptr, M.indices, M.data
        self._store(shape, M.nnz, layout, nonempty, ptr, indices, data, device, dtype)

    def _store(self, shape: tuple, nnz: int, layout: str, nonempty, ptr, indices, data, device, dtype) -> None:
        """Hold the arrays of ``layout`` on ``device`` (``nonempty``: the stored rows' numbers, for
        'rows'), the values as ``dtype``."""
        device = wp.get_device(device)
        self.shape, self.nnz, self.layout = shape, int(nnz), layout
        # (no host copy where an array has its stored type already: the set-up's peak memory)
        self.rows = None if nonempty is None else wp.array(nonempty.astype(np.int32), dtype=wp.int32, device=device)
        self.ptr = wp.array(ptr.astype(np.int32, copy=False), dtype=wp.int32, device=device)
        self.indices = wp.array(indices.astype(np.int32, copy=False), dtype=wp.int32, device=device)
        wdtype = wp.float32 if np.dtype(dtype) == np.float32 else wp.float64
        self.data = wp.array(data.astype(dtype, copy=False), dtype=wdtype, device=device)
        self.stored = int(data.shape[0])  # entries held, padding included

    @classmethod
    def transpose_rows(cls, M, device, dtype=np.float64) -> "DeviceMatrix":
        """M' (M scipy sparse) in layout 'rows', made from M's entries alone: the same arrays as
        ``DeviceMatrix(M.T, layout='rows')`` without its passes over every row of M' (the
        restriction of a rebuild's appended DOFs has a row per coarse DOF, few of them nonempty,
        and is made again at each tear)."""
        M = M.tocoo()
        order = np.lexsort((M.row, M.col))  # M' row by row, each row's columns ascending
        col, row, data = M.col[order], M.row[order], M.data[order]
        nonempty, start = np.unique(col, return_index=True)
        self = cls.__new__(cls)
        self._store((M.shape[1], M.shape[0]), M.nnz, "rows", nonempty, np.append(start, col.shape[0]), row, data,
                    device, dtype)
        return self

    def apply(self, v, b, w, mode: Product, out) -> None:
        rows = out.shape[0]
        if rows != self.shape[0] or v.shape[0] < self.shape[1]:
            raise ValueError(f"DeviceMatrix {self.shape}: output of {rows} rows, input of {v.shape[0]} items")
        if rows == 0:
            return
        if self.layout == "rows":
            if mode != Product.ADD or out.ptr != b.ptr:
                raise ValueError("DeviceMatrix layout 'rows' only adds into its output (Product.ADD, out = b)")
            if self.rows.shape[0]:
                wp.launch(_matrix_kernels(self.data.dtype)[3], dim=self.rows.shape[0],
                          inputs=[self.rows, self.ptr, self.indices, self.data, v, out], device=out.device)
        elif self.layout == "sell":
            wp.launch(_matrix_kernels(self.data.dtype)[2], dim=rows,
                      inputs=[self.ptr, self.indices, self.data, v, b, w, int(mode), out], device=out.device)
        else:
            csr_apply(self.ptr, self.indices, self.data, v, b, w, mode, out, lanes=self.layout == "lanes")


DENSE_LANES = 64
"""Lanes per row of :func:`dense_apply` on a GPU (0: a thread per row, as on the CPU). A thread per
row left the GPU nearly idle on a coarsest level of a few hundred rows, each thread's loop over its
row bound by the loads' latency (bench/gpu/solve_profile.py times both inside a CUDA graph)."""


def dense_apply(a, v, out, lanes: int | None = None) -> None:
    """out = a v for a small dense (n, n) matrix (the coarsest level's inverse): a block of
    ``lanes`` lanes per row, or with ``lanes`` 0 a thread per row. By default DENSE_LANES on a GPU,
    a thread per row on the CPU (whose kernels run serially)."""
    if lanes is None:
        lanes = DENSE_LANES if out.device.is_cuda else 0
    if lanes:
        wp.launch_tiled(_dense_apply_lanes_kernel, dim=[out.shape[0]], inputs=[a, v, out], block_dim=lanes,
                        device=out.device)
    else:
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


def zero_unmasked(v, mask) -> None:
    """v[i] = 0 where mask[i] == 0 (the DOFs not solved for), in place."""
    wp.launch(_zero_unmasked_kernel, dim=v.shape[0], inputs=[v, mask], device=v.device)


def copy_scalar(src, dst) -> None:
    """dst[0] = src[0] on the device."""
    wp.launch(_copy_scalar_kernel, dim=1, inputs=[src, dst], device=dst.device)


def gram3(v, kv, b, out) -> None:
    """The projection's dot products in one pass, for three vectors ``v`` and their products
    ``kv`` with K: out (9,) = (v0.kv0, v0.kv1, v0.kv2, v1.kv1, v1.kv2, v2.kv2, v0.b, v1.b, v2.b)
    (zeroed first). Fewer vectors: repeat one, and read the sums that differ."""
    n = b.shape[0]
    out.zero_()
    wp.launch_tiled(_gram3_kernel, dim=[_threads(n)], inputs=[*v, *kv, b, n, out], block_dim=REDUCE_LANES,
                    device=out.device)


def combine3(c, v, out) -> None:
    """out = c0 v0 + c1 v1 + c2 v2 (c from the host)."""
    wp.launch(_combine3_kernel, dim=out.shape[0], inputs=[f64(c[0]), v[0], f64(c[1]), v[1], f64(c[2]), v[2], out],
              device=out.device)
