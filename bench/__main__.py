"""``python -m bench [NAME ...] [--quick] [--device cpu|cuda] [--results DIR]``, from the
repository's root: run benchmarks by name (default: all), each in turn; every one prints its
table and writes NAME.json / NAME.md to DIR (default ./bench-results; the repository's committed
results are replaced only when asked: --results bench/results)."""

import argparse
import importlib
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.common import add_results_option  # noqa: E402

NAMES = ["kernels", "solve", "solvers", "amg", "analysis", "step", "rebuild", "noise", "viewer", "curves", "scaling"]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(prog="python -m bench", description=__doc__)
    ap.add_argument("names", nargs="*", choices=NAMES + [[]], default=[], metavar="NAME",
                    help=f"any of {', '.join(NAMES)} (default: all)")
    ap.add_argument("--quick", action="store_true", help="a short pass (about a minute each)")
    ap.add_argument("--device", default="cpu")
    add_results_option(ap)
    args = ap.parse_args(argv)
    for name in args.names or NAMES:
        module = importlib.import_module(f"bench.bench_{name}")
        print(f"== {name}", flush=True)
        extra = ["--quick"] if args.quick else []
        if name not in ("rebuild", "noise", "viewer", "solvers"):
            extra += ["--device", args.device]
        module.main(extra + ["--results", str(args.results)])


if __name__ == "__main__":
    main()
