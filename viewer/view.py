"""The window's frames without the window: a worker's latest snapshot drawn by a Renderer through
a Camera, with torn edges. The window (GLFW) and the viewer benchmark (an EGL framebuffer) run
the same :meth:`SheetView.tick` once per frame.

A frame is drawn only when something it shows changed: another snapshot, the camera, the frame
size, the options or the torn-edge style. Otherwise the last frame stands (the window does not
swap), which leaves the cores to the simulation while the user watches; a pan, a zoom or a drag
draws every frame.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from warp_paper.viewer.camera import Camera
from warp_paper.viewer.renderer import Renderer, RenderOptions
from warp_paper.viewer.snapshot import SceneSnapshot
from warp_paper.viewer.torn import TornEdgeBuilder, TornEdges

__all__ = ["SheetView", "BATCH_S"]

BATCH_S = 1.0 / 20.0      # at most 20 batches of steps per second, so a tear can be watched
TEXEL_RETUNE = 2.0        # zoom factor after which the torn-edge mask is rebuilt
MAX_MASK_COLUMNS = 8000   # the mask's texel stops shrinking at sheet size / this


class SheetView:
    """Draws ``worker``'s snapshots into ``self.renderer.target`` (width x height pixels).

    worker: a simulation worker (:mod:`.worker`). options: the overlays. seed: the torn-edge
    noise seed. The camera is fitted to the worker's first snapshot.
    """

    def __init__(self, ctx, width: int, height: int, worker, options: Optional[RenderOptions] = None, seed: int = 0):
        self.worker = worker
        self.renderer = Renderer(ctx, width, height)
        first = worker.snapshot
        self.camera = Camera.fit(first.bounds(), width, height, margin=0.15)
        self.torn = TornEdgeBuilder(self.camera.pixel_size(), seed=seed)
        self._min_texel = float(np.ptp(first.bounds(), axis=0).max()) / MAX_MASK_COLUMNS
        self.options = RenderOptions() if options is None else options
        self._strips: tuple = (None, None, None)  # (snapshot, torn style, its TornEdges)
        self._drawn: tuple = (None, None, None)   # (snapshot, torn style, view key) in the target
        self._next_batch_at = 0.0

    def tick(self, now: float) -> bool:
        """One frame: take in what the worker published, re-raise its failure, draw if anything
        shown changed, and ask for a batch of steps every BATCH_S. Returns whether it drew."""
        snap = self.worker.poll()
        self.worker.raise_failure()
        drew = self.draw(snap)
        if now >= self._next_batch_at:
            self._next_batch_at = now + BATCH_S
            self.worker.request_frame()
        return drew

    def draw(self, snap: SceneSnapshot) -> bool:
        """Render ``snap`` unless the target shows it already as it would be drawn now."""
        self._match_texels_to_pixels()
        style, key = self.torn.style, self._view_key()
        if self._drawn[0] is snap and self._drawn[1] is style and self._drawn[2] == key:
            return False
        self.renderer.render(snap, self.camera, self.options, self._torn_edges(snap))
        self._drawn = (snap, style, key)
        return True

    def invalidate(self) -> None:
        """Draw the next frame whatever changed (the window's contents were lost)."""
        self._drawn = (None, None, None)

    def resize(self, width: int, height: int) -> None:
        self.renderer.resize(width, height)
        self.camera.resize(width, height)

    def set_octaves(self, octaves: int) -> None:
        """More or fewer turbulence octaves n in the torn edges (docs/method.md section 8, the paper's Fig. 12)."""
        self.torn.set_octaves(int(np.clip(octaves, 1, 10)))

    def release(self) -> None:
        self.renderer.release()

    def _view_key(self) -> tuple:
        c = self.camera
        return (float(c.center[0]), float(c.center[1]), c.half_height, c.width, c.height,
                self.renderer.size, tuple(vars(self.options).values()))

    def _torn_edges(self, snap: SceneSnapshot) -> Optional[TornEdges]:
        """The strips of ``snap`` in the current style, built once per snapshot and style."""
        if self._strips[0] is not snap or self._strips[1] is not self.torn.style:
            self._strips = (snap, self.torn.style, self.torn.build(snap))
        return self._strips[2]

    def _match_texels_to_pixels(self) -> None:
        """After zooming by more than TEXEL_RETUNE, rebuild the torn-edge mask at the new pixel
        size (docs/method.md section 8: detail finer than a pixel is wasted, coarser looks blocky)."""
        texel = max(self.camera.pixel_size(), self._min_texel)
        if not 1.0 / TEXEL_RETUNE < texel / self.torn.texel_world_size < TEXEL_RETUNE:
            self.torn.set_texel_world_size(texel)
