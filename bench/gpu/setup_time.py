"""warp-amg's set-up of the paper scene's first system, timed twice in one process, and the level
sizes it made (the set-up runs PyAMG on the host; the device holds the levels).

    python bench/gpu/setup_time.py GRID LABEL      # e.g. 708 new
"""

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from bench.bench_analysis import simulator  # noqa: E402

grid, label = int(sys.argv[1]), sys.argv[2]
sim = simulator(grid, "paper", "cuda", "warp-amg")
system = sim.next_system()
seconds = []
for _ in range(2):
    t0 = time.perf_counter()
    sim.solver.set_up(system)
    seconds.append(time.perf_counter() - t0)
print(label, grid, "set-up s", [round(s, 2) for s in seconds], "levels", sim.solver.hierarchy.sizes, flush=True)
