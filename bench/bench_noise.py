"""Torn-edge noise on this CPU: texels per second of the OpenCL kernels and of the NumPy reference,
and the time to bring the mask atlas up to date after a fracture event at 1000 crack edges.

    python bench/bench_noise.py [--quick]

Timings are medians after a warm-up call (which builds the OpenCL program); every OpenCL call ends
in a blocking read, so the clock stops after the device is done. The backends take turns round by
round and the speed-up is the median of per-round ratios, so load from other work on a shared CPU
biases neither. Writes bench/results/noise_cpu.json.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.common import add_results_option, machine, median_time, print_table, write_results  # noqa: E402

# The event scene: 10 cracks of 50 edge pairs (1000 crack edges), 1 cm edges, 1 mm texels (a 1 m
# sheet on a 1000-pixel view).
CRACKS, PAIRS, EDGE, TEXEL = 10, 50, 0.01, 1e-3


def crack_chain(crack: int, s: np.ndarray, first_node: int):
    """Paired crack edges along arc lengths s (the atlas reads only crack ids and arc lengths)."""
    from warp_paper.model import CrackEdges

    k = s.size - 1
    plus = np.stack([s[:-1], s[1:]], axis=1)
    nodes = first_node + np.arange(4 * k, dtype=np.int32).reshape(2 * k, 2)
    partner = np.concatenate([np.arange(k, 2 * k), np.arange(k)]).astype(np.int32)
    return CrackEdges(nodes, partner, np.full(2 * k, crack, np.int32), np.concatenate([plus, plus[:, ::-1]]))


def scene(pairs_per_crack: list):
    """CrackEdges of CRACKS cracks with the given number of edge pairs each."""
    from warp_paper.model import CrackEdges

    parts = [crack_chain(c, EDGE * np.arange(n + 1), 10_000 * c) for c, n in enumerate(pairs_per_crack)]
    return CrackEdges(*(np.concatenate([getattr(p, f) for p in parts]) for f in ("nodes", "partner", "crack", "arc")))


def interleaved(calls: dict, repeat: int) -> dict:
    """Median wall time [s] of each call, the calls taking turns round by round so that every
    backend sees the same background load (the CPU is shared), and the median per-round ratio
    of each call's time to the last one's (the NumPy reference). One warm-up round first."""
    for fn in calls.values():
        fn()
    times = {name: [] for name in calls}
    for _ in range(repeat):
        for name, fn in calls.items():
            start = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - start)
    reference = list(calls)[-1]
    return {name: (float(np.median(t)), float(np.median(np.array(times[reference]) / np.array(t))))
            for name, t in times.items()}


def throughput_rows(what: str, texels: int, calls: dict, repeat: int) -> list:
    return [{"what": what, "backend": name, "texels": texels, "ms": 1e3 * t, "texels_per_s": texels / t,
             "speedup": ratio} for name, (t, ratio) in interleaved(calls, repeat).items()]


def bench_noise(backends: dict, points: int, repeat: int) -> list:
    """Turbulence (n = 5) at random points: points per second per backend."""
    from warp_paper.kernels.texture.noise import NoiseSpec

    p = np.random.default_rng(0).uniform(-5.0, 5.0, (points, 2))
    spec = NoiseSpec("turbulence", 10.0, 1.0, 5, 0)
    calls = {name: (lambda b=b: b.eval_noise(p, spec)) for name, b in backends.items()}
    return throughput_rows("turbulence n=5 at points", points, calls, repeat)


def bench_mask(backends: dict, columns: int, repeat: int) -> list:
    """Torn-mask columns (default style at 1 mm texels: profile plus fibre turbulence): texels/s."""
    from warp_paper.texture.atlas import TornEdgeStyle, crack_noise_row

    spec = TornEdgeStyle(texel_world_size=TEXEL).mask_spec
    s = (np.arange(columns) + 0.5) * TEXEL
    row = crack_noise_row(np.arange(columns) % CRACKS)
    calls = {name: (lambda b=b: b.eval_torn_mask(s, row, spec)) for name, b in backends.items()}
    what = f"torn mask ({spec.rows} rows/side, profile n={spec.profile.octaves}, fibre n={spec.fibre.octaves})"
    return throughput_rows(what, columns * 2 * spec.rows, calls, repeat)


def bench_event(backends: dict, events: int) -> list:
    """Atlas update after one fracture event (one crack grows by one edge pair) at 1000 crack
    edges, and the per-frame strip geometry + texture coordinates for the same scene. The first
    event is the warm-up."""
    from warp_paper.texture.atlas import TornEdgeAtlas, TornEdgeStyle
    from warp_paper.texture.crack_geometry import crack_strips

    style = TornEdgeStyle(texel_world_size=TEXEL)
    rows = []
    for name, b in backends.items():
        atlas = TornEdgeAtlas(style, b)
        counts = [PAIRS] * CRACKS
        counts[0] -= 1
        atlas.update(scene(counts))
        # Events grow crack k % CRACKS by one pair; states are built before the clock starts.
        states = []
        for k in range(events + 1):
            counts[k % CRACKS] += 1
            states.append(scene(counts))
        times = []
        for edges in states:  # each state is new to the atlas, so each update does an event's work
            start = time.perf_counter()
            atlas.update(edges)
            times.append(time.perf_counter() - start)
        rows.append({"what": f"atlas update after an event ({states[0].count} crack edges)", "backend": name,
                     "ms": 1e3 * float(np.median(times[1:]))})
    edges = scene([PAIRS] * CRACKS)
    node_position = np.random.default_rng(1).uniform(0.0, 1.0, (int(edges.nodes.max()) + 1, 2))
    atlas = TornEdgeAtlas(style, next(iter(backends.values())))
    atlas.update(edges)
    t = median_time(lambda: atlas.texcoord(crack_strips(edges, node_position, style.half_width)), repeat=21)
    rows.append({"what": f"strips + texcoords per frame ({edges.count} crack edges)", "backend": "numpy",
                 "ms": 1e3 * t})
    return rows


def versions() -> dict:
    out = {}
    try:
        import pyopencl

        out["pyopencl"] = pyopencl.VERSION_TEXT
    except ImportError:
        out["pyopencl"] = None
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small sizes, few repeats")
    add_results_option(parser)
    args = parser.parse_args(argv)
    from warp_paper.errors import OpenCLUnavailable
    from warp_paper.kernels.texture.noise import NumpyNoise, noise_backend

    backends = {}
    try:
        backends["opencl float32"] = noise_backend("opencl", np.float32)
    except OpenCLUnavailable as e:
        print(f"OpenCL unavailable, NumPy only: {e}")
    backends["numpy"] = NumpyNoise()
    points, columns, repeat, events = (1 << 16, 2048, 5, 20) if args.quick else (1 << 19, 10000, 11, 60)
    rows = bench_noise(backends, points, repeat) + bench_mask(backends, columns, repeat) + bench_event(backends, events)
    table = print_table(rows, [("what", "what", ""), ("backend", "backend", ""), ("texels", "texels", "d"),
                               ("ms", "median ms", ".3f"), ("texels_per_s", "texels/s", ".3g"),
                               ("speedup", "x NumPy", ".1f")])
    ratios = {r["what"]: r["speedup"] for r in rows if r.get("backend") == "opencl float32" and "speedup" in r}
    # Other work on a shared CPU slows both backends; the load average says how much there was.
    info = {**machine("cpu"), **versions(), "load_average": os.getloadavg()}
    if "opencl float32" in backends:
        dev = backends["opencl float32"].device
        info["opencl_device"] = (f"{dev.name} ({dev.platform.name} {dev.platform.version}), "
                                 f"{dev.max_compute_units} units")
    payload = {"machine": info, "quick": args.quick, "rows": rows, "opencl_over_numpy": ratios,
               "goals": {"opencl_over_numpy": ">= 10", "event_update_ms": "< 2 at 1000 crack edges"}}
    write_results("noise_cpu", payload, table, results=args.results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
