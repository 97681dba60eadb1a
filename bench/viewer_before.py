"""The baseline of bench_viewer's running rows (``bench_viewer.py --before REV``): the window of the
viewer as it was before it stepped the simulation in a process of its own and drew only on change,
run from a copy of revision REV's package.

That window stepped the simulation on a thread (SimThread) of its own process and drew every frame
(at most 60 a second): build the strips when a snapshot arrived, render, copy to the screen, ask
for a batch every BATCH_S. :func:`measure_before` replays exactly that loop into an EGL framebuffer;
:func:`window_before` runs that ViewerWindow itself (bench_viewer.measure_window drives it). Both
run in one of bench_viewer's passes, a process whose ``warp_paper`` is the copy: :func:`old_package`
lays REV's ``warp_paper/``, ``viewer/`` and ``kernels/`` out as a wheel installs them, and the pass
puts that folder first on its sys.path (bench_viewer.PACKAGE_ENV), so every module of the package
it imports is REV's.
"""

from __future__ import annotations

import io
import os
import shutil
import subprocess
import tarfile
import time
from pathlib import Path

import numpy as np

__all__ = ["old_package", "measure_before", "window_before"]

WORKER = "before"
"""The worker name of the baseline's rows (bench_viewer's --row and its tables)."""


def old_package(rev: str, into: Path) -> tuple[Path, str]:
    """(folder for PYTHONPATH, full commit) of revision ``rev`` of the repository this file is in:
    its package laid out under ``into`` as installed (warp_paper.viewer from viewer/,
    warp_paper.kernels from kernels/)."""
    root = Path(__file__).resolve().parent.parent
    commit = subprocess.run(["git", "-C", str(root), "rev-parse", "--verify", f"{rev}^{{commit}}"],
                            capture_output=True, text=True, check=True).stdout.strip()
    archive = subprocess.run(["git", "-C", str(root), "archive", "--format=tar", commit, "warp_paper", "viewer",
                              "kernels"], capture_output=True, check=True).stdout
    shutil.rmtree(into, ignore_errors=True)
    into.mkdir(parents=True)
    with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
        tar.extractall(into, filter="data")
    for name in ("viewer", "kernels"):
        (into / name).rename(into / "warp_paper" / name)
    return into, commit


def measure_before(size, scenario, options: dict, seconds: float, warmup_s: float) -> dict:
    """One headless pass of the old window loop: SimThread stepping, every frame drawn, the camera
    panned every frame (a 'moving' row, though that window drew every frame whatever moved)."""
    from warp_paper.viewer import camera, renderer, session, torn, window, worker
    from warp_paper.viewer.gpu import headless_context

    ctx = headless_context()
    sim_session = session.SimSession(scenario.simulator(), 1, 1.0 / 30.0, None, "steps")
    thread = worker.SimThread(sim_session)
    target = renderer.Renderer(ctx, *size)
    screen = ctx.simple_framebuffer(size, components=4)  # the window's back buffer
    view = camera.Camera.fit(sim_session.snapshot.bounds(), *size, margin=0.15)
    strips = torn.TornEdgeBuilder(view.pixel_size(), seed=scenario.seed)
    render_options = renderer.RenderOptions(**options)
    thread.start()
    drawn, next_batch, frame = (None, None), 0.0, 0
    try:
        for length in (warmup_s, seconds):
            times, began = [], time.perf_counter()
            step0, events0 = thread.snapshot.step, sim_session.fracture_count
            while (start := time.perf_counter()) - began < length:
                thread.raise_failure()
                view.pan(1.0 if frame % 2 else -1.0, 0.0)
                snap = thread.snapshot
                if drawn[0] is not snap:
                    drawn = (snap, strips.build(snap))
                target.render(snap, view, render_options, drawn[1])
                ctx.copy_framebuffer(screen, target.target)
                ctx.finish()
                if start >= next_batch:
                    next_batch = start + window.BATCH_S
                    thread.request_frame()
                times.append(time.perf_counter() - start)
                frame += 1
                rest = window.FRAME_S - (time.perf_counter() - start)
                if rest > 0:
                    time.sleep(rest)
        elapsed, snap = time.perf_counter() - began, thread.snapshot
    finally:
        thread.stop()
        target.release()
        screen.release()
    return {"triangles": snap.tri_count, "seconds": elapsed, "fps": len(times) / elapsed,
            "steps_per_s": (snap.step - step0) / elapsed, "events": sim_session.fracture_count - events0,
            "frame_ms_median": 1e3 * float(np.median(times)), "frame_ms_p95": 1e3 * float(np.percentile(times, 95)),
            "load_average_1min": os.getloadavg()[0], "gl_renderer": ctx.info["GL_RENDERER"]}


def window_before(scenario, size, options: dict, script):
    """The old ViewerWindow on ``scenario`` with ``script``, and how a script reads it: (window,
    ready(w), snapshot(w), fracture_count(w)). Its simulation thread is this process's from the start."""
    from warp_paper.viewer.renderer import RenderOptions
    from warp_paper.viewer.window import ViewerWindow

    window = ViewerWindow(scenario.simulator(), size=size, seed=scenario.seed, options=RenderOptions(**options),
                          script=script)
    return window, (lambda w: True), (lambda w: w.sim_thread.snapshot), (lambda w: w.session.fracture_count)
