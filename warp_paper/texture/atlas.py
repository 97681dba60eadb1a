"""The torn-edge mask texture of every crack, generated with :mod:`warp_paper.kernels.texture.noise` and
kept up to date after each fracture (docs/method.md section 8).

Both sides of a crack read one noise profile at the same material arc length s: side + keeps
paper beyond the torn boundary, side - exactly the complement, so the two torn edges fit like
matching halves (the masks sum to one at every material point) and look alike on coarse and fine
meshes, because nothing in them depends on the mesh.

Atlas layout (:class:`TornEdgeAtlas`). Crack slot k owns ``band_rows * 2`` rows: the band of side
+ then the band of side -. A band is ``style.rows`` texel rows at offsets
o_j = (2 j + 1 - rows) * texel / 2 from the drawn edge (positive out of the paper), framed by one
guard row above and below that repeats its neighbour, so bilinear filtering never reads the next
band. Column j of slot k sits at s = (origin[k] + j + 0.5) * texel, origin[k] a whole number.
Only columns a crack covers (plus one on each side) are computed; when a crack grows only its new
columns are. A crack is placed centred in the atlas width, since arc length may grow at both ends
(docs/method.md section 7: a crack started inside the sheet runs both ways); one that outgrows
its place is re-centred (recomputed), and one longer than the width doubles the width, so
re-placements are rare.

Composing a strip (:class:`warp_paper.texture.crack_geometry.StripMesh`), with c the paper coverage of
the frame: inner-half triangles first, c *= mask; then outer-half triangles, c = min(1, c + mask).
With standard alpha blending instead (background colour at alpha 1 - mask, then paper at alpha
mask) the result is the same except where both halves of a closed crack overlap in the fringe,
which then shows a faint line of at most a quarter of full coverage.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from warp_paper.kernels.texture.noise import SHAPE_BOUNDS, NoiseSpec, TornMaskSpec, noise_backend

from ..model import CrackEdges
from .crack_geometry import StripMesh

__all__ = ["TornEdgeStyle", "TornEdgeAtlas", "DirtyRect", "octaves_for", "crack_noise_row"]

# Texel columns a crack needs beyond its arc-length range: one each side for bilinear filtering.
_PAD_COLUMNS = 1


def octaves_for(texel_world_size: float, frequency: float, max_octaves: int = 16) -> int:
    """Turbulence octaves worth computing at this texel size (docs/method.md section 8).

    Octave i has wavelength 1 / (frequency 2^i) [m]; once that is under two texels (the Nyquist
    limit of the texture, and of the screen when a texel is a pixel) the octave only aliases.
    texel_world_size [m]: world size of one texel, normally of one screen pixel. frequency [1/m].
    Returns n in [1, max_octaves] with 1 / (frequency 2^(n-1)) >= 2 texels.
    """
    if not (np.isfinite(texel_world_size) and texel_world_size > 0):
        raise ValueError(f"texel_world_size must be positive, got {texel_world_size!r}")
    if not (np.isfinite(frequency) and frequency > 0):
        raise ValueError(f"frequency must be positive, got {frequency!r}")
    ratio = 1.0 / (2.0 * frequency * texel_world_size)
    n = math.floor(math.log2(ratio) + 1e-9) + 1 if ratio >= 1.0 else 1
    return int(min(max(n, 1), max_octaves))


def crack_noise_row(crack: np.ndarray) -> np.ndarray:
    """(K,) float64 noise-space row of each crack id: golden-ratio steps through Perlin's 256-cell
    period, so no two of the first few hundred cracks share a torn profile."""
    return 0.5 + np.mod(np.asarray(crack, dtype=np.float64) * (0.6180339887498949 * 256.0), 256.0)


@dataclass(frozen=True)
class TornEdgeStyle:
    """How torn edges look (docs/method.md section 8). Lengths in world units [m], frequencies [1/m].

    texel_world_size: world size of one texel; set it to the world size of a screen pixel.
    noise: profile kind ("perlin", "white", "turbulence"); frequency, amplitude: of the profile;
    octaves: turbulence octaves, None for :func:`octaves_for` at this texel size.
    fibre_amplitude, fibre_frequency (along, across the edge), fibre_octaves: a fine 2D
    turbulence added to the boundary, stretched across it like torn fibres; 0 turns it off.
    fringe_texels: width of the soft (partial alpha) edge, in texels. seed: integer noise seed.
    """

    texel_world_size: float = 1.0e-3
    noise: str = "turbulence"
    frequency: float = 10.0
    amplitude: float = 4.0e-3
    octaves: Optional[int] = None
    fibre_amplitude: float = 1.0e-3
    fibre_frequency: tuple = (80.0, 20.0)
    fibre_octaves: Optional[int] = None
    fringe_texels: float = 1.5
    seed: int = 0
    mask_spec: TornMaskSpec = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        t = self.texel_world_size
        if not (np.isfinite(t) and t > 0):
            raise ValueError(f"style.texel_world_size must be positive, got {t!r}")
        for name in ("amplitude", "fringe_texels"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"style.{name} must be positive, got {v!r}")
        if not (np.isfinite(self.fibre_amplitude) and self.fibre_amplitude >= 0):
            raise ValueError(f"style.fibre_amplitude must be >= 0, got {self.fibre_amplitude!r}")
        octaves = self.octaves or octaves_for(t, self.frequency)
        fibre_f = tuple(float(x) for x in np.broadcast_to(self.fibre_frequency, (2,)))
        fibre_octaves = self.fibre_octaves or octaves_for(t, max(fibre_f))
        profile = NoiseSpec(self.noise, self.frequency, self.amplitude, octaves, self.seed)
        fibre = NoiseSpec("turbulence", fibre_f, self.fibre_amplitude, fibre_octaves, self.seed)
        fringe = self.fringe_texels * t
        # The band must reach past the furthest boundary and its fringe, where coverage is 0 or 1.
        reach = (self.amplitude * max(map(abs, SHAPE_BOUNDS[self.noise]))
                 + self.fibre_amplitude * max(map(abs, SHAPE_BOUNDS["turbulence"])) + fringe)
        rows = max(2, int(math.ceil(2.0 * reach / t)))
        object.__setattr__(self, "mask_spec", TornMaskSpec(profile, fibre, rows, t, fringe))

    @property
    def rows(self) -> int:
        """Texel rows across one side's strip."""
        return self.mask_spec.rows

    @property
    def half_width(self) -> float:
        """Strip width on each side of the drawn edge [m]: rows * texel / 2."""
        return 0.5 * self.rows * self.texel_world_size


