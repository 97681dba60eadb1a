"""Shared benchmark helpers: machine description, warmed-up median timing, tables and JSON.

Every benchmark imports this module first, so Warp starts quietly (warp_paper.app.warp_init)."""

from __future__ import annotations

import json
import math
import os
import platform
import resource
import select
import statistics
import subprocess
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Callable

from warp_paper.app.warp_init import init_warp

init_warp()

DEFAULT_RESULTS = Path("bench-results")
"""Where a benchmark writes unless told otherwise: ./bench-results/ in the current directory. The
results the repository keeps (bench/results/) are written only when named: --results bench/results."""


def add_results_option(parser) -> None:
    """The --results DIR option every benchmark takes."""
    parser.add_argument("--results", type=Path, default=DEFAULT_RESULTS, metavar="DIR",
                        help="directory for the NAME.json / NAME.md results (default: ./bench-results; "
                             "--results bench/results replaces the repository's committed results)")


ROOT = Path(__file__).resolve().parent.parent


def source_revision() -> dict:
    """The commit measured ("commit") and whether the tracked files differed from it
    ("tree_modified"); empty where the sources are not a git checkout or git is missing."""

    def git(*args) -> str:
        try:
            out = subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True, timeout=30)
        except (OSError, subprocess.SubprocessError):
            return ""
        return out.stdout.strip() if out.returncode == 0 else ""

    commit = git("rev-parse", "HEAD")
    if not commit:
        return {}
    return {"commit": commit, "tree_modified": bool(git("status", "--porcelain", "--untracked-files=no"))}


def machine(device: str = "cpu") -> dict:
    """CPU model and cores (or the GPU name), package versions and the commit measured
    (:func:`source_revision`), for the results header."""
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
    info.update(source_revision())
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


def resident_mb() -> float:
    """Resident memory of this process now [MiB] (from /proc; the peak so far where it is missing)."""
    try:
        pages = int(Path("/proc/self/statm").read_text().split()[1])
    except (OSError, ValueError, IndexError):
        return peak_rss_mb()
    return pages * os.sysconf("SC_PAGE_SIZE") / 2 ** 20


class SizeMemory:
    """The memory of one size's work, in a process of its own (a child per size, so no other
    size's peak is in it): created once Python, NumPy and Warp are loaded, it keeps the resident
    memory then as the baseline; :meth:`row` gives the process's peak and the part of it above
    that baseline, which is the size's own (its kernels' loading included)."""

    def __init__(self):
        self.baseline_mb = resident_mb()

    def row(self, triangles: int) -> dict:
        peak = peak_rss_mb()
        own = max(peak - self.baseline_mb, 0.0)
        return {"peak_rss_mb": peak, "baseline_rss_mb": self.baseline_mb, "size_peak_mb": own,
                "bytes_per_triangle": peak * 2 ** 20 / triangles, "size_bytes_per_triangle": own * 2 ** 20 / triangles}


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


def write_results(name: str, payload: dict, table: str | None = None, *, results: Path) -> Path:
    """``results``/NAME.json (and NAME.md with the table); ``results`` is the --results directory."""
    results = Path(results)
    results.mkdir(parents=True, exist_ok=True)
    path = results / f"{name}.json"
    path.write_text(json.dumps(payload, indent=1))
    if table is not None:
        m = payload.get("machine", {})
        commit = m.get("commit")
        source = (f", commit {commit[:12]}{' with uncommitted changes' if m.get('tree_modified') else ''}"
                  if commit else "")
        header = (f"# {name}\n\nMachine: {m.get('gpu') or m.get('cpu')} ({m.get('cores')} cores), "
                  f"warp {m.get('warp')}, numpy {m.get('numpy')}{source}\n\n")
        (results / f"{name}.md").write_text(header + table + "\n")
    print(f"wrote {path}")
    return path


@contextmanager
def fresh_xvfb(screen: str = "800x600x24"):
    """The name (":N") of a fresh Xvfb of one ``screen`` (W x H x depth) on a free display number,
    stopped on exit (the window test and bench_viewer). -noreset: the server would otherwise reset
    when its last client leaves (a first window closing), and a window opened during that reset
    fails to connect."""
    read_end, write_end = os.pipe()
    proc = subprocess.Popen(["Xvfb", "-displayfd", str(write_end), "-screen", "0", screen, "-nolisten", "tcp",
                             "-noreset"],
                            pass_fds=(write_end,), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(write_end)
    try:
        ready, _, _ = select.select([read_end], [], [], 15.0)
        number = os.read(read_end, 64).decode().strip() if ready else ""
        if not number:
            raise RuntimeError(f"Xvfb reported no display number (exit status {proc.poll()})")
        yield f":{number}"
    finally:
        proc.terminate()
        proc.wait()
        os.close(read_end)  # only now: Xvfb exits when the reading end closes under it
