"""A 2D camera: world [m] <-> clip space <-> window pixels, with zoom about a point and panning."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Camera"]


@dataclass
class Camera:
    """Shows the world rectangle centred on ``center`` that is 2 * ``half_height`` [m] tall.

    width, height: the viewport in pixels (the aspect ratio sets the visible width). Pixel
    coordinates have their origin at the top-left corner with y down, like window cursor events.
    """

    center: np.ndarray
    half_height: float
    width: int
    height: int

    @classmethod
    def fit(cls, bounds: np.ndarray, width: int, height: int, margin: float = 0.1) -> "Camera":
        """A camera showing ``bounds`` ((2, 2) [[xmin, ymin], [xmax, ymax]]) with a relative margin."""
        bounds = np.asarray(bounds, dtype=np.float64)
        size = np.maximum(bounds[1] - bounds[0], 1e-12)
        half = 0.5 * (1.0 + 2.0 * margin) * max(size[1], size[0] * height / width)
        return cls(0.5 * (bounds[0] + bounds[1]), half, width, height)

    @property
    def half_width(self) -> float:
        return self.half_height * self.width / self.height

    def matrix(self) -> np.ndarray:
        """(3, 3) float32 world -> clip transform, column-major for a GLSL mat3 uniform."""
        sx, sy = 1.0 / self.half_width, 1.0 / self.half_height
        m = np.array([[sx, 0.0, -sx * self.center[0]],
                      [0.0, sy, -sy * self.center[1]],
                      [0.0, 0.0, 1.0]], dtype=np.float32)
        return np.ascontiguousarray(m.T)

    def pixel_size(self) -> float:
        """World length of one pixel [m]."""
        return 2.0 * self.half_height / self.height

    def to_world(self, px: float, py: float) -> np.ndarray:
        """(2,) world point under the pixel (px, py)."""
        x = self.center[0] + (2.0 * px / self.width - 1.0) * self.half_width
        y = self.center[1] + (1.0 - 2.0 * py / self.height) * self.half_height
        return np.array([x, y])

    def to_pixel(self, world) -> np.ndarray:
        """(2,) pixel of a world point (inverse of :meth:`to_world`)."""
        w = np.asarray(world, dtype=np.float64)
        px = (0.5 + 0.5 * (w[0] - self.center[0]) / self.half_width) * self.width
        py = (0.5 - 0.5 * (w[1] - self.center[1]) / self.half_height) * self.height
        return np.array([px, py])

    def zoom(self, factor: float, px: float, py: float) -> None:
        """Scale the view by ``factor`` (> 1 zooms in) keeping the world point under (px, py) fixed."""
        anchor = self.to_world(px, py)
        self.half_height /= factor
        self.center = anchor + (self.center - anchor) / factor

    def pan(self, dx: float, dy: float) -> None:
        """Move the view with a drag of (dx, dy) pixels (the world follows the cursor)."""
        s = self.pixel_size()
        self.center = self.center - np.array([dx * s, -dy * s])

    def resize(self, width: int, height: int) -> None:
        """A new viewport size; the visible height in world units is kept."""
        self.width, self.height = max(1, int(width)), max(1, int(height))
