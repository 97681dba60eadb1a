"""The stress colour map and its legend image (drawn with Pillow, uploaded as one texture)."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from warp_paper.viewer.snapshot import sym2_max_eigenvalue

__all__ = ["colormap", "stress_range", "stress_rgb", "legend_image", "max_principal_stress"]

# Moreland's cool-warm diverging map: compression blue, zero grey, tension red.
_COOLWARM = np.array([[0.230, 0.299, 0.754], [0.552, 0.690, 0.996], [0.865, 0.865, 0.865],
                      [0.958, 0.604, 0.482], [0.706, 0.016, 0.150]])

NO_DATA = 1.0e30  # per-triangle value the sheet shader draws as plain paper


def colormap(size: int = 256) -> np.ndarray:
    """(size, 4) uint8 RGBA, value -1 .. 1 from first to last entry."""
    t = np.linspace(0.0, 1.0, size)
    knots = np.linspace(0.0, 1.0, len(_COOLWARM))
    rgb = np.stack([np.interp(t, knots, _COOLWARM[:, c]) for c in range(3)], axis=1)
    return np.concatenate([np.round(rgb * 255), np.full((size, 1), 255)], axis=1).astype(np.uint8)


def max_principal_stress(tri_stress: np.ndarray) -> np.ndarray:
    """(M,) float32 largest principal stress [Pa] (what tears paper); NO_DATA where unknown."""
    value = sym2_max_eigenvalue(tri_stress)
    return np.where(np.isfinite(value), value, NO_DATA).astype(np.float32)


def stress_rgb(value: np.ndarray, value_range: float, paper) -> np.ndarray:
    """(M, 3) float32 colour of each value [Pa]: the colormap() sampled as a linear-filtered
    texture with clamped edges at 0.5 + 0.5 * clamp(value / value_range, -1, 1), and ``paper``
    where the value is NO_DATA."""
    table = colormap()[:, :3].astype(np.float64) / 255.0
    u = 0.5 + 0.5 * np.clip(value / value_range, -1.0, 1.0)
    x = u * table.shape[0] - 0.5  # texel-centre coordinates
    low = np.floor(x)
    frac = (x - low)[:, None]
    i0 = np.clip(low.astype(np.int64), 0, table.shape[0] - 1)
    i1 = np.clip(low.astype(np.int64) + 1, 0, table.shape[0] - 1)
    rgb = table[i0] * (1.0 - frac) + table[i1] * frac
    rgb[value >= NO_DATA] = paper
    return rgb.astype(np.float32)


def stress_range(value: np.ndarray) -> float:
    """Symmetric colour range [Pa]: the 98th percentile of |value| (a crack tip's singular stress
    would wash out the rest), rounded up to a 1-2-5 step so the legend does not flicker."""
    known = np.abs(value[value < NO_DATA])
    top = float(np.percentile(known, 98)) if known.size else 0.0
    if not top > 0:
        return 1.0
    step = 10.0 ** np.floor(np.log10(top))
    return float(step * next(m for m in (1, 2, 5, 10) if m * step >= top))


@lru_cache(maxsize=8)
def legend_image(value_range: float, scale: float = 1.0) -> np.ndarray:
    """(H, W, 4) uint8 RGBA panel, 120 x 220 pixels at scale 1: a vertical colour bar from -range
    (bottom) to +range (top), with labels in MPa and a title. Row 0 is the top."""
    from PIL import Image, ImageDraw, ImageFont

    def px(v):
        return max(1, int(round(v * scale)))

    font = ImageFont.load_default(size=px(13))
    width, height, pad, bar_w, top = px(120), px(220), px(8), px(18), px(34)
    bar_h = height - top - px(6)
    ink = (20, 20, 20, 255)
    img = Image.new("RGBA", (width, height), (255, 255, 255, 215))
    draw = ImageDraw.Draw(img)
    draw.text((pad, px(4)), "max principal", fill=ink, font=font)
    draw.text((pad, px(17)), "stress [MPa]", fill=ink, font=font)
    bar = colormap(bar_h)[::-1]  # top of the bar is +range
    img.paste(Image.fromarray(np.repeat(bar[:, None, :], bar_w, axis=1), "RGBA"), (pad, top))
    draw.rectangle((pad - 1, top - 1, pad + bar_w, top + bar_h), outline=ink)
    for frac, v in ((0.0, value_range), (0.5, 0.0), (1.0, -value_range)):
        y = top + frac * (bar_h - 1)
        draw.line((pad + bar_w, y, pad + bar_w + px(4), y), fill=ink)
        draw.text((pad + bar_w + px(8), y - px(7)), f"{v / 1e6:+.3g}", fill=ink, font=font)
    return np.asarray(img)
