"""Measured device-to-device copy bandwidth (bytes read + written per second), the ceiling the
kernel benchmarks are compared with on a GPU.

    python bench/gpu/copy_bandwidth.py [--results DIR]
"""

import argparse
import sys
from pathlib import Path

import warp as wp

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from bench.common import add_results_option, median_time, write_results  # noqa: E402

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
add_results_option(parser)
args = parser.parse_args()

wp.init()
n = 1 << 28  # 2 GiB of float64
src = wp.full(n, 1.5, dtype=wp.float64, device="cuda")
dst = wp.zeros(n, dtype=wp.float64, device="cuda")
t = median_time(lambda: wp.copy(dst, src), repeat=20, warmup=3, sync=wp.synchronize)
gbps = 2 * 8 * n / t / 1e9
print(f"device copy: {gbps:.0f} GB/s ({wp.get_device('cuda').name})")
write_results("copy_bandwidth_cuda", {"gpu": wp.get_device("cuda").name, "GB_per_s": gbps}, results=args.results)