@dataclass(frozen=True)
class DirtyRect:
    """Atlas texels rewritten by an update: rows [row0, row1), columns [col0, col1)."""

    row0: int
    row1: int
    col0: int
    col1: int


class TornEdgeAtlas:
    """The mask texture of all cracks (module docstring), updated incrementally.

    mask: (slot_count * band_rows * 2, width) float32 coverage in [0, 1].
    slot_of_crack: crack id -> slot. origin: (slots,) int64, arc length of column 0 per slot, in
    texels (whole texels, so a texel's value depends on its arc length alone, wherever the crack
    sits in the atlas).
    valid: (slots, 2) int64, the computed column range [lo, hi) per slot.
    """

    def __init__(self, style: TornEdgeStyle, backend=None, width: int = 1024, max_width: int = 16384):
        if not (isinstance(width, int) and 16 <= width <= max_width):
            raise ValueError(f"atlas width must be an integer in [16, {max_width}], got {width!r}")
        self.style = style
        self.backend = backend or noise_backend()
        self.width = width
        self.max_width = max_width
        self.band_rows = style.rows + 2
        self.slot_of_crack: dict = {}
        self.origin = np.zeros(0, dtype=np.int64)
        self.valid = np.zeros((0, 2), dtype=np.int64)
        self.mask = np.zeros((0, width), dtype=np.float32)

    @property
    def slot_rows(self) -> int:
        """Rows per crack: two bands with their guard rows."""
        return 2 * self.band_rows

    def update(self, crack_edges: CrackEdges) -> list:
        """Compute the columns the cracks now cover and have not been computed yet.

        Returns the :class:`DirtyRect` list to re-upload; a single rect covering the whole mask
        when its shape changed (a new crack slot, or a wider atlas), which needs a new texture.
        """
        crack_id, s_lo, s_hi = _crack_ranges(crack_edges)
        if crack_id.size == 0:
            return []
        t = self.style.texel_world_size
        new = [int(c) for c in crack_id if int(c) not in self.slot_of_crack]
        # Columns a centred crack may need: its span, the padding, and a texel of rounding at
        # each of its ends and of the whole-texel origin.
        need = int(np.ceil((s_hi - s_lo).max() / t)) + 2 * _PAD_COLUMNS + 4
        resized = bool(new) or need > self.width
        if need > self.width:
            self._widen(need)
        if new:
            first = self.origin.size
            self._add_slots(len(new))
            self.slot_of_crack.update({c: first + i for i, c in enumerate(new)})
        slot = np.array([self.slot_of_crack[int(c)] for c in crack_id], dtype=np.int64)
        lo, hi = self._column_range(slot, s_lo, s_hi)
        for k in np.flatnonzero((lo < 0) | (hi > self.width) | (self.valid[slot, 0] == self.valid[slot, 1])):
            self._place(slot[k], s_lo[k], s_hi[k])
        lo, hi = self._column_range(slot, s_lo, s_hi)
        runs = self._missing_runs(slot, lo, hi)
        self._fill(runs)
        if resized:
            return [DirtyRect(0, self.mask.shape[0], 0, self.width)]
        return [DirtyRect(int(k) * self.slot_rows, (int(k) + 1) * self.slot_rows, int(a), int(b)) for k, a, b in runs]

    def _column_range(self, slot, s_lo, s_hi):
        """Columns [lo, hi) that cover arc lengths [s_lo, s_hi] of each slot, padding included."""
        t = self.style.texel_world_size
        lo = np.floor(s_lo / t).astype(np.int64) - self.origin[slot] - _PAD_COLUMNS
        hi = np.ceil(s_hi / t).astype(np.int64) - self.origin[slot] + _PAD_COLUMNS
        return lo, hi

    def _add_slots(self, count: int) -> None:
        self.origin = np.concatenate([self.origin, np.zeros(count, dtype=np.int64)])
        self.valid = np.concatenate([self.valid, np.zeros((count, 2), dtype=np.int64)])
        self.mask = np.concatenate([self.mask, np.zeros((count * self.slot_rows, self.width), np.float32)])

    def _place(self, k: int, s_lo: float, s_hi: float) -> None:
        """Centre slot k's arc-length range [s_lo, s_hi] in the width; its texels are recomputed."""
        self.origin[k] = math.floor(0.5 * (s_lo + s_hi) / self.style.texel_world_size - 0.5 * self.width)
        self.valid[k] = 0
        self.mask[k * self.slot_rows:(k + 1) * self.slot_rows] = 0.0

    def _widen(self, columns: int) -> None:
        """Grow the atlas to the next power of two >= columns; every slot is re-placed."""
        width = 1 << int(math.ceil(math.log2(columns)))
        if width > self.max_width:
            raise ValueError(f"a crack needs {columns} texel columns, more than the atlas max_width "
                             f"{self.max_width}; use a larger style.texel_world_size")
        self.width = width
        self.valid[:] = 0
        self.mask = np.zeros((self.mask.shape[0], width), dtype=np.float32)

    def _missing_runs(self, slot, lo, hi) -> list:
        """(slot, col0, col1) column runs needed but not yet computed; marks them computed."""
        runs = []
        for k, a, b in zip(slot.tolist(), lo.tolist(), hi.tolist()):
            v0, v1 = self.valid[k]
            if v0 == v1:
                runs.append((k, a, b))
                self.valid[k] = (a, b)
                continue
            if a < v0:
                runs.append((k, a, v0))
            if b > v1:
                runs.append((k, v1, b))
            self.valid[k] = (min(a, v0), max(b, v1))
        return runs

    def _fill(self, runs: list) -> None:
        """Evaluate all runs in one backend launch and write them, with guard rows, into the mask."""
        if not runs:
            return
        t = self.style.texel_world_size
        crack_of_slot = np.empty(len(self.slot_of_crack), dtype=np.int64)
        crack_of_slot[list(self.slot_of_crack.values())] = list(self.slot_of_crack.keys())
        cols = [np.arange(a, b) for _, a, b in runs]
        slot = np.concatenate([np.full(c.size, k) for (k, _, _), c in zip(runs, cols)])
        col = np.concatenate(cols)
        column_s = (self.origin[slot] + col + 0.5) * t
        out = self.backend.eval_torn_mask(column_s, crack_noise_row(crack_of_slot[slot]), self.style.mask_spec)
        # (2, rows, C) -> (2 (rows + 2), C) with each band's first and last row repeated as guards.
        framed = np.concatenate([out[:, :1], out, out[:, -1:]], axis=1).reshape(-1, col.size)
        start = 0
        for (k, a, b) in runs:
            n = b - a
            self.mask[k * self.slot_rows:(k + 1) * self.slot_rows, a:b] = framed[:, start:start + n]
            start += n

    def texcoord(self, strips: StripMesh) -> np.ndarray:
        """(V, 2) float64 normalised atlas coordinates of the strip vertices (GL convention:
        texel centres at (i + 0.5) / size; cast to float32 to upload). Every crack in ``strips``
        must have been updated."""
        crack = strips.vertex_crack
        lut = np.full(max(self.slot_of_crack, default=-1) + 2, -1, dtype=np.int64)
        lut[list(self.slot_of_crack)] = list(self.slot_of_crack.values())
        slot = lut[np.minimum(crack, lut.size - 1)]
        if (slot < 0).any():
            raise ValueError(f"crack {int(crack[np.argmax(slot < 0)])} is not in the atlas; call update() first")
        s, o = strips.vertex_uv[:, 0], strips.vertex_uv[:, 1]
        t, rows = self.style.texel_world_size, self.style.rows
        x = s / t - self.origin[slot]
        band = slot * self.slot_rows + np.where(strips.vertex_side > 0, 0, self.band_rows)
        y = band + 1 + o / t + 0.5 * rows
        return np.stack([x / self.width, y / self.mask.shape[0]], axis=1)

    def sample(self, texcoord: np.ndarray) -> np.ndarray:
        """Bilinear lookup of the mask at (..., 2) normalised coordinates, clamped to the edge,
        as a GPU sampler does; -> (...) float64."""
        h, w = self.mask.shape
        x = np.asarray(texcoord[..., 0], dtype=np.float64) * w - 0.5
        y = np.asarray(texcoord[..., 1], dtype=np.float64) * h - 0.5
        x0, y0 = np.floor(x), np.floor(y)
        fx, fy = x - x0, y - y0
        x0, y0 = x0.astype(np.int64), y0.astype(np.int64)
        xa, xb = np.clip(x0, 0, w - 1), np.clip(x0 + 1, 0, w - 1)
        ya, yb = np.clip(y0, 0, h - 1), np.clip(y0 + 1, 0, h - 1)
        m = self.mask
        top = m[ya, xa] * (1 - fx) + m[ya, xb] * fx
        bottom = m[yb, xa] * (1 - fx) + m[yb, xb] * fx
        return top * (1 - fy) + bottom * fy


def _crack_ranges(crack_edges: CrackEdges):
    """Sorted crack ids with their (lowest, highest) material arc length [m]."""
    crack, arc = crack_edges.crack, crack_edges.arc
    if crack.size == 0:
        return np.zeros(0, np.int64), np.zeros(0), np.zeros(0)
    if not np.isfinite(arc).all():
        raise ValueError("crack_edges.arc has a non-finite value")
    ids, inverse = np.unique(crack, return_inverse=True)
    s_lo = np.full(ids.size, np.inf)
    s_hi = np.full(ids.size, -np.inf)
    np.minimum.at(s_lo, inverse, arc.min(axis=1))
    np.maximum.at(s_hi, inverse, arc.max(axis=1))
    return ids.astype(np.int64), s_lo, s_hi
