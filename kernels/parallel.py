"""CPU launches cut into ranges that run on host threads at once.

Warp's CPU backend runs a launch on the thread that makes it. A launch over at least SPLIT_FROM
elements on the CPU is cut into PARTS ranges, each a launch of its own (the kernel adds its
range's first index to ``wp.tid()``); the calls into the compiled kernels release the GIL, so the
ranges run on a pool of host threads side by side. PARTS is fixed, not the machine's core count,
so that a kernel whose ranges accumulate into outputs of their own (summed in range order after)
gives the same bits on every machine; with a single core the ranges run one after another.
A GPU launch is never cut.
"""

from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor
from typing import Callable, Sequence

import warp as wp

__all__ = ["PARTS", "SPLIT_FROM", "ranges", "launch", "executor"]

PARTS = 2
"""Ranges of a cut launch (the development machine and CI have two cores)."""
SPLIT_FROM = 1 << 15
"""Elements from which a CPU launch is cut: at 2e4 triangles the hand-over to a thread and the
ranges' sums cost what the second core saves (bench/results/README.md)."""

_lock = threading.Lock()
_pool: ThreadPoolExecutor | None = None
_pool_pid: int | None = None


def ranges(device: wp.Device, dim: int) -> list[tuple[int, int]]:
    """The (first, count) ranges a launch of ``dim`` elements on ``device`` runs as: PARTS of them
    on the CPU from SPLIT_FROM elements, else the whole range."""
    if not device.is_cpu or dim < SPLIT_FROM:
        return [(0, dim)]
    bounds = [dim * k // PARTS for k in range(PARTS + 1)]
    return [(a, b - a) for a, b in zip(bounds[:-1], bounds[1:])]


def launch(kernel, device: wp.Device, parts: Sequence[tuple[int, int]],
           inputs_of: Callable[[int, int, int], list]) -> None:
    """Launch ``kernel`` once per range of ``parts`` (from :func:`ranges`), the k-th with the inputs
    ``inputs_of(k, first, count)`` and ``count`` threads; ranges after the first run on the pool
    while the calling thread runs the first, and all have finished on return."""
    if len(parts) == 1:
        first, count = parts[0]
        wp.launch(kernel, dim=count, inputs=inputs_of(0, first, count), device=device)
        return
    # Recorded here (argument packing needs the GIL), replayed on the threads
    commands = [wp.launch(kernel, dim=count, inputs=inputs_of(k, first, count), device=device, record_cmd=True)
                for k, (first, count) in enumerate(parts)]
    pool = executor()
    if pool is None:
        for command in commands:
            command.launch()
        return
    pending = [pool.submit(command.launch) for command in commands[1:]]
    commands[0].launch()
    for future in pending:
        future.result()


def executor() -> ThreadPoolExecutor | None:
    """The pool of PARTS - 1 threads (None on a single core), made anew in a forked child, whose
    parent's threads did not come along."""
    global _pool, _pool_pid
    with _lock:
        if _pool_pid != os.getpid():
            cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
            workers = min(PARTS, cores) - 1
            _pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="warp-paper-cpu") if workers else None
            _pool_pid = os.getpid()
        return _pool
