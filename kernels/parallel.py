"""CPU launches cut into ranges that run on host threads at once.

Warp's CPU backend runs a launch on the thread that makes it. A launch over at least SPLIT_FROM
elements on the CPU is cut into PARTS ranges, each a launch of its own (the kernel adds its
range's first index to ``wp.tid()``); the calls into the compiled kernels release the GIL, so the
ranges run on a pool of host threads side by side. PARTS is fixed, not the machine's core count,
so that a kernel whose ranges accumulate into outputs of their own (summed in range order after)
gives the same bits on every machine; with a single core the ranges run one after another.
A GPU launch is never cut.

Host passes over per-node rows (NumPy adds and copies of a step on a large mesh) are cut the same
way by :func:`host_rows`, over as many of the host's cores as HOST_PARTS allows: an elementwise
pass gives the same bits however its rows are cut, so their count may follow the machine.
"""

from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor
from typing import Callable, Sequence

import warp as wp

__all__ = ["PARTS", "SPLIT_FROM", "HOST_PARTS", "HOST_SPLIT_FROM", "ranges", "launch", "executor", "host_rows",
           "host_executor"]

PARTS = 2
"""Ranges of a cut launch (the development machine and CI have two cores)."""
SPLIT_FROM = 1 << 15
"""Elements from which a CPU launch is cut: at 2e4 triangles the hand-over to a thread and the
ranges' sums cost what the second core saves (bench/results/README.md)."""

HOST_PARTS = 8
"""At most this many ranges of a host pass: the memory bandwidth of a few cores is about all there is."""
HOST_SPLIT_FROM = 1 << 17
"""Rows from which a host pass is cut (grid 317's 1e5 nodes and up)."""

_lock = threading.Lock()
_pool: ThreadPoolExecutor | None = None
_pool_pid: int | None = None
_host_pool: ThreadPoolExecutor | None = None
_host_workers = 0
_host_pool_pid: int | None = None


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


def host_rows(pass_: Callable[[int, int], object], rows: int) -> None:
    """``pass_(first, end)`` over ranges of ``rows`` rows that cover them, side by side on the host's
    cores from HOST_SPLIT_FROM rows (at most HOST_PARTS ranges; the calling thread runs the first),
    else once over all of them; all have finished on return, also when one raised (the first
    error is raised then). For elementwise NumPy passes, which release the GIL while they run and
    give the same bits however the rows are cut. Not to be called from inside a pass (the pool's
    threads would wait on themselves)."""
    pool, workers = host_executor()
    parts = 1 if pool is None or rows < HOST_SPLIT_FROM else workers + 1
    if parts == 1:
        pass_(0, rows)
        return
    bounds = [rows * k // parts for k in range(parts + 1)]
    pending = [pool.submit(pass_, a, b) for a, b in zip(bounds[1:-1], bounds[2:])]
    try:
        pass_(bounds[0], bounds[1])
    finally:  # every range has ended before an error goes up (none still writes the caller's arrays)
        errors = [future.exception() for future in pending]
    for error in errors:
        if error is not None:
            raise error


def host_executor() -> tuple:
    """(the pool of host_rows' ranges after the first, its thread count): min(HOST_PARTS, cores) - 1
    threads, None on a single core; made anew in a forked child."""
    global _host_pool, _host_workers, _host_pool_pid
    with _lock:
        if _host_pool_pid != os.getpid():
            cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
            _host_workers = min(HOST_PARTS, cores) - 1
            _host_pool = (ThreadPoolExecutor(max_workers=_host_workers, thread_name_prefix="warp-paper-host")
                          if _host_workers else None)
            _host_pool_pid = os.getpid()
        return _host_pool, _host_workers
