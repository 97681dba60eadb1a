"""Headless rendering: step a simulation and write one PNG per frame (plus a video) on an EGL
context, the same renderer the window uses."""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib.util import find_spec
from pathlib import Path
from typing import Optional

from .camera import Camera
from .gpu import headless_context
from .renderer import Renderer, RenderOptions
from .session import SimSession
from .torn import TornEdgeBuilder

__all__ = ["HeadlessResult", "render_frames", "write_video"]

VIDEO_FPS = 15


@dataclass
class HeadlessResult:
    """frames: the PNGs written. video: run.mp4 / run.gif or None. renderer: GL_RENDERER.
    message: the last fracture, or why the simulation stopped. halted: it stopped early."""

    frames: list = field(default_factory=list)
    video: Optional[Path] = None
    renderer: str = ""
    message: str = ""
    halted: bool = False
    fracture_count: int = 0


def render_frames(session: SimSession, frames: int, out_dir: Path, size=(960, 720),
                  options: RenderOptions = RenderOptions(), seed: int = 0, video: bool = True) -> HeadlessResult:
    """Frame 0 shows the sheet at rest; every later frame follows ``session.steps_per_frame``
    steps. The camera is fitted once to the rest shape, so frames line up into a video. A
    simulation that stops early leaves the last frames showing where it stopped."""
    from PIL import Image

    out_dir = Path(out_dir)
    ctx = headless_context()
    result = HeadlessResult(renderer=ctx.info["GL_RENDERER"])
    renderer = Renderer(ctx, *size)
    try:
        camera = Camera.fit(session.snapshot.bounds(), *size, margin=0.15)
        torn = TornEdgeBuilder(camera.pixel_size(), seed=seed)
        for frame in range(frames):
            snap = session.advance() if frame else session.snapshot
            renderer.render(snap, camera, options, torn.build(snap))
            path = out_dir / f"frame_{frame:05d}.png"
            Image.fromarray(renderer.read()).save(path)
            result.frames.append(path)
    finally:
        renderer.release()
        ctx.release()
    result.message, result.halted, result.fracture_count = session.message, session.halted, session.fracture_count
    if video and result.frames:
        result.video = write_video(result.frames, out_dir / "run")
    return result


def write_video(frames: list, stem: Path) -> Optional[Path]:
    """``stem``.mp4 through imageio-ffmpeg when present, else ``stem``.gif; None without imageio."""
    try:
        import imageio.v2 as imageio
    except ImportError:
        return None
    images = [imageio.imread(f) for f in frames]
    if find_spec("imageio_ffmpeg") is None:
        path = stem.with_suffix(".gif")
        imageio.mimsave(path, images, duration=1.0 / VIDEO_FPS)
        return path
    path = stem.with_suffix(".mp4")
    with imageio.get_writer(path, fps=VIDEO_FPS, codec="libx264", quality=7, macro_block_size=8) as writer:
        for image in images:
            writer.append_data(image)
    return path
