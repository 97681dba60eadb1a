"""Measured device-to-device copy bandwidth (bytes read + written per second), the ceiling the
kernel benchmarks are compared with on a GPU."""

import json
import sys
from pathlib import Path

import warp as wp

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from bench.common import RESULTS, median_time  # noqa: E402

wp.init()
n = 1 << 28  # 2 GiB of float64
src = wp.full(n, 1.5, dtype=wp.float64, device="cuda")
dst = wp.zeros(n, dtype=wp.float64, device="cuda")
t = median_time(lambda: wp.copy(dst, src), repeat=20, warmup=3, sync=wp.synchronize)
gbps = 2 * 8 * n / t / 1e9
print(f"device copy: {gbps:.0f} GB/s ({wp.get_device('cuda').name})")
RESULTS.mkdir(exist_ok=True)
(RESULTS / "copy_bandwidth_cuda.json").write_text(json.dumps({"gpu": wp.get_device("cuda").name, "GB_per_s": gbps}))
