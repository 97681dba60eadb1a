"""Viewer frame rate on the CPU (EGL; Mesa llvmpipe on a CPU-only machine): rendering alone, and
with the simulation running as the window runs it. Goal (issue 18): 30 fps at 2e4 triangles with
the simulation running.

Rendering alone, at 1e3, 1e4 and 1e5 triangles: a frame is what the window does per drawn frame:
build the torn-edge strips at the new positions, upload positions, draw, and wait for the GPU
(ctx.finish). Columns: "textures" draws the sheet with grain and torn edges; "overlays" adds the
wireframe, stress map with legend, separation glyphs and node markers.

With the simulation running (:func:`measure_running`): a tearing scenario at about 2e4 triangles
stepped by the window's worker (a process of its own, or the thread the window used before),
frames drawn by the window's SheetView.tick into an offscreen framebuffer of the window's default
size, paced as the window paces them (at most 60 a second, a batch of steps asked for every
BATCH_S). Camera "moving": the view pans every frame, so every frame is drawn (as while the user
pans, zooms or drags, and as the window drew before it drew only on change); "still": frames are
drawn only when a snapshot arrives. Rows give frames drawn per second, steps per second, the
fracture events seen, and the drawn frames' time (tick plus ctx.finish: median, 95th percentile);
"sim alone" rows step the same worker with nothing drawn. ``--window`` measures the moving case
in a real GLFW window too (under Xvfb when there is no display). ``--before REV`` adds the moving
rows of revision REV's window (bench/viewer_before.py: the simulation on a thread, every frame
drawn) beside them, and the goal's table compares the two.

Every running pass runs in a process of its own (``--row``), as a window is one: its rasteriser
threads set as the window sets them, no cache, thread or GL context of another pass in it. The
passes of every row take turns (each repeat runs every row once), so a change in the shared
machine's load falls on all rows alike; a row keeps its median pass.

    python bench/bench_viewer.py [--quick] [--size 960x720] [--triangles 1000,10000,100000]
        [--running paper,elastic|none] [--workers process,thread] [--cameras none,still,moving]
        [--seconds 20] [--repeat 3] [--window] [--before REV]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Optional

import numpy as np

PACKAGE_ENV = "WARP_PAPER_BENCH_PACKAGE"
"""Set for a baseline pass: the folder of the package it imports instead of the repository's."""

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
if os.environ.get(PACKAGE_ENV):
    sys.path.insert(0, os.environ[PACKAGE_ENV])

from bench.common import (  # noqa: E402
    add_results_option,
    fresh_xvfb,
    grid_side,
    machine,
    median_time,
    print_table,
    write_results,
)

TRIANGLES = [1_000, 10_000, 100_000]
GOAL = {"triangles": 20_000, "fps": 30.0, "with": "the simulation running"}
RUNNING = {
    # The paper's Fig. 1(b) at grid 100 (19,602 triangles); with the toughness scaled to the finer
    # mesh (run.criterion = "scaled") it tears from the first step, as grid 24 does with tau.
    "paper": ("paper-fig1b", ["mesh.grid=100", 'run.criterion="scaled"']),
    # The elastic CST centre crack at 20,009 triangles, loaded ten times faster than the preset
    # so that it tears within the first seconds.
    "elastic": ("center-crack", ["mesh.edge_length=0.00215", "load.rate=10"]),
}
OVERLAYS = dict(wireframe=True, stress=True, glyphs=True, nodes=True)


