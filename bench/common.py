"""Shared benchmark helpers: machine description, warmed-up median timing, tables and JSON."""

from __future__ import annotations

import json
import math
import os
import platform
import resource
import statistics
import time
from pathlib import Path
from typing import Callable

RESULTS = Path(__file__).resolve().parent / "results"


def machine(device: str = "cpu") -> dict:
    """CPU model and cores (or the GPU name) and package versions, for the results header."""
    import numpy as np
    import warp as wp

    cpu = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    info = {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(), "numpy": np.__version__,
            "warp": wp.__version__, "device": device}
    if device.startswith("cuda"):
        wp.init()
        info["gpu"] = wp.get_device(device).name
    import scipy

    info["scipy"] = scipy.__version__
    return info


def grid_side(triangles: float) -> int:
    """Nodes per side of the one-diagonal square grid with about ``triangles`` triangles."""
    return max(2, int(round(math.sqrt(triangles / 2))) + 1)


def median_time(fn: Callable[[], object], repeat: int = 7, warmup: int = 1, sync: Callable | None = None,
                min_seconds: float = 0.0) -> float:
    """Median wall time of ``fn`` [s] after ``warmup`` calls; ``sync`` runs before reading the clock."""
    for _ in range(warmup):
        fn()
    if sync:
        sync()
    times = []
    start = time.perf_counter()
    while len(times) < repeat or (time.perf_counter() - start) < min_seconds:
        t0 = time.perf_counter()
        fn()
        if sync:
            sync()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def peak_rss_mb() -> float:
    """Peak resident memory of this process so far [MiB]."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def print_table(rows: list[dict], columns: list[tuple[str, str, str]]) -> str:
    """Print rows as a Markdown table; columns are (key, header, format). Returns the text."""
    head = "| " + " | ".join(h for _, h, _ in columns) + " |"
    sep = "| " + " | ".join("---" for _ in columns) + " |"
    lines = [head, sep]
    for r in rows:
        cells = []
        for key, _, fmt in columns:
            v = r.get(key)
            cells.append("-" if v is None else format(v, fmt) if fmt else str(v))
        lines.append("| " + " | ".join(cells) + " |")
    text = "\n".join(lines)
    print(text, flush=True)
    return text


def write_results(name: str, payload: dict, table: str | None = None) -> Path:
    """bench/results/NAME.json (and NAME.md with the table)."""
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / f"{name}.json"
    path.write_text(json.dumps(payload, indent=1))
    if table is not None:
        m = payload.get("machine", {})
        header = f"# {name}\n\nMachine: {m.get('gpu') or m.get('cpu')} ({m.get('cores')} cores), warp {m.get('warp')}, numpy {m.get('numpy')}\n\n"
        (RESULTS / f"{name}.md").write_text(header + table + "\n")
    print(f"wrote {path}")
    return path
