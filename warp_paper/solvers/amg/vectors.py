"""warp-amg's device work vectors, by name."""

from __future__ import annotations

from typing import Callable, Optional

import warp as wp

__all__ = ["DeviceVectors"]


class DeviceVectors:
    """Named device vectors of one device, reallocated only when a size changes.

    A captured CG iteration reads its vectors by address, so every new allocation calls
    ``on_new`` (the solver drops its graph there).
    """

    def __init__(self, device: wp.Device, on_new: Callable[[], None]):
        self.device, self._on_new = device, on_new
        self._arrays: dict[str, wp.array] = {}

    def get(self, name: str, n: int, dtype=wp.float64) -> wp.array:
        """The vector ``name`` of ``n`` items (zeros when new; else its last contents)."""
        held = self._arrays.get(name)
        if held is None or held.shape[0] != n:
            held = self.put(name, wp.zeros(n, dtype=dtype, device=self.device))
        return held

    def held(self, name: str) -> Optional[wp.array]:
        """The vector ``name`` as it is, or None."""
        return self._arrays.get(name)

    def put(self, name: str, array: wp.array) -> wp.array:
        """Hold ``array`` as the vector ``name``."""
        self._arrays[name] = array
        self._on_new()
        return array
