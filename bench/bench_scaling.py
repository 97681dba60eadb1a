"""Scaling: the exponent of time against size for each phase, fit on log-log from the latest
step and kernel results in the --results directory (step_DEVICE.json, kernels_DEVICE_float64.json);
a PNG plot when matplotlib is installed, written there too.

    python bench/bench_scaling.py [--device cpu|cuda] [--results DIR]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.common import add_results_option, print_table, write_results  # noqa: E402

PHASES = ["step_ms", "assemble_ms", "solve_ms", "kernels_ms", "rebuild_ms", "prepare_ms"]


def exponent(size, time_ms) -> float | None:
    size, time_ms = np.asarray(size, float), np.asarray(time_ms, float)
    ok = (time_ms > 0) & np.isfinite(time_ms)
    if ok.sum() < 2:
        return None
    return float(np.polyfit(np.log(size[ok]), np.log(time_ms[ok]), 1)[0])


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--quick", action="store_true", help="(no effect: reads existing results)")
    add_results_option(ap)
    args = ap.parse_args(argv)
    dev = args.device.split(":")[0]
    rows, series = [], {}
    step_file = args.results / f"step_{dev}.json"
    if step_file.exists():
        step = json.loads(step_file.read_text())["rows"]
        big = [r for r in step if r["triangles"] >= 1000]
        for phase in PHASES:
            pts = [(r["triangles"], r[phase]) for r in big if r.get(phase)]
            if pts:
                series[f"step/{phase}"] = pts
    kern_file = args.results / f"kernels_{dev}_float64.json"
    if kern_file.exists():
        for r in json.loads(kern_file.read_text())["rows"]:
            if r["triangles"] >= 1e4:
                series.setdefault(f"kernel/{r['kernel']}", []).append((r["triangles"], r["median_ms"]))
    for name, pts in series.items():
        e = exponent(*zip(*pts))
        rows.append({"series": name, "points": len(pts), "exponent": e})
    table = print_table(rows, [("series", "phase", ""), ("points", "sizes", "d"), ("exponent", "time ~ size^k", ".2f")])
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(7, 5))
        for name, pts in series.items():
            x, y = zip(*pts)
            ax.loglog(x, y, "o-", label=name)
        ax.set_xlabel("triangles")
        ax.set_ylabel("ms")
        ax.legend(fontsize=7)
        args.results.mkdir(parents=True, exist_ok=True)
        fig.savefig(args.results / f"scaling_{dev}.png", dpi=120)
        print(f"wrote {args.results / f'scaling_{dev}.png'}")
    except ImportError:
        print("matplotlib not installed: no plot")
    write_results(f"scaling_{dev}", {"rows": rows, "series": series}, table, results=args.results)


if __name__ == "__main__":
    main()
