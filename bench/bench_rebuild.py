"""Time per fracture event of the mesh rebuild (docs/method.md section 7) against mesh size.

    python bench/bench_rebuild.py [--quick] [--out PATH]

Grid meshes of about 1e3, 1e4, 1e5 and 1e6 triangles (the paper's one-diagonal grid). On each,
cracks start at random interior nodes in random directions and are followed tip by tip, one
event per ``rebuild`` call (as a simulation step makes them), each crack on a fresh copy of the
mesh. The figure is the median wall time of one call (the first event of a crack cuts both ways,
the others from the tip) in the fastest of several replays of the same cracks, as the machine's
other load only ever adds time; the topology build (done once, on the first rebuild) is reported
separately. The goal is <= 100 us per event and flat: the cost of an event must not grow with the
mesh. Prints a table and writes ``bench/results/rebuild_cpu.json`` and ``.md``. Never part of
the test suite.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.common import add_results_option, grid_side, machine, print_table, write_results  # noqa: E402
from warp_paper.fracture.rebuild import copy_model, rebuild, validate
from warp_paper.mesh import grid_mesh
from warp_paper.model import FractureEvent, Model

SIZES = (1_000, 10_000, 100_000, 1_000_000)


def grid_for(triangles: int) -> Model:
    """A unit-square one-diagonal grid with about ``triangles`` triangles (2 (n - 1)^2)."""
    n = grid_side(triangles)
    return Model.from_mesh(grid_mesh(1.0, 1.0, n, n))


def tip_along(model: Model, crack: int, direction: np.ndarray) -> int:
    """The node of crack ``crack`` farthest along ``direction`` (outside the timed region)."""
    ce = model.crack_edges
    nodes = np.unique(ce.nodes[ce.crack == crack])
    return int(nodes[np.argmax(model.node_rest_position[nodes] @ direction)])


def record_chains(base: Model, chains: int, chain_length: int, seed: int) -> list:
    """Crack paths to replay: each a list of events, grown tip by tip on a fresh copy of ``base``."""
    rng = np.random.default_rng(seed)
    paths = []
    for _ in range(chains):
        model = copy_model(base)
        start = rng.uniform(0.3, 0.7, 2)
        node = int(np.argmin(((model.node_rest_position - start) ** 2).sum(axis=1)))
        angle = rng.uniform(0.0, 2.0 * np.pi)
        path = []
        for _ in range(chain_length):
            direction = np.array([np.cos(angle), np.sin(angle)])
            path.append(FractureEvent(node, (-direction[1], direction[0])))
            model, node_map = rebuild(model, path[-1:])
            if node_map.skipped_events:
                break
            node = tip_along(model, int(model.crack_edges.crack[-1]), direction)
            angle += rng.normal(0.0, 0.2)
        paths.append(path)
    validate(model)
    return paths


def time_paths(base: Model, paths: list) -> np.ndarray:
    """Wall time [s] of each event's rebuild call, every path replayed on a fresh copy of ``base``."""
    times = []
    for path in paths:
        model = copy_model(base)
        for e in path:
            t0 = time.perf_counter()
            model, _ = rebuild(model, [e])
            times.append(time.perf_counter() - t0)
    return np.array(times)


def run_size(triangles: int, chains: int, chain_length: int, repeats: int, seed: int = 0) -> dict:
    """Median time per event over ``repeats`` replays of the same cracks (the fastest replay is
    the figure: the machine's other load only ever adds time)."""
    base = grid_for(triangles)
    initial = base.tri_count
    t0 = time.perf_counter()
    base, _ = rebuild(base, [])  # builds the topology, cuts nothing
    build = time.perf_counter() - t0
    paths = record_chains(base, chains, chain_length, seed)
    time_paths(base, paths[:5])  # warm-up
    replays = [time_paths(base, paths) for _ in range(repeats)]
    best = min(replays, key=np.median)
    return {"triangles_initial": initial, "events": int(best.size), "topology_build_s": build,
            "event_median_us": float(np.median(best) * 1e6), "event_p90_us": float(np.percentile(best, 90) * 1e6),
            "event_median_us_per_replay": [float(np.median(r) * 1e6) for r in replays]}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer events, sizes up to 1e5")
    add_results_option(parser)
    args = parser.parse_args(argv)
    sizes = SIZES[:3] if args.quick else SIZES
    chains, length, repeats = (10, 8, 2) if args.quick else (60, 8, 5)
    rows = []
    for size in sizes:
        r = run_size(size, chains, length, repeats)
        r["triangles"] = size
        rows.append(r)
        print(f"  {size:.0e} triangles done", file=sys.stderr, flush=True)
    table = print_table(rows, [("triangles", "triangles", ".0e"), ("topology_build_s", "build s", ".3f"),
                               ("events", "events", "d"), ("event_median_us", "median us", ".1f"),
                               ("event_p90_us", "p90 us", ".1f")])
    ratio = rows[-1]["event_median_us"] / rows[0]["event_median_us"]
    print(f"largest / smallest median: {ratio:.2f}")
    write_results("rebuild_cpu", {"machine": machine(), "quick": args.quick, "results": rows, "flatness_ratio": ratio},
                  table, results=args.results)


if __name__ == "__main__":
    main()
