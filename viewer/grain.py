"""Procedural paper grain: a tileable turbulence texture (docs/method.md section 8's n_t on a periodic lattice).

The torn-edge mask is the texture module's; this is only the sheet's surface. It must tile (the
sheet samples it with GL_REPEAT in material coordinates), so it uses its own periodic gradient
lattice instead of the 256-cell Perlin table of :mod:`warp_paper.kernels.texture.noise`.
"""

from __future__ import annotations

import numpy as np

__all__ = ["paper_grain"]

BASE_CELLS = 8  # lattice cells across the tile at the first octave


def paper_grain(size: int = 256, octaves: int = 4, seed: int = 0) -> np.ndarray:
    """(size, size) float32 in [0, 1]: sum_{i<octaves} |g(2^i x)| / 2^i, normalised.

    g is periodic gradient noise with BASE_CELLS * 2^i cells per tile at octave i; octaves whose
    cells would be finer than two texels add nothing visible and are skipped.
    """
    if not (isinstance(octaves, int) and octaves >= 1):
        raise ValueError(f"grain octaves must be an integer >= 1, got {octaves!r}")
    rng = np.random.default_rng(seed)
    t = (np.arange(size) + 0.5) / size
    x, y = np.meshgrid(t, t)
    total = np.zeros((size, size))
    for i in range(octaves):
        cells = BASE_CELLS * 2 ** i
        if cells > size // 2:
            break
        total += np.abs(_periodic_gradient_noise(x * cells, y * cells, cells, rng)) / 2.0 ** i
    lo, hi = total.min(), total.max()
    return ((total - lo) / max(hi - lo, 1e-12)).astype(np.float32)


def _periodic_gradient_noise(x: np.ndarray, y: np.ndarray, cells: int, rng) -> np.ndarray:
    """Gradient noise on a cells x cells lattice that wraps around, at lattice coordinates (x, y)."""
    angle = rng.uniform(0.0, 2.0 * np.pi, (cells, cells))
    gx, gy = np.cos(angle), np.sin(angle)
    ix, iy = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = x - ix, y - iy

    def corner(dx, dy):
        i, j = (ix + dx) % cells, (iy + dy) % cells
        return gx[j, i] * (fx - dx) + gy[j, i] * (fy - dy)

    u = fx * fx * fx * (fx * (fx * 6 - 15) + 10)
    v = fy * fy * fy * (fy * (fy * 6 - 15) + 10)
    bottom = corner(0, 0) + u * (corner(1, 0) - corner(0, 0))
    top = corner(0, 1) + u * (corner(1, 1) - corner(0, 1))
    return bottom + v * (top - bottom)
