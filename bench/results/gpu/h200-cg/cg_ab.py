"""A/B of warp-amg's CG loop, interleaved in one process: the old loop (an eager V-cycle before it,
two waits at the start) against the new, step by step on the paper's scene."""
import importlib.util, statistics, sys, time
from pathlib import Path
import numpy as np
import warp as wp
sys.path.insert(0, ".")
wp.init()
from bench.bench_analysis import simulator, tear_every_step
import warp_paper.solvers.amg as amg_pkg
spec = importlib.util.spec_from_file_location("warp_paper.solvers.amg.cg_old", Path(__file__).with_name("cg_old.py"))
old = importlib.util.module_from_spec(spec); sys.modules[spec.name] = old; spec.loader.exec_module(old)
for grid in [int(g) for g in sys.argv[1].split(",")]:
    for tears in (sys.argv[3].split(",") if len(sys.argv) > 3 else ("none", "every")):
        sim = simulator(grid, "paper", sys.argv[2] if len(sys.argv) > 2 else "cuda", "warp-amg")
        first = sim.step()
        if tears == "every":
            tear_every_step(sim, first)
        s = sim.solver
        variants = {"new": s.cg, "old": old.PreconditionedCG(s.device, s.cg.settings, s.stats)}
        times = {"new": [], "old": []}; its = {"new": [], "old": []}
        steps = int(sys.argv[4]) if len(sys.argv) > 4 else (24 if grid <= 317 else 8)
        for i in range(steps):
            name = ("new", "old")[i % 2]
            s.cg = variants[name]
            s.cg.drop_graph()  # the other loop's graph may have been captured on these arrays
            wp.synchronize_device(s.device)
            t0 = time.perf_counter(); rec = sim.step(); dt = time.perf_counter() - t0
            if i >= 2:
                times[name].append(1e3 * dt); its[name].append(s.stats.last_iterations)
        print(f"grid {grid} tears {tears}: " + ", ".join(
            f"{k} {statistics.median(v):.2f} ms (its {statistics.median(its[k])})" for k, v in times.items()), flush=True)
