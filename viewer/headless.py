"""Headless rendering: step a simulation and write one PNG per frame (plus a video) on an EGL
context, the same renderer the window uses."""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib.util import find_spec
from pathlib import Path
from typing import Optional

import numpy as np

from warp_paper.viewer.camera import Camera
from warp_paper.viewer.gpu import headless_context, make_current
from warp_paper.viewer.renderer import Renderer, RenderOptions
from warp_paper.viewer.session import SimSession
from warp_paper.viewer.snapshot import SceneSnapshot
from warp_paper.viewer.torn import TornEdgeBuilder

__all__ = ["HeadlessResult", "FrameRenderer", "render_frames", "write_video"]

VIDEO_FPS = 15


@dataclass
class HeadlessResult:
    """frames: the PNGs written. video: run.mp4 / run.gif or None. renderer: GL_RENDERER.
    message: the last fracture, or why the simulation stopped. halted: it stopped early (it could
    not go on). end: why the run was over before the frames ran out (its steps done, or its until
    condition met; '' otherwise): the last frame shows its end."""

    frames: list = field(default_factory=list)
    video: Optional[Path] = None
    renderer: str = ""
    message: str = ""
    halted: bool = False
    end: str = ""
    fracture_count: int = 0


class FrameRenderer:
    """Renders the snapshots of one run to PNG files on its own EGL context.

    The camera is fitted to the first snapshot's shape, so the frames line up into a video.
    """

    def __init__(self, size=(960, 720), options: RenderOptions = RenderOptions(), seed: int = 0):
        self.size, self.options, self.seed = size, options, seed
        self.ctx = headless_context()
        self.renderer = Renderer(self.ctx, *size)
        self.camera: Optional[Camera] = None
        self.torn: Optional[TornEdgeBuilder] = None

    def image(self, snap: SceneSnapshot) -> np.ndarray:
        """Render ``snap``: (H, W, 3) uint8 RGB, row 0 at the top."""
        if self.camera is None:
            self.camera = Camera.fit(snap.bounds(), *self.size, margin=0.15)
            self.torn = TornEdgeBuilder(self.camera.pixel_size(), seed=self.seed)
        make_current(self.ctx)  # another renderer's context may have been made or released since
        self.renderer.render(snap, self.camera, self.options, self.torn.build(snap))
        return self.renderer.read()

    def save(self, snap: SceneSnapshot, path: Path) -> Path:
        """Render ``snap`` and write it to ``path`` (through a temporary file, so a PNG that is
        there is complete); returns ``path``."""
        from PIL import Image

        tmp = path.with_name(f".{path.name}.tmp.png")
        Image.fromarray(self.image(snap)).save(tmp)
        tmp.replace(path)
        return path

    def release(self) -> None:
        """Free the renderer and the GL context."""
        make_current(self.ctx)
        self.renderer.release()
        self.ctx.release()


def render_frames(session: SimSession, frames: int, out_dir: Path, size=(960, 720),
                  options: RenderOptions = RenderOptions(), seed: int = 0, video: bool = True) -> HeadlessResult:
    """Frame 0 shows the sheet at rest; every later frame follows ``session.steps_per_frame``
    steps. The camera is fitted once to the rest shape, so frames line up into a video. A
    simulation that stops early leaves the last frames showing where it stopped; a run that is
    over (``session.finished``) renders no more frames."""
    out_dir = Path(out_dir)
    writer = FrameRenderer(size, options, seed)
    result = HeadlessResult(renderer=writer.ctx.info["GL_RENDERER"])
    try:
        for frame in range(frames):
            if frame and session.finished:
                break
            snap = session.advance() if frame else session.snapshot
            result.frames.append(writer.save(snap, out_dir / f"frame_{frame:05d}.png"))
    finally:
        writer.release()
    result.message, result.halted, result.fracture_count = session.message, session.halted, session.fracture_count
    result.end = session.end
    if video and result.frames:
        result.video = write_video(result.frames, out_dir / "run")
    return result


def write_video(frames: list, stem: Path) -> Optional[Path]:
    """``stem``.mp4 through imageio-ffmpeg when present, else ``stem``.gif; None without imageio.
    The frames are read and appended one at a time."""
    try:
        import imageio.v2 as imageio
    except ImportError:
        return None
    if find_spec("imageio_ffmpeg") is None:
        path, options = stem.with_suffix(".gif"), dict(mode="I", duration=1000.0 / VIDEO_FPS)  # ms per frame
    else:
        path, options = stem.with_suffix(".mp4"), dict(fps=VIDEO_FPS, codec="libx264", quality=7, macro_block_size=8)
    with imageio.get_writer(path, **options) as writer:
        for frame in frames:
            writer.append_data(imageio.imread(frame))
    return path
