"""Determinism on the GPU: how much two runs of the analysis differ with atomic force sums and
with the fixed-order gather (run.deterministic), what the gather costs, and how far the GPU is
from the CPU (float64), at 1e6 triangles.

    python bench/gpu/determinism.py [--results DIR]
"""

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import warp as wp

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from bench.common import add_results_option, median_time, write_results  # noqa: E402
from warp_paper import grid_mesh  # noqa: E402
from warp_paper.fem.device import resolve_device  # noqa: E402
from warp_paper.fem.device_mesh import DeviceMesh  # noqa: E402
from warp_paper.fracture.analysis import FractureAnalysis  # noqa: E402
from warp_paper.model import Material  # noqa: E402

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
add_results_option(parser)
args = parser.parse_args()
mesh = grid_mesh(1.0, 1.0, 708, 708)
u = np.random.default_rng(0).normal(size=mesh.node_position.shape) * 1e-4
mat = Material()
cpu = FractureAnalysis(DeviceMesh(resolve_device("cpu"))).evaluate(mesh.node_position, mesh.tri_nodes, u, mat, "truss")
gpu = FractureAnalysis(DeviceMesh(resolve_device("cuda")))
out = {"triangles": mesh.tri_count, "gpu": wp.get_device("cuda").name}
for label, det in (("atomic", False), ("fixed_order", True)):
    run = lambda: gpu.evaluate(mesh.node_position, mesh.tri_nodes, u, mat, "truss", deterministic=det)  # noqa: E731
    a, b = run(), run()
    out[label] = {"evaluate_ms": 1e3 * median_time(run, repeat=9, warmup=2, sync=wp.synchronize)}
    for key in ("node_force_tensile", "node_separation"):
        ga, gb, c = getattr(a, key), getattr(b, key), getattr(cpu, key)
        scale = np.abs(c).max()
        out[label][key] = {"bitwise_equal_runs": bool(np.array_equal(ga, gb)),
                           "run_to_run_max_rel": float(np.abs(ga - gb).max() / scale),
                           "gpu_vs_cpu_max_rel": float(np.abs(ga - c).max() / scale)}
out["fixed_order_cost"] = out["fixed_order"]["evaluate_ms"] / out["atomic"]["evaluate_ms"] - 1.0
print(json.dumps(out, indent=1))
write_results("determinism_cuda", out, results=args.results)
