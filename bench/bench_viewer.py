"""Viewer frame rate, headless (EGL; Mesa llvmpipe on a CPU-only machine), at 1e3, 1e4 and 1e5
triangles with textures: paper grain and the torn edges of an open crack. Goal: 30 fps at 1e4.

A frame is what the window does per drawn frame: build the torn-edge strips at the new
positions, upload positions, draw, and wait for the GPU (ctx.finish). Columns: "textures" draws
the sheet with grain and torn edges; "overlays" adds the wireframe, stress map with legend,
separation glyphs and node markers.

    python bench/bench_viewer.py [--quick] [--size 960x720] [--triangles 1000,10000,100000]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.common import add_results_option, grid_side, machine, median_time, print_table, write_results  # noqa: E402

TRIANGLES = [1_000, 10_000, 100_000]
GOAL = {"triangles": 10_000, "fps": 30.0}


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


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats")
    parser.add_argument("--size", default="960x720", help="framebuffer WIDTHxHEIGHT")
    parser.add_argument("--triangles", default=",".join(map(str, TRIANGLES)))
    add_results_option(parser)
    args = parser.parse_args(argv)
    size = tuple(int(v) for v in args.size.lower().split("x"))
    from warp_paper.viewer.gpu import headless_context

    ctx = headless_context()
    started = time.perf_counter()
    rows = [measure(ctx, size, int(t), args.quick) for t in args.triangles.split(",")]
    table = print_table(rows, [("triangles", "triangles", "d"), ("crack_edges", "crack edges", "d"),
                               ("fps_textures", "fps (textures)", ".1f"), ("ms_textures", "ms/frame", ".1f"),
                               ("fps_overlays", "fps (+ all overlays)", ".1f"), ("ms_overlays", "ms/frame", ".1f"),
                               ("strips_ms", "strips ms", ".2f")])
    payload = {"machine": machine("cpu"), "load_average_1min": os.getloadavg()[0],  # a shared machine
               "gl_renderer": ctx.info["GL_RENDERER"],
               "gl_version": ctx.info["GL_VERSION"], "size": list(size), "goal": GOAL, "rows": rows,
               "seconds": time.perf_counter() - started}
    write_results("viewer_cpu", payload, table, results=args.results)


if __name__ == "__main__":
    main()