def torn_sheet(triangles: int):
    """A one-diagonal grid of about ``triangles`` triangles on 0.2 m, torn by the rebuild from the
    left edge along the middle row to 60 % of the width, and opened into a wedge."""
    from warp_paper.fracture.rebuild import rebuild
    from warp_paper.mesh import grid_mesh
    from warp_paper.model import FractureEvent, Model

    n = grid_side(triangles)
    model = Model.from_mesh(grid_mesh(0.2, 0.2, n, n))
    row = n // 2
    for col in range(int(0.6 * n)):
        model, _ = rebuild(model, [FractureEvent(row * n + col, (0.0, 1.0))])
    rest = model.node_rest_position
    crack_y = rest[row * n, 1]
    centroid_y = rest[model.tri_nodes].mean(axis=1)[:, 1]
    upper = np.zeros(model.node_count, bool)
    upper[model.tri_nodes[centroid_y > crack_y].ravel()] = True
    upper[model.tri_nodes[centroid_y < crack_y].ravel()] = False
    lift = 0.03 * np.clip(1.0 - rest[:, 0] / (0.6 * 0.2), 0.0, 1.0) * upper
    return model, rest + np.stack([np.zeros_like(lift), lift], axis=1)


def scene(model, position, rng):
    """A snapshot with a stress field, separation tensors, fixed bottom and loaded top nodes."""
    from warp_paper.viewer.snapshot import SceneSnapshot

    n, m = model.node_count, model.tri_count
    stress = rng.normal(0.0, 1e6, (m, 2, 2))
    separation = rng.normal(0.0, 0.5, (n, 2, 2))
    rest = model.node_rest_position
    load = np.where(rest[:, 1:] > 0.2 - 1e-9, [0.0, 1.0], [0.0, 0.0])
    return SceneSnapshot.of_model(model, position, tri_stress=stress + stress.transpose(0, 2, 1),
                                  node_separation=separation + separation.transpose(0, 2, 1),
                                  node_fixed=rest[:, 1] < 1e-9, node_load=load)


def measure(ctx, size, triangles: int, quick: bool) -> dict:
    from dataclasses import replace

    from warp_paper.viewer.camera import Camera
    from warp_paper.viewer.renderer import Renderer, RenderOptions
    from warp_paper.viewer.torn import TornEdgeBuilder

    rng = np.random.default_rng(0)
    model, position = torn_sheet(triangles)
    base = scene(model, position, rng)
    renderer = Renderer(ctx, *size)
    camera = Camera.fit(base.bounds(), *size, margin=0.15)
    torn = TornEdgeBuilder(camera.pixel_size())
    frame = [0]

    def draw(options):
        def run():
            frame[0] += 1
            # Every frame moves the nodes, as stepping does, so positions and strips are rebuilt.
            snap = replace(base, node_position=position + 1e-5 * np.sin(frame[0]))
            renderer.render(snap, camera, options, torn.build(snap))
            ctx.finish()
        return run

    repeat, seconds = (5, 0.5) if quick else (15, 2.0)
    textures = median_time(draw(RenderOptions()), repeat=repeat, warmup=3, min_seconds=seconds)
    overlays = median_time(draw(RenderOptions(wireframe=True, stress=True, glyphs=True, nodes=True)),
                           repeat=repeat, warmup=3, min_seconds=seconds)
    strips = median_time(lambda: torn.build(replace(base, node_position=position + 1e-5 * rng.random())),
                         repeat=repeat, warmup=1)
    renderer.release()
    return {"triangles": model.tri_count, "nodes": model.node_count, "crack_edges": model.crack_edges.count,
            "fps_textures": 1.0 / textures, "ms_textures": 1e3 * textures,
            "fps_overlays": 1.0 / overlays, "ms_overlays": 1e3 * overlays, "strips_ms": 1e3 * strips}


def running_scenario(name: str):
    from warp_paper.app.config import apply_overrides, build, load_config

    preset, overrides = RUNNING[name]
    scenario_name, config = load_config(preset)
    return build(scenario_name, apply_overrides(config, overrides))


