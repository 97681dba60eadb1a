"""Frames of a run's saved steps, for ``warp-paper run --export png,mp4`` (or gif): each saved
step rendered headless with the same renderer as the window, then joined into a video."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

from .camera import Camera
from .gpu import headless_context
from .headless import write_video
from .renderer import Renderer, RenderOptions
from .snapshot import SceneSnapshot
from .torn import TornEdgeBuilder

__all__ = ["FrameWriter"]


class FrameWriter:
    """Renders StepRecords to ``out_dir``/step_XXXXX.png; :meth:`close` writes run.mp4 (or gif).

    The camera is fitted to the first frame's rest shape, so the frames line up into a video.
    """

    def __init__(self, out_dir: Path, size=(960, 720), video: bool = True, seed: int = 0):
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.size, self.video, self.seed = size, video, seed
        self.ctx = headless_context()
        self.renderer = Renderer(self.ctx, *size)
        self.camera: Optional[Camera] = None
        self.torn: Optional[TornEdgeBuilder] = None
        self.frames: list = []

    def write(self, record, model) -> Path:
        """Render the analysed state of ``record`` (``model``: the model that step analysed)."""
        from PIL import Image

        s = record.state
        snap = SceneSnapshot.of_model(model, s.node_position + s.node_displacement, step=record.step,
                                      tri_stress=s.tri_stress, node_separation=s.node_separation,
                                      node_fixed=record.node_fixed, node_load=record.node_load,
                                      events=tuple(record.events))
        if self.camera is None:
            self.camera = Camera.fit(snap.bounds(), *self.size, margin=0.15)
            self.torn = TornEdgeBuilder(self.camera.pixel_size(), seed=self.seed)
        self.renderer.render(snap, self.camera, RenderOptions(), self.torn.build(snap))
        path = self.out_dir / f"step_{record.step:05d}.png"
        tmp = path.with_name(f".{path.name}.tmp.png")
        Image.fromarray(self.renderer.read()).save(tmp)
        tmp.replace(path)
        self.frames.append(path)
        return path

    def close(self) -> Optional[Path]:
        """Release the GL context; returns the video written (None without frames or imageio)."""
        self.renderer.release()
        self.ctx.release()
        if self.video and self.frames:
            return write_video(self.frames, self.out_dir / "run")
        return None
