"""The cost of the load-displacement curves (warp_paper/simulation/curves.py, docs/method.md
section 23) against the step they follow.

For each size: the paper's scene (paper-fig1b: the bottom edge fixed, two loaded stretches of the
top edge; toughness out of reach so nothing tears) stepped once to warm up, then the median of

- curves: one step's region entry (record_curves: the reactions gathered at the fixed nodes, the
  regions' mean displacements and loads) on that step's record, as Run records it;
- remap: Regions.remapped through a real rebuild's NodeMap (a cut at a loaded top-edge node, so
  the load region gains a copy), beside Control.remapped of the control without its regions on
  the same map;
- step: a whole step.

    python bench/bench_curves.py [--triangles 1e4,2e5,1e6] [--device cpu|cuda] [--repeat 21] [--results DIR]
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from functools import partial
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.common import add_results_option, grid_side, machine, median_time, print_table, write_results  # noqa: E402


def measure(triangles: float, device: str, repeat: int) -> dict:
    import warp as wp

    from bench.bench_analysis import simulator
    from warp_paper.fracture.rebuild import copy_model, rebuild
    from warp_paper.model import FractureEvent
    from warp_paper.simulation.curves import record_curves

    n = grid_side(triangles)
    sim = simulator(n, "paper", device)  # the paper's scene, toughness out of reach
    sim.step()
    sync = wp.synchronize_device if device.startswith("cuda") else None
    record = sim.step()
    rest = sim.model.node_rest_position
    curves = median_time(partial(record_curves, record, rest), repeat=repeat, sync=sync)
    del record  # else each step below would first copy its analysis to the host
    regions = sim.control.regions
    loaded = regions.members(1)
    top = int(loaded[len(loaded) // 2])
    _, node_map = rebuild(copy_model(sim.model), [FractureEvent(top, (1.0, 0.0))])
    remap = median_time(lambda: regions.remapped(node_map), repeat=repeat)
    alone = replace(sim.control, regions=None)  # the control's own remap, without its regions
    control = median_time(lambda: alone.remapped(node_map), repeat=repeat)
    grown = regions.remapped(node_map)
    step = median_time(sim.step, repeat=max(3, repeat // 5), sync=sync)
    return {"grid": n, "triangles": sim.model.tri_count, "nodes": sim.model.node_count,
            "region_nodes": int(regions.node.size), "appended_nodes": int(node_map.node_source.shape[0]),
            "region_nodes_added": int(grown.node.size - regions.node.size), "curves_ms": 1e3 * curves,
            "remap_ms": 1e3 * remap, "control_remap_ms": 1e3 * control, "step_ms": 1e3 * step,
            "curves_of_step": curves / step}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--triangles", default="1e4,2e5,1e6")
    ap.add_argument("--quick", action="store_true", help="1e4 and 2e5 triangles only")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--repeat", type=int, default=21)
    add_results_option(ap)
    args = ap.parse_args(argv)
    sizes = "1e4,2e5" if args.quick else args.triangles
    rows = [measure(float(t), args.device, args.repeat) for t in sizes.split(",")]
    table = print_table(rows, [("triangles", "triangles", "d"), ("region_nodes", "region nodes", "d"),
                               ("curves_ms", "curves ms", ".3f"), ("remap_ms", "regions remap ms", ".3f"),
                               ("control_remap_ms", "control remap ms", ".3f"), ("step_ms", "step ms", ".1f"),
                               ("curves_of_step", "curves / step", ".3%")])
    dev = "cuda" if args.device.startswith("cuda") else "cpu"
    write_results(f"curves_{dev}", {"machine": machine(args.device), "repeat": args.repeat, "rows": rows}, table,
                  results=args.results)


if __name__ == "__main__":
    main()
