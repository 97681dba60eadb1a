"""Is the GPU analysis deterministic, and does it match the CPU? The per-node accumulation uses
float atomics, whose order varies on a GPU: this measures how much two GPU runs differ and how
far the GPU is from the CPU (float64), at 1e6 triangles."""

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from bench.common import RESULTS  # noqa: E402
from warp_paper import grid_mesh  # noqa: E402
from warp_paper.analysis import FractureAnalysis  # noqa: E402
from warp_paper.model import Material  # noqa: E402

mesh = grid_mesh(1.0, 1.0, 708, 708)
rng = np.random.default_rng(0)
u = rng.normal(size=mesh.node_position.shape) * 1e-4
mat = Material()
cpu = FractureAnalysis("cpu").evaluate(mesh.node_position, mesh.tri_nodes, u, mat, "truss")
gpu = FractureAnalysis("cuda")
a = gpu.evaluate(mesh.node_position, mesh.tri_nodes, u, mat, "truss")
b = gpu.evaluate(mesh.node_position, mesh.tri_nodes, u, mat, "truss")
out = {}
for key in ("node_force_tensile", "node_separation", "node_separation_value"):
    ga, gb, c = getattr(a, key), getattr(b, key), getattr(cpu, key)
    scale = np.abs(c).max()
    out[key] = {"gpu_runs_bitwise_equal": bool(np.array_equal(ga, gb)),
                "gpu_run_to_run_max_rel": float(np.abs(ga - gb).max() / scale),
                "gpu_vs_cpu_max_rel": float(np.abs(ga - c).max() / scale)}
print(json.dumps(out, indent=1))
(RESULTS / "determinism_cuda.json").write_text(json.dumps(out, indent=1))