class FrameLoop:
    """The window's frame loop without the window: ``view.tick`` at most every FRAME_S, with the
    camera panned every frame when ``moving``. Records the drawn frames' times [s]."""

    def __init__(self, ctx, view, moving: bool):
        self.ctx, self.view, self.moving = ctx, view, moving
        self.frame_times: list = []
        self.frames = 0

    def run(self, seconds: float, draw: bool = True) -> float:
        """Run for ``seconds``; returns the time taken. draw=False: only poll and ask for batches."""
        from warp_paper.viewer.view import BATCH_S
        from warp_paper.viewer.window import FRAME_S

        worker, began, next_batch = self.view.worker, time.perf_counter(), 0.0
        while (start := time.perf_counter()) - began < seconds:
            if draw:
                if self.moving:
                    self.view.camera.pan(1.0 if self.frames % 2 else -1.0, 0.0)
                if self.view.tick(start):
                    self.ctx.finish()  # the window's swap waits for the frame
                    self.frame_times.append(time.perf_counter() - start)
            else:
                worker.poll()
                worker.raise_failure()
                if start >= next_batch:
                    next_batch = start + BATCH_S
                    worker.request_frame()
            self.frames += 1
            rest = FRAME_S - (time.perf_counter() - start)
            if rest > 0:
                time.sleep(rest)
        return time.perf_counter() - began


def measure_running(ctx, size, name: str, worker_kind: str, camera: str, options: dict, seconds: float,
                    warmup_s: float) -> dict:
    """One row: the scenario stepped by ``worker_kind`` while frames are drawn (camera 'moving'
    or 'still'), or with nothing drawn (camera 'none': the simulation alone)."""
    from warp_paper.app.warp_init import init_warp
    from warp_paper.viewer.renderer import RenderOptions
    from warp_paper.viewer.view import SheetView
    from warp_paper.viewer.worker import start_worker

    scenario = running_scenario(name)
    worker = start_worker(scenario.simulator(), worker_kind, prepare=init_warp, steps_per_frame=1,
                          budget_s=1.0 / 30.0)
    view = SheetView(ctx, *size, worker, RenderOptions(**options), seed=scenario.seed)
    try:
        while not worker.ready:
            worker.poll()
            worker.raise_failure()
            time.sleep(0.01)
        draw = camera != "none"
        loop = FrameLoop(ctx, view, moving=camera == "moving")
        loop.run(warmup_s, draw)  # past the first steps' one-off costs (kernel loading, first factor)
        loop.frame_times.clear()
        step0, events0 = worker.poll().step, worker.status.fracture_count
        in_process = worker_kind == "process"  # else the simulation's time is in this process's
        pid = worker.pid if in_process else None
        cpu0 = (time.process_time(), process_cpu_seconds(pid))
        elapsed = loop.run(seconds, draw)
        window_cpu, sim_cpu = time.process_time() - cpu0[0], process_cpu_seconds(pid) - cpu0[1]
        snap = worker.poll()
        times = np.array(loop.frame_times) if loop.frame_times else np.zeros(1)
        steps, frames = snap.step - step0, len(loop.frame_times)
        return {"scenario": name, "triangles": snap.tri_count, "worker": worker_kind, "camera": camera,
                "overlays": bool(options), "seconds": elapsed, "fps": frames / elapsed,
                "steps_per_s": steps / elapsed, "events": worker.status.fracture_count - events0,
                "frame_ms_median": 1e3 * float(np.median(times)) if draw else None,
                "frame_ms_p95": 1e3 * float(np.percentile(times, 95)) if draw else None,
                "window_cpu_ms_per_frame": 1e3 * window_cpu / frames if in_process and frames else None,
                "sim_cpu_ms_per_step": 1e3 * sim_cpu / steps if in_process and steps else None,
                "load_average_1min": os.getloadavg()[0]}
    finally:
        view.release()
        worker.stop()


