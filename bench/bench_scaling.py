"""Scaling: the exponent of time against size for each phase, fit on log-log from the latest
step and kernel results in the --results directory (step_DEVICE.json, kernels_DEVICE_float64.json);
a PNG plot (scaling_DEVICE.png) when matplotlib is installed (the plot extra), written there too.
--replot FILE draws the plot again from the series of an earlier scaling JSON, and writes only it.

Each series has its own colour and marker (step phases drawn solid, kernels dashed), and the
legend sits outside the axes, to their right, so it never covers a point.

    python bench/bench_scaling.py [--device cpu|cuda] [--results DIR] [--replot FILE]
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
MARKERS = "osD^vP<X>*hp"
"""One marker per series, with a colour of tab20 each (its ten hues, then their light shades)."""


def exponent(size, time_ms) -> float | None:
    size, time_ms = np.asarray(size, float), np.asarray(time_ms, float)
    ok = (time_ms > 0) & np.isfinite(time_ms)
    if ok.sum() < 2:
        return None
    return float(np.polyfit(np.log(size[ok]), np.log(time_ms[ok]), 1)[0])


def read_series(results: Path, dev: str) -> dict:
    """name -> [(triangles, ms), ...] from the step and kernel results in ``results``."""
    series = {}
    step_file = results / f"step_{dev}.json"
    if step_file.exists():
        step = json.loads(step_file.read_text())["rows"]
        big = [r for r in step if r["triangles"] >= 1000]
        for phase in PHASES:
            pts = [(r["triangles"], r[phase]) for r in big if r.get(phase)]
            if pts:
                series[f"step/{phase}"] = pts
    kern_file = results / f"kernels_{dev}_float64.json"
    if kern_file.exists():
        for r in json.loads(kern_file.read_text())["rows"]:
            if r["triangles"] >= 1e4:
                series.setdefault(f"kernel/{r['kernel']}", []).append((r["triangles"], r["median_ms"]))
    return series


def plot_series(series: dict, path: Path):
    """Draw ``series`` on log-log axes into ``path`` (PNG); returns the matplotlib Figure."""
    from matplotlib import colormaps
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 5.5), dpi=120, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    tab20 = colormaps["tab20"].colors
    colours = tab20[0::2] + tab20[1::2]  # ten distinct hues first, then their lighter shades
    for k, (name, pts) in enumerate(series.items()):
        x, y = zip(*pts)
        ax.loglog(x, y, "--" if name.startswith("kernel/") else "-", color=colours[k % len(colours)],
                  marker=MARKERS[k % len(MARKERS)], markersize=5, label=name)
    ax.set_xlabel("triangles")
    ax.set_ylabel("ms")
    ax.grid(True, which="major", alpha=0.3)
    fig.legend(loc="outside right upper", fontsize=8)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    return fig


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--quick", action="store_true", help="(no effect: reads existing results)")
    ap.add_argument("--replot", type=Path, metavar="FILE",
                    help="draw the plot from the series of this scaling JSON (e.g. bench/results/scaling_cpu.json) "
                         "into --results, and write nothing else")
    add_results_option(ap)
    args = ap.parse_args(argv)
    dev = args.device.split(":")[0]
    png = args.results / f"scaling_{dev}.png"
    if args.replot is not None:
        plot_series(json.loads(args.replot.read_text())["series"], png)
        print(f"wrote {png}")
        return
    series = read_series(args.results, dev)
    rows = [{"series": name, "points": len(pts), "exponent": exponent(*zip(*pts))} for name, pts in series.items()]
    table = print_table(rows, [("series", "phase", ""), ("points", "sizes", "d"), ("exponent", "time ~ size^k", ".2f")])
    try:
        plot_series(series, png)
        print(f"wrote {png}")
    except ImportError:
        print("matplotlib not installed (pip install 'warp-paper[plot]'): no plot")
    write_results(f"scaling_{dev}", {"rows": rows, "series": series}, table, results=args.results)


if __name__ == "__main__":
    main()
