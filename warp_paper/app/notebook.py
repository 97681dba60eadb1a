"""The pictures a Simulator and a StepRecord show in Jupyter (their ``_repr_png_``, through
warp_paper/simulation/display.py, which :func:`register` points here).

The picture is the viewer's: its headless renderer (viewer/headless.py: an EGL context, no display
needed) draws the sheet with its torn edges, a record with its stress overlay too (a record is an
analysed state). Where no OpenGL context can be made (moderngl is not installed, or the machine has
no EGL) a small Pillow drawing of the mesh stands in, so a notebook always shows the sheet: the
triangles in the paper's colour (a record's shaded by the largest principal stress, red in
tension, blue in compression) and the crack edges. A record kept without its model
(``Simulator.step()`` without keep_model) has no topology left to draw, the rebuild having
replaced it: it gives no picture, and Jupyter shows its text.

The viewer is imported inside these functions only: importing the package imports no display.
"""

from __future__ import annotations

from io import BytesIO
from typing import Optional

import numpy as np

from ..simulation import Simulator, StepRecord
from ..simulation.display import set_picture

__all__ = ["REPR_SIZE", "register", "picture_png", "simulator_png", "record_png", "snapshot_png"]

REPR_SIZE = (640, 480)
"""Width and height of the pictures [pixels]."""

PAPER_RGB = (245, 240, 224)
BACKGROUND_RGB = (33, 38, 48)
CRACK_RGB = (120, 60, 40)
TENSION_RGB, COMPRESSION_RGB = (215, 60, 45), (50, 90, 200)
OUTLINED_UP_TO = 3000
"""The Pillow drawing outlines the triangles of meshes up to this size (larger ones would be all lines)."""


def register() -> None:
    """Make Simulator and StepRecord draw themselves with :func:`picture_png`."""
    set_picture(picture_png)


def picture_png(obj) -> Optional[bytes]:
    """The PNG of a Simulator or a StepRecord (None for a record without its model, or another object)."""
    if isinstance(obj, Simulator):
        return simulator_png(obj)
    if isinstance(obj, StepRecord):
        return record_png(obj)
    return None


def simulator_png(sim: Simulator) -> bytes:
    """The sheet now: its current model and positions."""
    from warp_paper.viewer.snapshot import SnapshotTaker

    return snapshot_png(SnapshotTaker(sim).take(), stress=False)[0]


def record_png(record: StepRecord) -> Optional[bytes]:
    """The analysed state of ``record`` with its stress, None without its model."""
    if record.model is None:
        return None
    from warp_paper.viewer.snapshot import SceneSnapshot

    s = record.state
    snap = SceneSnapshot.of_model(record.model, s.node_position + s.node_displacement, step=record.step,
                                  tri_stress=np.asarray(s.tri_stress, dtype=np.float64),
                                  node_separation=np.asarray(s.node_separation, dtype=np.float64),
                                  node_fixed=record.node_fixed, node_load=np.asarray(record.node_load),
                                  events=tuple(record.events))
    return snapshot_png(snap, stress=True)[0]


def snapshot_png(snap, stress: bool, size=REPR_SIZE) -> tuple:
    """(PNG bytes, 'gl' or 'pillow'): the headless renderer's picture of a SceneSnapshot, or the
    Pillow drawing where no OpenGL context can be made."""
    from PIL import Image

    try:
        from warp_paper.viewer.headless import FrameRenderer
        from warp_paper.viewer.renderer import RenderOptions

        renderer = FrameRenderer(size, RenderOptions(stress=stress))
    except Exception:  # no moderngl (ImportError), no EGL (GLUnavailable), a driver moderngl refuses
        rgb, how = _drawing(snap, size, stress), "pillow"
    else:
        try:
            rgb, how = renderer.image(snap), "gl"
        finally:
            renderer.release()
    buf = BytesIO()
    Image.fromarray(rgb).save(buf, format="PNG")
    return buf.getvalue(), how


def _drawing(snap, size, stress: bool) -> np.ndarray:
    """(H, W, 3) uint8: the snapshot's triangles and crack edges drawn with Pillow."""
    from PIL import Image, ImageDraw

    width, height = size
    lo, hi = snap.bounds()
    scale = 0.8 * min(width / max(hi[0] - lo[0], 1e-12), height / max(hi[1] - lo[1], 1e-12))
    centre = 0.5 * (lo + hi)
    pixel = np.column_stack([width / 2 + scale * (snap.node_position[:, 0] - centre[0]),
                             height / 2 - scale * (snap.node_position[:, 1] - centre[1])])
    image = Image.new("RGB", size, BACKGROUND_RGB)
    draw = ImageDraw.Draw(image)
    colours = _tri_colours(snap) if stress else np.tile(PAPER_RGB, (snap.tri_count, 1))
    outline = snap.tri_count <= OUTLINED_UP_TO
    for corners, colour in zip(pixel[snap.tri_nodes].reshape(-1, 6).tolist(), colours.tolist()):
        fill = tuple(colour)
        draw.polygon(corners, fill=fill, outline=tuple(int(0.85 * c) for c in fill) if outline else None)
    for a, b in snap.crack_edges.nodes.tolist():
        draw.line([*pixel[a], *pixel[b]], fill=CRACK_RGB, width=2)
    return np.asarray(image)


def _tri_colours(snap) -> np.ndarray:
    """(M, 3) the paper's colour shaded towards red by tension and blue by compression (the largest
    principal stress over the largest magnitude); triangles with no stress yet stay paper."""
    from warp_paper.viewer.snapshot import sym2_max_eigenvalue

    value = sym2_max_eigenvalue(snap.tri_stress)
    known = np.isfinite(value)
    peak = np.abs(value[known]).max() if known.any() else 0.0
    t = np.where(known, value / peak, 0.0) if peak > 0 else np.zeros_like(value)
    paper = np.asarray(PAPER_RGB, dtype=np.float64)
    target = np.where((t >= 0)[:, None], TENSION_RGB, COMPRESSION_RGB)
    return np.round(paper + np.abs(t)[:, None] * (target - paper)).astype(np.uint8)
