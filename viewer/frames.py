"""Frames of a run's saved steps, for ``warp-paper run --export png,mp4`` (or gif): each saved
step rendered headless with the same renderer as the window, then joined into a video."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

from warp_paper.viewer.headless import FrameRenderer, write_video
from warp_paper.viewer.snapshot import SceneSnapshot

__all__ = ["FrameWriter"]


class FrameWriter:
    """Renders StepRecords to ``out_dir``/step_XXXXX.png; :meth:`close` writes run.mp4 (or gif).

    The camera is fitted to the first frame's rest shape, so the frames line up into a video.
    """

    def __init__(self, out_dir: Path, size=(960, 720), video: bool = True, seed: int = 0):
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.video = video
        self._renderer = FrameRenderer(size, seed=seed)
        self.frames: list = []

    def write(self, record, model) -> Path:
        """Render the analysed state of ``record`` (``model``: the model that step analysed)."""
        s = record.state
        snap = SceneSnapshot.of_model(model, s.node_position + s.node_displacement, step=record.step,
                                      tri_stress=s.tri_stress, node_separation=s.node_separation,
                                      node_fixed=record.node_fixed, node_load=record.node_load,
                                      events=tuple(record.events))
        path = self._renderer.save(snap, self.out_dir / f"step_{record.step:05d}.png")
        self.frames.append(path)
        return path

    def close(self) -> Optional[Path]:
        """Release the GL context; returns the video written (None without frames or imageio)."""
        self._renderer.release()
        if self.video and self.frames:
            return write_video(self.frames, self.out_dir / "run")
        return None