def process_cpu_seconds(pid) -> float:
    """User and system CPU time [s] of the process ``pid`` so far (/proc; 0 for None or elsewhere)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError, TypeError):
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime, stime


RUNNING_COLUMNS = [("scenario", "scenario", ""), ("triangles", "triangles", "d"), ("worker", "worker", ""),
                   ("camera", "camera", ""), ("overlays", "overlays", ""), ("fps", "fps drawn", ".1f"),
                   ("frame_ms_median", "frame ms median", ".1f"), ("frame_ms_p95", "frame ms p95", ".1f"),
                   ("steps_per_s", "steps/s", ".2f"), ("events", "events", "d"),
                   ("window_cpu_ms_per_frame", "window CPU ms/frame", ".1f"),
                   ("sim_cpu_ms_per_step", "sim CPU ms/step", ".0f"), ("runs_fps", "fps of each pass", ""),
                   ("load_average_before", "load before", ".2f"), ("load_average_1min", "load after", ".2f")]


CAMERAS = ("none", "still", "moving")
LAYERS = {"textures": {}, "overlays": OVERLAYS}
BEFORE = "before"  # the worker name of the baseline's passes (bench/viewer_before.py)


def running_cases(names, workers, cameras, layers, window: bool = False, before: bool = False) -> list:
    """The rows' (scenario, worker, camera, layer): each worker's simulation alone (camera
    'none'), then frames drawn (each camera, each layer); in a window (``window``) the moving
    camera only. ``before``: the baseline's moving rows first (it draws every frame anyway)."""
    drawn = [(camera, layer) for layer in layers for camera in cameras if camera != "none"]
    cases = []
    for name in names:
        if before and "moving" in cameras:
            cases += [(name, BEFORE, "moving", layer) for layer in layers]
        for worker in workers:
            if window:
                cases += [(name, worker, "moving", layer) for layer in layers]
                continue
            cases += [(name, worker, "none", "textures")] * ("none" in cameras)
            cases += [(name, worker, camera, layer) for camera, layer in drawn]
    return cases


def running_rows(size, cases: list, seconds: float, warmup_s: float, repeat: int, window: bool = False,
                 old_path: Optional[Path] = None) -> list:
    """``repeat`` passes of every case, taking turns; each case's median row."""
    runs: dict = {case: [] for case in cases}
    for _ in range(repeat):
        for case in cases:
            run = run_row(size, case, seconds, warmup_s, window, old_path if case[1] == BEFORE else None)
            runs[case].append(run)
            print(json.dumps({k: run.get(k) for k in ("scenario", "worker", "camera", "overlays", "fps",
                                                      "steps_per_s", "load_average_1min")}), flush=True)
    return [median_row(runs[case]) for case in cases]


