"""The per-step finiteness check (kernels/fracture/finite.py) against the analysis and the step it guards.

For each size: the paper's scene (paper-fig1b, toughness out of reach so nothing tears) stepped
once to warm up, then the median of the check alone on that step's analysis (as the step runs
it, and with the Warp kernel forced, which is the GPU's way), of the analysis (evaluate) alone,
and of a whole step (the check included).

    python bench/bench_finite.py [--triangles 2e5,1e6] [--device cpu|cuda] [--repeat 21]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.common import add_results_option, grid_side, machine, median_time, print_table, write_results  # noqa: E402


def measure(triangles: float, device: str, repeat: int) -> dict:
    import warp as wp

    from bench.bench_analysis import simulator
    from warp_paper.kernels.fracture import finite

    n = grid_side(triangles)
    sim = simulator(n, "paper", device)  # the paper's scene, toughness out of reach
    sim.step()
    model, an, dev = sim.model, sim.analysis, sim.device
    x, u = sim.state.node_position, sim.state.node_displacement
    result = an.evaluate(x, model.tri_nodes, u, model.material, "truss")
    fields = {f: result.device_array(f) for f in finite.FIELDS}
    sync = wp.synchronize_device if device.startswith("cuda") else None
    check = median_time(lambda: finite.first_nonfinite_rows(fields, dev), repeat=repeat, sync=sync)
    kernel = median_time(lambda: finite.first_nonfinite_rows(fields, dev, kernel=True), repeat=repeat,
                         sync=sync)
    del result  # else each evaluate below would first copy it to the host (AnalysisResult.materialize)
    evaluate = median_time(lambda: an.evaluate(x, model.tri_nodes, u, model.material, "truss"), repeat=repeat,
                           sync=sync)
    step = median_time(sim.step, repeat=max(3, repeat // 3), sync=sync)
    return {"grid": n, "triangles": model.tri_count, "nodes": model.node_count, "check_ms": 1e3 * check,
            "kernel_ms": 1e3 * kernel, "evaluate_ms": 1e3 * evaluate, "step_ms": 1e3 * step,
            "check_of_step": check / step}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--triangles", default="2e5,1e6")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--repeat", type=int, default=21)
    add_results_option(ap)
    args = ap.parse_args(argv)
    rows = [measure(float(t), args.device, args.repeat) for t in args.triangles.split(",")]
    table = print_table(rows, [("triangles", "triangles", "d"), ("check_ms", "check ms", ".3f"),
                               ("kernel_ms", "Warp kernel ms", ".3f"),
                               ("evaluate_ms", "analysis ms", ".2f"), ("step_ms", "step ms", ".1f"),
                               ("check_of_step", "check / step", ".2%")])
    dev = "cuda" if args.device.startswith("cuda") else "cpu"
    write_results(f"finite_{dev}", {"machine": machine(args.device), "repeat": args.repeat, "rows": rows}, table,
                  results=args.results)


if __name__ == "__main__":
    main()
