"""Small moderngl helpers: the headless context, streamed buffers, textures from NumPy arrays, and
the software rasteriser's thread count beside a running simulation."""

from __future__ import annotations

import os

import numpy as np

from warp_paper.errors import GLUnavailable

__all__ = ["headless_context", "make_current", "share_cores_with_the_simulation", "Stream", "texture_from_array"]


def headless_context():
    """A standalone OpenGL 3.3 core context on EGL (Mesa llvmpipe where there is no GPU)."""
    try:
        import moderngl
    except ImportError as exc:
        raise GLUnavailable(f"moderngl is not installed ({exc}); pip install 'warp-paper[viewer]'") from None
    try:
        return moderngl.create_standalone_context(backend="egl", require=330)
    except Exception as exc:  # moderngl/glcontext raise plain Exceptions for a missing EGL
        raise GLUnavailable(f"no EGL OpenGL 3.3 context: {exc}") from None


def make_current(ctx) -> None:
    """Make ``ctx`` the thread's current OpenGL context, and leave it so. Creating a context makes
    it current, and making or releasing another one since takes that away silently: draw calls then
    go to the other context, or nowhere, with no error. moderngl makes a context current on
    entering it as a context manager; its exit would restore whatever was current on entry, which
    for a context current since its creation is none, so only the entry is used."""
    ctx.__enter__()


def share_cores_with_the_simulation(worker: str) -> None:
    """Call before creating a GL context that draws while a simulation steps in ``worker``
    ("process" or "thread", :data:`~.worker.WORKERS`). Mesa's llvmpipe rasterises on as many
    threads as LP_NUM_THREADS says (a user's own setting wins; other drivers ignore it). A
    simulation process runs at a lower priority (:data:`~.sim_process.SIMULATION_NICE`), so the
    rasteriser takes every core and the simulation the time the frames leave. A simulation thread
    shares this process's priority: there the rasteriser is given the other cores, since its
    threads taking turns on the simulation's core slow the steps more than they speed the frame."""
    cores = os.cpu_count() or 1
    threads = cores if worker == "process" else max(1, cores - 1)
    os.environ.setdefault("LP_NUM_THREADS", str(threads))


class Stream:
    """A buffer rewritten whenever its data changes. It grows by orphaning, which keeps the
    buffer object (and so every vertex array bound to it) valid."""

    def __init__(self, ctx, reserve: int = 4096):
        self.buffer = ctx.buffer(reserve=reserve, dynamic=True)

    def write(self, array: np.ndarray) -> None:
        data = np.ascontiguousarray(array).tobytes()
        if not data:
            return
        if len(data) > self.buffer.size:
            self.buffer.orphan(max(len(data), 2 * self.buffer.size))
        self.buffer.write(data)

    def release(self) -> None:
        self.buffer.release()


def texture_from_array(ctx, array: np.ndarray, linear: bool = True, repeat: bool = False):
    """A 2D texture from (H, W) or (H, W, C) data (uint8 or float32); row 0 at t = 0."""
    import moderngl

    array = np.ascontiguousarray(array)
    components = 1 if array.ndim == 2 else array.shape[2]
    dtype = "f4" if array.dtype == np.float32 else "f1"
    tex = ctx.texture((array.shape[1], array.shape[0]), components, array.tobytes(), dtype=dtype, alignment=1)
    tex.repeat_x = tex.repeat_y = repeat
    tex.filter = (moderngl.LINEAR, moderngl.LINEAR) if linear else (moderngl.NEAREST, moderngl.NEAREST)
    return tex