def run_row(size, case: tuple, seconds: float, warmup_s: float, window: bool, old_path: Optional[Path]) -> dict:
    """One pass in a process of its own (see the module docstring); importing the package in
    ``old_path`` (the baseline's, bench/viewer_before.old_package) where it is given."""
    command = [sys.executable, __file__, "--row", ",".join(case), "--size", "x".join(map(str, size)),
               "--seconds", str(seconds), "--warmup", str(warmup_s)] + ["--window"] * window
    env = {k: v for k, v in os.environ.items() if k != PACKAGE_ENV}
    if old_path is not None:
        env[PACKAGE_ENV] = str(old_path)
    done = subprocess.run(command, capture_output=True, text=True, env=env)
    if done.returncode:
        raise RuntimeError(f"the pass {case} failed:\n{done.stderr[-3000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def row(case: str, size, seconds: float, warmup_s: float, window: bool) -> None:
    """--row NAME,WORKER,CAMERA,LAYER [--window]: one pass, printed as a JSON line."""
    import warp_paper

    name, worker, camera, layer = case.split(",")
    load_before = os.getloadavg()[0]
    result = {"scenario": name, "worker": worker, "camera": camera, "overlays": layer == "overlays"}
    if window:
        result.update(measure_window(size, name, worker, LAYERS[layer], seconds, warmup_s))
    elif worker == BEFORE:
        from bench.viewer_before import measure_before

        result.update(measure_before(size, running_scenario(name), LAYERS[layer], seconds, warmup_s))
    else:
        from warp_paper.viewer.gpu import headless_context, share_cores_with_the_simulation

        share_cores_with_the_simulation(worker)  # as the window does before it makes its context
        ctx = headless_context()
        result.update(measure_running(ctx, size, name, worker, camera, LAYERS[layer], seconds, warmup_s))
        result["gl_renderer"] = ctx.info["GL_RENDERER"]
    result.update(lp_num_threads=os.environ.get("LP_NUM_THREADS"), load_average_before=load_before,
                  package=str(Path(warp_paper.__file__).parent))
    print(json.dumps(result), flush=True)


def median_row(runs: list) -> dict:
    """The run of median frame rate (of median steps per second with nothing drawn), with every
    run's fps and steps per second kept beside it."""
    key = "fps" if runs[0]["camera"] != "none" else "steps_per_s"
    row = dict(sorted(runs, key=lambda r: r[key])[len(runs) // 2])
    row["runs_fps"] = [round(r["fps"], 1) for r in runs]
    row["runs_steps_per_s"] = [round(r["steps_per_s"], 2) for r in runs]
    return row


@contextmanager
def xvfb_display():
    """DISPLAY for a real window: the environment's, or a fresh Xvfb's (stopped on exit)."""
    if os.environ.get("DISPLAY"):
        yield os.environ["DISPLAY"]
        return
    with fresh_xvfb("1280x1024x24") as display:
        os.environ["DISPLAY"] = display
        try:
            yield display
        finally:
            os.environ.pop("DISPLAY", None)


def open_window(size, name: str, worker_kind: str, options: dict, script):
    """(window, ready(w), snapshot(w), fracture_count(w)) of a ViewerWindow on the scenario
    ``name`` stepped by ``worker_kind`` (BEFORE: the baseline's window, bench/viewer_before.py)."""
    scenario = running_scenario(name)
    if worker_kind == BEFORE:
        from bench.viewer_before import window_before

        return window_before(scenario, size, options, script)
    from warp_paper.app.warp_init import init_warp
    from warp_paper.viewer.renderer import RenderOptions
    from warp_paper.viewer.window import ViewerWindow

    window = ViewerWindow(scenario.simulator(), size=size, seed=scenario.seed, options=RenderOptions(**options),
                          worker=worker_kind, script=script, prepare=init_warp)
    return window, (lambda w: w.worker.ready), (lambda w: w.worker.snapshot), (lambda w: w.worker.status.fracture_count)


def measure_window(size, name: str, worker_kind: str, options: dict, seconds: float, warmup_s: float) -> dict:
    """The moving-camera row in a real GLFW window: ViewerWindow.run with a script that pans
    every frame; frame times are the intervals between frames (the window's whole loop)."""
    row = {"window": True}
    readers: list = []

    def script(window):
        ready, snapshot, fracture_count = readers
        while not ready(window):
            yield
        for length in (warmup_s, seconds):
            stamps, step0, events0 = [], snapshot(window).step, fracture_count(window)
            while not stamps or stamps[-1] - stamps[0] < length:
                stamps.append(time.perf_counter())
                window.camera.pan(1.0 if len(stamps) % 2 else -1.0, 0.0)
                yield
        elapsed, gaps, snap = stamps[-1] - stamps[0], 1e3 * np.diff(stamps), snapshot(window)
        row.update(triangles=snap.tri_count, seconds=elapsed, fps=(len(stamps) - 1) / elapsed,
                   steps_per_s=(snap.step - step0) / elapsed, events=fracture_count(window) - events0,
                   frame_ms_median=float(np.median(gaps)), frame_ms_p95=float(np.percentile(gaps, 95)),
                   load_average_1min=os.getloadavg()[0], gl_renderer=window.ctx.info["GL_RENDERER"])
        window.close()
        yield

    window, *found = open_window(size, name, worker_kind, options, script)
    readers.extend(found)
    window.run()
    return row


def goal_rows(running: list) -> list:
    """The goal's table: each scenario and layer with the camera moving, before (the baseline's
    window loop, when measured) and now (the process worker), beside the steps per second of the
    simulation alone."""
    rows = []
    for now in (r for r in running if r["worker"] == "process" and r["camera"] == "moving"):
        then = next((b for b in running if b["worker"] == BEFORE and b["scenario"] == now["scenario"]
                     and b["overlays"] == now["overlays"]), {})
        alone = next((r for r in running if r["worker"] == "process" and r["camera"] == "none"
                      and r["scenario"] == now["scenario"]), {})
        rows.append({"scenario": now["scenario"], "triangles": now["triangles"],
                     "layers": "overlays" if now["overlays"] else "textures", "fps_before": then.get("fps"),
                     "fps_now": now["fps"], "steps_before": then.get("steps_per_s"), "steps_now": now["steps_per_s"],
                     "steps_alone": alone.get("steps_per_s"), "goal_met": now["fps"] >= GOAL["fps"]})
    return rows


GOAL_COLUMNS = [("scenario", "scenario", ""), ("triangles", "triangles", "d"), ("layers", "layers", ""),
                ("fps_before", "fps before", ".1f"), ("fps_now", "fps now", ".1f"),
                ("steps_before", "steps/s before", ".2f"), ("steps_now", "steps/s now", ".2f"),
                ("steps_alone", "steps/s alone", ".2f"), ("goal_met", ">= 30 fps", "")]


def versions(ctx) -> dict:
    """The renderer's and moderngl's versions (the commit measured is the machine's record's)."""
    import moderngl

    return {"gl_renderer": ctx.info["GL_RENDERER"], "gl_version": ctx.info["GL_VERSION"],
            "moderngl": moderngl.__version__}


def measure_all_running(args, names, size, seconds: float, warmup_s: float, repeat: int) -> tuple:
    """(headless rows, window rows, the baseline's commit or None) of the running cases."""
    cameras, layers = args.cameras.split(","), args.layers.split(",")
    with tempfile.TemporaryDirectory(prefix="warp-paper-before-") as tmp:
        before = None
        if args.before:
            from bench.viewer_before import old_package

            before = old_package(args.before, Path(tmp) / "package")
        old_path = None if before is None else before[0]
        cases = running_cases(names, args.workers.split(","), cameras, layers, before=before is not None)
        running = running_rows(size, cases, seconds, warmup_s, repeat, old_path=old_path)
        in_window = []
        if args.window:
            with xvfb_display():  # the window's own worker only: the thread rows above show the difference
                cases = running_cases(names, ["process"], cameras, layers, window=True, before=before is not None)
                in_window = running_rows(size, cases, seconds, warmup_s, repeat, window=True, old_path=old_path)
    return running, in_window, None if before is None else before[1]


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats, shorter runs")
    parser.add_argument("--size", default="960x720", help="framebuffer WIDTHxHEIGHT (the window's default)")
    parser.add_argument("--triangles", default=",".join(map(str, TRIANGLES)),
                        help="rendering-alone sizes (comma list; 'none' for no rendering-alone rows)")
    parser.add_argument("--running", default=",".join(RUNNING),
                        help=f"running scenarios ({', '.join(RUNNING)}; 'none')")
    parser.add_argument("--workers", default="process,thread", help="simulation workers (process, thread)")
    parser.add_argument("--cameras", default=",".join(CAMERAS),
                        help="running cases: none (the simulation alone), still, moving")
    parser.add_argument("--layers", default=",".join(LAYERS), help="running cases: textures, overlays")
    parser.add_argument("--seconds", type=float, default=20.0, help="measured seconds per running row")
    parser.add_argument("--repeat", type=int, default=3, help="passes per running row (the median is kept)")
    parser.add_argument("--window", action="store_true",
                        help="also measure the process worker in a real GLFW window (Xvfb if no display)")
    parser.add_argument("--before", metavar="REV", help="also measure revision REV's window (the baseline)")
    parser.add_argument("--row", help=argparse.SUPPRESS)  # one running pass (run_row runs it)
    parser.add_argument("--warmup", type=float, default=5.0, help=argparse.SUPPRESS)
    add_results_option(parser)
    args = parser.parse_args(argv)
    size = tuple(int(v) for v in args.size.lower().split("x"))
    if args.row:
        return row(args.row, size, args.seconds, args.warmup, args.window)
    names = [] if args.running == "none" else args.running.split(",")
    seconds, warmup_s, repeat = (6.0, 2.0, 1) if args.quick else (args.seconds, args.warmup, args.repeat)
    from warp_paper.viewer.gpu import headless_context

    ctx = headless_context()
    started = time.perf_counter()
    sizes = [] if args.triangles == "none" else [int(float(t)) for t in args.triangles.split(",")]
    rows = [measure(ctx, size, t, args.quick) for t in sizes]
    table = print_table(rows, [("triangles", "triangles", "d"), ("crack_edges", "crack edges", "d"),
                               ("fps_textures", "fps (textures)", ".1f"), ("ms_textures", "ms/frame", ".1f"),
                               ("fps_overlays", "fps (+ all overlays)", ".1f"), ("ms_overlays", "ms/frame", ".1f"),
                               ("strips_ms", "strips ms", ".2f")]) if rows else ""
    running, in_window, before_commit = measure_all_running(args, names, size, seconds, warmup_s, repeat)
    goal, goal_window = goal_rows(running), goal_rows(in_window)
    tables = [("Goal: 2e4 triangles, the simulation running, the camera moving (every frame drawn), headless (EGL)",
               print_table(goal, GOAL_COLUMNS) if goal else ""),
              ("Goal, in a GLFW window under Xvfb (GLX)",
               print_table(goal_window, GOAL_COLUMNS) if goal_window else ""),
              ("Rendering alone", table),
              ("With the simulation running (headless, EGL)", print_table(running, RUNNING_COLUMNS) if running else ""),
              ("With the simulation running, in a GLFW window under Xvfb (GLX)",
               print_table(in_window, RUNNING_COLUMNS) if in_window else "")]
    payload = {"machine": machine("cpu"), **versions(ctx), "load_average_1min": os.getloadavg()[0],  # a shared machine
               "before_commit": before_commit,
               "lp_num_threads": os.environ.get("LP_NUM_THREADS"),
               "running_lp_num_threads": sorted({str(r.get("lp_num_threads")) for r in running + in_window}),
               "size": list(size), "goal": GOAL, "rows": rows, "running": running, "window": in_window,
               "goal_rows": goal, "goal_rows_window": goal_window, "command": " ".join(sys.argv),
               "seconds": time.perf_counter() - started}
    text = "\n\n".join([conditions(payload), *(f"## {title}\n\n{body}" for title, body in tables if body)])
    write_results("viewer_cpu", payload, text, results=args.results)


def conditions(payload: dict) -> str:
    """What the figures were measured on and beside: the commits, the renderer, the versions, and
    the machine's load (the CPU VM is shared, so the load of other work is part of the figure)."""
    loads = [r[k] for r in payload["running"] + payload["window"]
             for k in ("load_average_before", "load_average_1min") if r.get(k) is not None]
    load = f"{min(loads):.1f} to {max(loads):.1f}" if loads else "-"
    before = f"Before: commit {payload['before_commit']}; " if payload["before_commit"] else ""
    return (f"{before}{payload['gl_renderer']}, OpenGL {payload['gl_version']}, moderngl {payload['moderngl']}, "
            f"warp {payload['machine']['warp']}; {payload['size'][0]} x {payload['size'][1]} pixels. "
            f"The 1-minute load average around the running passes: {load} "
            f"(on {payload['machine']['cores']} cores, other work included).\n\n`{payload['command']}`")


if __name__ == "__main__":
    main()
