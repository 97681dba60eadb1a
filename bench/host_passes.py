"""What one O(N) host pass of a step costs on this machine: the (N, 2) float64 sum that paper mode's
advance makes (x + u into a new array), into a freshly allocated array and into one reused, at
node counts up to a million (grid 708's 5e5 nodes included), beside the memory's settings that
decide whether a fresh array pays page faults (transparent huge pages, glibc's malloc tunables,
NumPy's huge-page advice).

A fresh array that costs several times a reused one means the pass pays first-touch page faults
(the allocator returned the memory to the kernel between steps), not memory bandwidth.

    python bench/host_passes.py [--nodes 1e5,5e5,1e6] [--results DIR]
"""

import argparse
import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from bench.common import add_results_option, machine, median_time, write_results  # noqa: E402


def read(path: str) -> str:
    """A settings file's text, '-' where the machine has none."""
    try:
        return Path(path).read_text().strip()
    except OSError:
        return "-"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--nodes", default="1e5,5e5,1e6", help="comma-separated node counts")
    add_results_option(parser)
    args = parser.parse_args()
    settings = {"transparent_hugepage": read("/sys/kernel/mm/transparent_hugepage/enabled"),
                "GLIBC_TUNABLES": os.environ.get("GLIBC_TUNABLES", "-"),
                "NUMPY_MADVISE_HUGEPAGE": os.environ.get("NUMPY_MADVISE_HUGEPAGE", "-")}
    rng = np.random.default_rng(0)
    rows = []
    for n in (int(float(s)) for s in args.nodes.split(",")):
        x, u = rng.random((n, 2)), rng.random((n, 2))
        reused = np.empty((n, 2))

        def fresh():
            out = np.empty((n, 2))
            np.add(x, u, out=out)

        t_fresh = median_time(fresh, repeat=30, warmup=3)
        t_reused = median_time(lambda: np.add(x, u, out=reused), repeat=30, warmup=3)
        rows.append({"nodes": n, "fresh_ms": 1e3 * t_fresh, "reused_ms": 1e3 * t_reused,
                     "ratio": t_fresh / t_reused, "reused_GB_per_s": 3 * 16 * n / t_reused / 1e9})
        print(f"{n:>9} nodes: fresh {1e3 * t_fresh:.3f} ms, reused {1e3 * t_reused:.3f} ms "
              f"({t_fresh / t_reused:.2f}x)")
    print(", ".join(f"{k} {v}" for k, v in settings.items()))
    write_results("host_passes", {"machine": machine(), "settings": settings, "rows": rows}, results=args.results)


if __name__ == "__main__":
    main()
