"""Gradient noise and the torn-edge mask, as an OpenCL kernel and a NumPy reference (docs/method.md section 8).

Both implementations compute the same functions from the same seed-derived permutation table:

- ``perlin``: 2D Perlin gradient noise, scaled to [-1, 1];
- ``white``: one uniform value in [-1, 1) per lattice cell;
- ``turbulence``: n_t(x) = sum_{i<n} |perlin(2^i x)| / 2^i (docs/method.md section 8, the paper's eq. 9).

A field is ``amplitude * kind(frequency * x)`` with x in world units [m], frequency [1/m].
``eval_torn_mask`` (a method of both backends) evaluates the torn-edge coverage of whole texel
columns on top of these (see :class:`TornMaskSpec`); :mod:`warp_paper.texture.atlas` lays the columns
out in an atlas.

The OpenCL program is built once per (context, precision) and cached. :func:`noise_backend`
returns the OpenCL backend when a platform and device exist, else (after one warning) the NumPy
reference, so callers never fail for want of OpenCL.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from warp_paper.errors import OpenCLUnavailable

__all__ = [
    "NOISE_KINDS", "TURBULENCE_MEAN", "SHAPE_BOUNDS", "NoiseSpec", "TornMaskSpec",
    "permutation_table", "octave_weight", "eval_noise_numpy", "eval_torn_mask_numpy",
    "NumpyNoise", "OpenCLNoise", "noise_backend", "forget_backends", "PROGRAMS",
]

NOISE_KINDS = ("perlin", "white", "turbulence")
_KIND_CODE = {k: i for i, k in enumerate(NOISE_KINDS)}

# Eight unit gradients at multiples of 45 degrees; unit length keeps the noise isotropic.
_R = 0.70710678118654752
_GRAD_X = np.array([1.0, _R, 0.0, -_R, -1.0, -_R, 0.0, _R])
_GRAD_Y = np.array([0.0, _R, 1.0, _R, 0.0, -_R, -1.0, -_R])
# 2D gradient noise with unit gradients is bounded by sqrt(2)/2; scale it to [-1, 1].
_PERLIN_SCALE = 1.4142135623730951
# E|perlin| over the plane is close to 1/4 for every seed (bench/results/README.md); the torn
# profile subtracts it so a turbulence edge straddles the drawn edge (see TornMaskSpec).
TURBULENCE_MEAN = 0.25
# Noise-space row offset of the fibre field from the profile's, so the two are uncorrelated.
_FIBRE_ROW_SHIFT = 101.5
# Bounds of the centred turbulence shape 2 (n_t / octave_weight - TURBULENCE_MEAN): n_t / weight
# lies in [0, max |perlin|] = [0, 1].
SHAPE_BOUNDS = {"perlin": (-1.0, 1.0), "white": (-1.0, 1.0),
                "turbulence": (-2.0 * TURBULENCE_MEAN, 2.0 * (1.0 - TURBULENCE_MEAN))}


def permutation_table(seed: int) -> np.ndarray:
    """(512,) int32: a permutation of 0..255 from ``seed``, repeated twice (Perlin's table).

    A Fisher-Yates shuffle driven by SplitMix64 in Python integers, so the table depends on the
    seed alone (not on the NumPy version) and both implementations read the same one.
    """
    _check_seed(seed)
    return _permutation_table(int(seed)).copy()


def _check_seed(seed) -> None:
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool):
        raise ValueError(f"noise seed must be an integer, got {seed!r}")


@lru_cache(maxsize=64)
def _permutation_table(seed: int) -> np.ndarray:
    mask64 = (1 << 64) - 1
    state = seed & mask64
    table = list(range(256))
    for i in range(255, 0, -1):
        state = (state + 0x9E3779B97F4A7C15) & mask64
        z = state
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & mask64
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & mask64
        j = (z ^ (z >> 31)) % (i + 1)
        table[i], table[j] = table[j], table[i]
    out = np.array(table + table, dtype=np.int32)
    out.setflags(write=False)
    return out


def octave_weight(octaves: int) -> float:
    """sum_{i<n} 2^-i, the largest factor by which turbulence exceeds max |perlin|."""
    return 2.0 - 2.0 ** (1 - octaves)


@dataclass(frozen=True)
class NoiseSpec:
    """One noise field value(x) = amplitude * kind(frequency * x) (docs/method.md section 8).

    kind: one of :data:`NOISE_KINDS`. frequency: lattice cells per metre [1/m], a number or an
    (fx, fy) pair for an anisotropic field. amplitude: scale of the values (any unit, [m] for a
    torn profile). octaves: n of the turbulence (ignored by perlin and white). seed: integer that
    fixes the permutation table.
    """

    kind: str = "turbulence"
    frequency: object = 1.0
    amplitude: float = 1.0
    octaves: int = 1
    seed: int = 0

    def __post_init__(self):
        if self.kind not in NOISE_KINDS:
            raise ValueError(f"noise kind must be one of {NOISE_KINDS}, got {self.kind!r}")
        f = np.broadcast_to(np.asarray(self.frequency, dtype=np.float64), (2,))
        if not (np.isfinite(f).all() and (f > 0).all()):
            raise ValueError(f"noise frequency must be positive and finite, got {self.frequency!r}")
        object.__setattr__(self, "frequency", (float(f[0]), float(f[1])))
        if not np.isfinite(self.amplitude):
            raise ValueError(f"noise amplitude must be finite, got {self.amplitude!r}")
        if not (isinstance(self.octaves, (int, np.integer)) and 1 <= self.octaves <= 24):
            raise ValueError(f"noise octaves must be an integer in [1, 24], got {self.octaves!r}")
        _check_seed(self.seed)


@dataclass(frozen=True)
class TornMaskSpec:
    """Parameters of one torn-mask launch (docs/method.md section 8; the layout is :mod:`warp_paper.texture.atlas`'s).

    A texel column sits at material arc length s on one crack, whose noise row is r. Its rows
    j = 0..rows-1 sit at offsets o_j = (2 j + 1 - rows) * texel / 2 [m] across the crack edge,
    positive out of the paper of side +; w = -o is the depth into side +'s paper. The torn
    boundary there is w = b(s) + c(s, w) with

        b(s)    = profile.amplitude * shape(profile.kind at (f s, r))
        c(s, w) = fibre.amplitude * shape(turbulence at (fx s, fy w + r + shift))
        shape   = the noise itself for perlin and white, 2 (n_t / octave_weight - TURBULENCE_MEAN)
                  for turbulence (zero-mean, so the torn edge straddles the drawn one)

    Side + keeps paper where w lies beyond the boundary, through a smoothstep fringe ``fringe``
    wide [m]; side - keeps exactly the complement, so the two halves fit.
    """

    profile: NoiseSpec
    fibre: NoiseSpec
    rows: int
    texel: float
    fringe: float

    def __post_init__(self):
        if self.profile.seed != self.fibre.seed:
            raise ValueError(f"profile and fibre must share a seed, got {self.profile.seed} and {self.fibre.seed}")
        if self.fibre.kind != "turbulence":
            raise ValueError(f"the fibre field is turbulence, got {self.fibre.kind!r}")
        if not (isinstance(self.rows, (int, np.integer)) and self.rows >= 2):
            raise ValueError(f"torn mask rows must be an integer >= 2, got {self.rows!r}")
        for name in ("texel", "fringe"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"torn mask {name} must be positive, got {v!r}")


# ---------------------------------------------------------------------------------------------
# NumPy reference. Coordinates are scaled in ``coord_dtype`` (the kernel's precision) and the rest
# is evaluated in float64, so a float32 kernel and this reference see bit-identical lattice points.


def _lattice(p: np.ndarray):
    """Integer cell (masked to 0..255) and fractional position of (..., 2) lattice points."""
    cell = np.floor(p)
    return cell.astype(np.int64) & 255, p - cell


def perlin_numpy(p: np.ndarray, perm: np.ndarray) -> np.ndarray:
    """Perlin gradient noise at (..., 2) lattice points -> (...) float64 in [-1, 1]."""
    cell, frac = _lattice(p)
    xi, yi = cell[..., 0], cell[..., 1]
    x, y = frac[..., 0], frac[..., 1]
    a, b = perm[xi], perm[xi + 1]

    def grad(h, dx, dy):
        h = h & 7
        return _GRAD_X[h] * dx + _GRAD_Y[h] * dy

    n00 = grad(perm[a + yi], x, y)
    n10 = grad(perm[b + yi], x - 1.0, y)
    n01 = grad(perm[a + yi + 1], x, y - 1.0)
    n11 = grad(perm[b + yi + 1], x - 1.0, y - 1.0)
    u, v = _fade(x), _fade(y)
    lo = n00 + u * (n10 - n00)
    hi = n01 + u * (n11 - n01)
    return _PERLIN_SCALE * (lo + v * (hi - lo))


def _fade(t):
    """Perlin's quintic 6t^5 - 15t^4 + 10t^3: C2 across cell borders."""
    return t * t * t * (t * (t * 6.0 - 15.0) + 10.0)


def white_numpy(p: np.ndarray, perm: np.ndarray) -> np.ndarray:
    """White noise: one value in [-1, 1) per lattice cell, 2^16 levels from two hashes."""
    cell = _lattice(p)[0]
    xi, yi = cell[..., 0], cell[..., 1]
    hi = perm[perm[xi] + yi]
    lo = perm[perm[yi] + xi]
    return (hi * 256 + lo) * (2.0 / 65536.0) - 1.0


def turbulence_numpy(p: np.ndarray, perm: np.ndarray, octaves: int) -> np.ndarray:
    """n_t(p) = sum_{i<n} |perlin(2^i p)| / 2^i (docs/method.md section 8) at (..., 2) lattice points."""
    out = np.zeros(p.shape[:-1])
    for i in range(octaves):
        # Scaling by 2^i is exact in any binary precision, so it need not mirror the kernel's.
        out += np.abs(perlin_numpy(p * 2.0 ** i, perm)) * 2.0 ** -i
    return out


def _noise_numpy(p, perm, kind: str, octaves: int):
    if kind == "perlin":
        return perlin_numpy(p, perm)
    if kind == "white":
        return white_numpy(p, perm)
    return turbulence_numpy(p, perm, octaves)


def eval_noise_numpy(point: np.ndarray, spec: NoiseSpec, coord_dtype=np.float64) -> np.ndarray:
    """amplitude * kind(frequency * point): (P, 2) points [m] -> (P,) float64.

    coord_dtype: precision in which ``frequency * point`` is rounded (float32 mirrors a float32
    kernel); everything after is float64.
    """
    point = _as_points(point)
    f = np.asarray(spec.frequency, dtype=coord_dtype)
    p = (point.astype(coord_dtype) * f).astype(np.float64)
    return spec.amplitude * _noise_numpy(p, _permutation_table(int(spec.seed)), spec.kind, spec.octaves)


def _shape(value, spec: NoiseSpec):
    """Zero-mean torn-profile shape of a noise value (see TornMaskSpec)."""
    if spec.kind == "turbulence":
        return 2.0 * (value / octave_weight(spec.octaves) - TURBULENCE_MEAN)
    return value


def eval_torn_mask_numpy(column_s: np.ndarray, column_row: np.ndarray, spec: TornMaskSpec,
                         coord_dtype=np.float64) -> np.ndarray:
    """Torn-edge coverage of texel columns (TornMaskSpec): -> (2, rows, C) float64 in [0, 1].

    column_s: (C,) material arc length [m]. column_row: (C,) noise row of the column's crack.
    Out [0, j] is side +'s coverage at offset o_j; [1, j] is side -'s at its own offset o_j,
    i.e. the complement of side + at the same material point (its row rows - 1 - j).
    """
    cd = np.dtype(coord_dtype).type
    s = np.asarray(column_s).astype(cd)[:, None]
    r = np.asarray(column_row).astype(cd)[:, None]
    perm = _permutation_table(int(spec.profile.seed))
    pf, ff = (np.asarray(x.frequency, dtype=cd) for x in (spec.profile, spec.fibre))
    prof = np.stack([s[:, 0] * pf[0], r[:, 0]], axis=-1).astype(np.float64)
    b = spec.profile.amplitude * _shape(_noise_numpy(prof, perm, spec.profile.kind, spec.profile.octaves), spec.profile)
    j = np.arange(spec.rows)
    o = (2 * j + 1 - spec.rows).astype(cd) * cd(0.5 * spec.texel)
    w = np.broadcast_to(-o[None, :], (s.shape[0], spec.rows))
    d = w.astype(np.float64) - b[:, None]
    # Where the fibre's bounds cannot move a texel off 0 or 1 its noise is not evaluated.
    lo, hi = (spec.fibre.amplitude * v for v in SHAPE_BOUNDS["turbulence"])
    keep = (d - lo > -0.5 * spec.fringe).astype(np.float64)
    ci, ri = np.nonzero((d - hi < 0.5 * spec.fringe) & (d - lo > -0.5 * spec.fringe))
    fib_pt = np.stack([s[ci, 0] * ff[0], w[ci, ri] * ff[1] + r[ci, 0] + cd(_FIBRE_ROW_SHIFT)], axis=-1)
    c = spec.fibre.amplitude * _shape(turbulence_numpy(fib_pt.astype(np.float64), perm, spec.fibre.octaves), spec.fibre)
    x = np.clip((d[ci, ri] - c) / spec.fringe + 0.5, 0.0, 1.0)
    keep[ci, ri] = x * x * (3.0 - 2.0 * x)
    return np.stack([keep.T, 1.0 - keep.T[::-1]])


def _as_points(point) -> np.ndarray:
    point = np.asarray(point)
    if point.ndim != 2 or point.shape[1] != 2:
        raise ValueError(f"noise points must have shape (P, 2), got {point.shape}")
    if not np.isfinite(point).all():
        raise ValueError("noise points contain a non-finite coordinate")
    return point


class NumpyNoise:
    """The NumPy reference behind the same interface as :class:`OpenCLNoise`.

    dtype: the precision coordinates are rounded to before the float64 evaluation; float32 (the
    default) gives the OpenCL float32 kernel's values to 1e-5, so textures look the same with or
    without OpenCL.
    """

    name = "numpy"

    def __init__(self, dtype=np.float32):
        self.dtype = np.dtype(dtype)
        if self.dtype not in (np.float32, np.float64):
            raise ValueError(f"NumPy noise dtype must be float32 or float64, got {self.dtype}")

    def eval_noise(self, point: np.ndarray, spec: NoiseSpec) -> np.ndarray:
        """(P, 2) points [m] -> (P,) float64 noise values."""
        return eval_noise_numpy(point, spec, self.dtype)

    def eval_torn_mask(self, column_s: np.ndarray, column_row: np.ndarray, spec: TornMaskSpec) -> np.ndarray:
        """(C,) columns -> (2, rows, C) float32 coverage (see :func:`eval_torn_mask_numpy`)."""
        return eval_torn_mask_numpy(column_s, column_row, spec, self.dtype).astype(np.float32)


# ---------------------------------------------------------------------------------------------
# OpenCL. ``real`` is float or double, chosen per build; FP_CONTRACT OFF keeps a*b+c from fusing,
# so the float kernel rounds its lattice coordinates exactly as the NumPy reference does.

_CL_SOURCE = r"""
#pragma OPENCL FP_CONTRACT OFF
#if REAL_IS_DOUBLE
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
typedef double real;
typedef double2 real2;
#else
typedef float real;
typedef float2 real2;
#endif

#define R_ ((real)0.70710678118654752)
__constant real GRAD_X[8] = {(real)1, R_, (real)0, -R_, (real)-1, -R_, (real)0, R_};
__constant real GRAD_Y[8] = {(real)0, R_, (real)1, R_, (real)0, -R_, (real)-1, -R_};

inline real fade(real t) { return t * t * t * (t * (t * (real)6 - (real)15) + (real)10); }

inline real grad(int h, real dx, real dy) { h &= 7; return GRAD_X[h] * dx + GRAD_Y[h] * dy; }

/* Perlin gradient noise in [-1, 1] (kernels/texture/noise.py perlin_numpy). */
real perlin(real2 p, __constant const int *perm)
{
    real2 cell = floor(p);
    real x = p.x - cell.x, y = p.y - cell.y;
    int xi = ((int)cell.x) & 255, yi = ((int)cell.y) & 255;
    int a = perm[xi], b = perm[xi + 1];
    real n00 = grad(perm[a + yi], x, y);
    real n10 = grad(perm[b + yi], x - (real)1, y);
    real n01 = grad(perm[a + yi + 1], x, y - (real)1);
    real n11 = grad(perm[b + yi + 1], x - (real)1, y - (real)1);
    real u = fade(x), v = fade(y);
    real lo = n00 + u * (n10 - n00);
    real hi = n01 + u * (n11 - n01);
    return (real)1.4142135623730951 * (lo + v * (hi - lo));
}

real white(real2 p, __constant const int *perm)
{
    real2 cell = floor(p);
    int xi = ((int)cell.x) & 255, yi = ((int)cell.y) & 255;
    int h = perm[perm[xi] + yi] * 256 + perm[perm[yi] + xi];
    return (real)h * (real)(2.0 / 65536.0) - (real)1;
}

/* n_t(p) = sum_{i<n} |perlin(2^i p)| / 2^i  (docs/method.md section 8). */
real turbulence(real2 p, int octaves, __constant const int *perm)
{
    real sum = (real)0, weight = (real)1;
    for (int i = 0; i < octaves; ++i) {
        sum += fabs(perlin(p, perm)) * weight;
        p *= (real)2;
        weight *= (real)0.5;
    }
    return sum;
}

real noise(int kind, real2 p, int octaves, __constant const int *perm)
{
    if (kind == 0) return perlin(p, perm);
    if (kind == 1) return white(p, perm);
    return turbulence(p, octaves, perm);
}

inline real shape(int kind, real value, real weight)
{
    return kind == 2 ? (real)2 * (value / weight - (real)TURBULENCE_MEAN) : value;
}

__kernel void eval_noise(__global const real2 *point, __global real *value, __constant const int *perm,
                         const int kind, const real fx, const real fy, const real amplitude,
                         const int octaves)
{
    int i = get_global_id(0);
    real2 p = point[i] * (real2)(fx, fy);
    value[i] = amplitude * noise(kind, p, octaves, perm);
}

/* Torn profile b(s) of each texel column (kernels/texture/noise.py eval_torn_mask_numpy). */
__kernel void eval_torn_profile(__global const real *column_s, __global const real *column_row,
                                __global real *profile, __constant const int *perm,
                                const int kind, const real frequency, const real amplitude,
                                const int octaves, const real weight)
{
    int c = get_global_id(0);
    real2 p = (real2)(column_s[c] * frequency, column_row[c]);
    profile[c] = amplitude * shape(kind, noise(kind, p, octaves, perm), weight);
}

/* Coverage of texel (column c, row j) of side + and of its mirror texel of side -, from the
   column's profile and the fibre field there; the fibre noise is skipped where its bounds cannot
   move the texel off 0 or 1. mask is (2, rows, C): work items neighbouring in c write
   neighbouring floats. */
__kernel void eval_torn_mask(__global const real *column_s, __global const real *column_row,
                             __global const real *profile, __global float *mask,
                             __constant const int *perm,
                             const real fibre_fx, const real fibre_fy, const real fibre_amp,
                             const int fibre_octaves, const real fibre_weight,
                             const int rows, const real half_texel, const real fringe)
{
    int c = get_global_id(0), j = get_global_id(1);
    size_t columns = get_global_size(0);
    real w = -((real)(2 * j + 1 - rows) * half_texel);
    real d = w - profile[c];
    float keep;
    if (d - (real)FIBRE_SHAPE_MAX * fibre_amp >= (real)0.5 * fringe) {
        keep = 1.0f;
    } else if (d - (real)FIBRE_SHAPE_MIN * fibre_amp <= (real)-0.5 * fringe) {
        keep = 0.0f;
    } else {
        real2 q = (real2)(column_s[c] * fibre_fx, w * fibre_fy + column_row[c] + (real)FIBRE_ROW_SHIFT);
        real fibre = fibre_amp * shape(2, turbulence(q, fibre_octaves, perm), fibre_weight);
        real x = clamp((d - fibre) / fringe + (real)0.5, (real)0, (real)1);
        keep = (float)(x * x * ((real)3 - (real)2 * x));
    }
    mask[j * columns + c] = keep;
    mask[(2 * rows - 1 - j) * columns + c] = 1.0f - keep;
}
"""


class OpenCLNoise:
    """The OpenCL implementation; one context, one queue, programs built once per precision.

    dtype: float32 (default; any device) or float64 (needs cl_khr_fp64) for coordinates and
    arithmetic. Masks come back as float32 either way.
    """

    name = "opencl"

    def __init__(self, dtype=np.float32, context=None):
        cl = _import_pyopencl()
        self.dtype = np.dtype(dtype)
        if self.dtype not in (np.float32, np.float64):
            raise ValueError(f"OpenCL noise dtype must be float32 or float64, got {self.dtype}")
        try:
            self.context = context or _default_context()
            self.queue = cl.CommandQueue(self.context)
        except cl.Error as e:
            raise OpenCLUnavailable(f"no OpenCL context: {e}") from e
        self.device = self.context.devices[0]
        if self.dtype == np.float64 and not self.device.double_fp_config:
            raise OpenCLUnavailable(f"device {self.device.name!r} has no float64 (cl_khr_fp64)")
        self._cl = cl
        program = _build_program(self.context, self.dtype == np.float64)
        # Kernel objects are made once: pyopencl creates a new one on every attribute access.
        self._eval_noise = cl.Kernel(program, "eval_noise")
        self._eval_torn_profile = cl.Kernel(program, "eval_torn_profile")
        self._eval_torn_mask = cl.Kernel(program, "eval_torn_mask")
        self._perm_buffers: dict = {}
        self._scratch: dict = {}

    def _perm(self, seed: int):
        """Device copy of the seed's permutation table (uploaded once per seed)."""
        buf = self._perm_buffers.get(seed)
        if buf is None:
            mf = self._cl.mem_flags
            buf = self._cl.Buffer(self.context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=permutation_table(seed))
            self._perm_buffers[seed] = buf
        return buf

    def _buffer(self, role: str, nbytes: int):
        """A device scratch buffer for ``role`` of at least ``nbytes``; grown by doubling, reused
        across calls (creating a buffer costs more than a small launch)."""
        buf = self._scratch.get(role)
        if buf is None or buf.size < nbytes:
            size = max(nbytes, 2 * buf.size if buf is not None else 4096)
            buf = self._cl.Buffer(self.context, self._cl.mem_flags.READ_WRITE, size)
            self._scratch[role] = buf
        return buf

    def _upload(self, role: str, host: np.ndarray):
        buf = self._buffer(role, host.nbytes)
        # Non-blocking: the queue is in order and every call ends in a blocking read.
        self._cl.enqueue_copy(self.queue, buf, host, is_blocking=False)
        return buf

    def eval_noise(self, point: np.ndarray, spec: NoiseSpec) -> np.ndarray:
        """(P, 2) points [m] -> (P,) noise values in this backend's dtype."""
        point = np.ascontiguousarray(_as_points(point), dtype=self.dtype)
        out = np.empty(point.shape[0], dtype=self.dtype)
        if out.size == 0:
            return out
        real = self.dtype.type
        out_buf = self._buffer("out", out.nbytes)
        fx, fy = spec.frequency
        self._eval_noise(self.queue, out.shape, None, self._upload("point", point), out_buf,
                         self._perm(spec.seed), np.int32(_KIND_CODE[spec.kind]), real(fx), real(fy),
                         real(spec.amplitude), np.int32(spec.octaves))
        self._cl.enqueue_copy(self.queue, out, out_buf)
        return out

    def eval_torn_mask(self, column_s: np.ndarray, column_row: np.ndarray, spec: TornMaskSpec) -> np.ndarray:
        """(C,) columns -> (2, rows, C) float32 coverage (see :func:`eval_torn_mask_numpy`)."""
        s = np.ascontiguousarray(column_s, dtype=self.dtype)
        r = np.ascontiguousarray(column_row, dtype=self.dtype)
        out = np.empty((2, spec.rows, s.shape[0]), dtype=np.float32)
        if s.size == 0:
            return out
        real = self.dtype.type
        s_buf, r_buf = self._upload("column_s", s), self._upload("column_row", r)
        profile_buf = self._buffer("profile", s.nbytes)
        out_buf = self._buffer("out", out.nbytes)
        p, f, perm = spec.profile, spec.fibre, self._perm(spec.profile.seed)
        self._eval_torn_profile(self.queue, s.shape, None, s_buf, r_buf, profile_buf, perm,
                                np.int32(_KIND_CODE[p.kind]), real(p.frequency[0]), real(p.amplitude),
                                np.int32(p.octaves), real(octave_weight(p.octaves)))
        self._eval_torn_mask(self.queue, (s.shape[0], spec.rows), None, s_buf, r_buf, profile_buf, out_buf, perm,
                             real(f.frequency[0]), real(f.frequency[1]), real(f.amplitude), np.int32(f.octaves),
                             real(octave_weight(f.octaves)), np.int32(spec.rows), real(0.5 * spec.texel),
                             real(spec.fringe))
        self._cl.enqueue_copy(self.queue, out, out_buf)
        return out


def _import_pyopencl():
    try:
        import pyopencl
    except ImportError as e:
        raise OpenCLUnavailable(f"pyopencl is not installed ({e})") from e
    return pyopencl


@lru_cache(maxsize=1)
def _default_context():
    """The first GPU found on any platform, else the first device (PoCL's CPU device here)."""
    cl = _import_pyopencl()
    try:
        platforms = cl.get_platforms()
    except cl.Error as e:
        raise OpenCLUnavailable(f"no OpenCL platform: {e}") from e
    devices = [d for p in platforms for d in p.get_devices()]
    if not devices:
        raise OpenCLUnavailable("OpenCL platforms exist but expose no device")
    gpus = [d for d in devices if d.type & cl.device_type.GPU]
    return cl.Context([(gpus or devices)[0]])


PROGRAMS: dict = {}
"""The built noise programs, by (OpenCL context pointer, double precision): each is built once."""


def _build_program(context, double: bool):
    """Build the noise program for ``context`` once per precision; later calls reuse it."""
    key = (context.int_ptr, double)
    program = PROGRAMS.get(key)
    if program is None:
        cl = _import_pyopencl()
        lo, hi = SHAPE_BOUNDS["turbulence"]
        options = [f"-DREAL_IS_DOUBLE={int(double)}", f"-DTURBULENCE_MEAN={TURBULENCE_MEAN!r}",
                   f"-DFIBRE_ROW_SHIFT={_FIBRE_ROW_SHIFT!r}", f"-DFIBRE_SHAPE_MIN={lo!r}", f"-DFIBRE_SHAPE_MAX={hi!r}"]
        try:
            program = cl.Program(context, _CL_SOURCE).build(options=options)
        except cl.Error as e:
            raise OpenCLUnavailable(f"the noise program failed to build: {e}") from e
        PROGRAMS[key] = program
    return program


_warned_fallback = False


def noise_backend(prefer: str = "auto", dtype=np.float32):
    """The noise implementation to use.

    prefer: "opencl" (raise :class:`OpenCLUnavailable` if there is none), "numpy", or "auto"
    (OpenCL when available, else NumPy with a one-time warning). dtype: the coordinate precision
    (float32 runs on every OpenCL device; float64 needs cl_khr_fp64).
    """
    if prefer == "numpy":
        return NumpyNoise(dtype)
    if prefer == "opencl":
        return _opencl_backend(np.dtype(dtype))
    if prefer != "auto":
        raise ValueError(f"noise backend must be 'auto', 'opencl' or 'numpy', got {prefer!r}")
    try:
        return _opencl_backend(np.dtype(dtype))
    except OpenCLUnavailable as e:
        global _warned_fallback
        if not _warned_fallback:
            warnings.warn(f"torn-edge noise falls back to NumPy: {e}", RuntimeWarning, stacklevel=2)
            _warned_fallback = True
        return NumpyNoise(dtype)


@lru_cache(maxsize=2)
def _opencl_backend(dtype: np.dtype) -> OpenCLNoise:
    return OpenCLNoise(dtype)


def forget_backends() -> None:
    """Forget the OpenCL back ends made so far and the fallback warning given (the next
    :func:`noise_backend` looks for OpenCL anew, and warns again if it falls back)."""
    global _warned_fallback
    _opencl_backend.cache_clear()
    _warned_fallback = False
