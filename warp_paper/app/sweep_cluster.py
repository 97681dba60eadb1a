"""The sweep's runs on Dask distributed: each run is a ``warp-paper run`` subprocess started by a
worker, so a crash, a Warp error or a run that exits 1 or 2 is an exit code, never a lost worker.

Without a scheduler address the sweep starts a ``LocalCluster`` of N worker processes with one
thread each: one run at a time per worker, one Warp CPU run per core (the runs' BLAS and OpenMP
pools are held to one thread, so N runs use N cores). For a CUDA sweep (run.device 'cuda', or
unset on a machine with GPUs) the local workers are one per GPU by default and each run sees
only its worker's GPU (CUDA_VISIBLE_DEVICES). With ``--scheduler ADDRESS`` the runs go to that
cluster's workers, which must have warp-paper installed and see the sweep folder at the same path
(a shared file system); each worker is started with the GPU it should use, if any. A run is
killed when its worker closes, so an interrupted sweep leaves no run behind on a local cluster.
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import time
import uuid
from pathlib import Path
from typing import Iterator, Optional

from ..errors import InputError
from ..fem.device import names_any_gpu

__all__ = ["check_jobs", "local_gpus", "connect", "execute", "run_point", "run_env", "STDERR_TAIL_LINES"]

STDERR_TAIL_LINES = 20
"""How much of a run's stderr the results keep (the last lines, at most 4000 characters)."""

SINGLE_THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
"""Thread pools held to one thread per run (unless the user set them), so runs do not oversubscribe."""

WAIT_POLL_S = 1.0
"""How often a worker checks, while its run goes on, whether it is closing."""

SCHEDULER_TIMEOUT = "20s"
"""How long to try to reach ``--scheduler`` before giving up (exit 2)."""


def check_jobs(jobs: Optional[int], scheduler: Optional[str]) -> Optional[int]:
    """--jobs: at least 1, and only for the local cluster."""
    if jobs is not None and jobs < 1:
        raise InputError(f"--jobs must be >= 1, got {jobs}")
    if jobs is not None and scheduler:
        raise InputError("--jobs sizes the local cluster; with --scheduler the cluster's workers run the sweep")
    return jobs


def local_gpus(device: Optional[str]) -> list[str]:
    """The GPUs to hand to the local workers, one each: those visible when the runs' device is
    'cuda' or unset (a GPU when present); none for 'cpu' or a numbered device 'cuda:k' (every run
    then uses that device)."""
    if not names_any_gpu(device):
        return []
    visible = os.environ.get("CUDA_VISIBLE_DEVICES")
    if visible is not None:
        return [d.strip() for d in visible.split(",") if d.strip()]
    import warp as wp

    from warp_paper.kernels import types  # noqa: F401  (quiets Warp's start-up messages)

    return [str(k) for k in range(wp.get_cuda_device_count())]


def _cpu_count() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


@contextlib.contextmanager
def connect(scheduler: Optional[str], jobs: Optional[int], gpus: list[str], run_count: int):
    """A Dask client: of the scheduler at ``scheduler``, else of a new LocalCluster of ``jobs``
    workers (default one per GPU in ``gpus``, else one per core; never more than ``run_count``).
    An unreachable scheduler is an InputError."""
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            client = Client(scheduler, timeout=SCHEDULER_TIMEOUT)
        except (OSError, TimeoutError, ValueError) as exc:  # ValueError: not an address
            raise InputError(f"--scheduler {scheduler!r}: cannot reach it ({exc})") from None
        with client:
            yield client
        return
    workers = max(1, min(jobs or len(gpus) or _cpu_count(), run_count))
    # memory_limit=0: a run's memory is in its own process, which the worker's monitor does not see;
    # dashboard_address=":0": a free port, so that sweeps side by side do not collide.
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0",
                      memory_limit=0) as cluster, Client(cluster) as client:
        yield client


def execute(client, sweep_dir: Path, entries: list[dict], run_args: list[str], gpus: list[str]) -> Iterator[dict]:
    """Run every entry on ``client``'s workers; yields each run's result as it finishes."""
    from distributed import as_completed

    sweep_dir = Path(sweep_dir).resolve()
    token = uuid.uuid4().hex[:8]
    futures = {}
    for entry in entries:
        command = ["run", "--config", str(sweep_dir / entry["config"]), "--out", str(sweep_dir / entry["out"]),
                   "--overwrite", "--quiet", *run_args]
        future = client.submit(run_point, entry["id"], command, gpus, key=f"warp-paper-{entry['id']}-{token}",
                               pure=False)
        futures[future] = entry["id"]
    for future in as_completed(list(futures)):
        try:
            yield future.result()
        except Exception as exc:  # the task itself failed (a worker lost): a result without an exit code
            yield {"id": futures[future], "exit_code": None, "stderr_tail": f"{type(exc).__name__}: {exc}",
                   "wall_seconds": 0.0, "worker": None}
        finally:
            future.release()


def run_point(run_id: str, command: list[str], gpus: list[str]) -> dict:
    """On a worker: ``python -m warp_paper`` + ``command`` in a subprocess; its exit code, the tail
    of its stderr and its wall time. With ``gpus`` (local cluster), worker k uses gpus[k % len]."""
    worker = _worker_name()
    env = run_env(gpus, worker)
    start = time.perf_counter()
    try:
        proc = subprocess.Popen([sys.executable, "-m", "warp_paper", *command], env=env, stdin=subprocess.DEVNULL,
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, errors="replace")
    except OSError as exc:
        code, stderr = None, f"cannot start the run: {exc}"
    else:
        code, stderr = _wait(proc)
    tail = "\n".join(stderr.strip().splitlines()[-STDERR_TAIL_LINES:])[-4000:]
    return {"id": run_id, "exit_code": code, "stderr_tail": tail, "wall_seconds": time.perf_counter() - start,
            "worker": worker, "cuda_visible_devices": env.get("CUDA_VISIBLE_DEVICES")}


def _wait(proc: subprocess.Popen) -> tuple[int, str]:
    """The exit code and stderr of ``proc``; the run is killed when its worker closes (the sweep
    was interrupted or the cluster shut down), so that no run outlives its worker."""
    try:
        while True:
            try:
                stderr = proc.communicate(timeout=WAIT_POLL_S)[1]
                return proc.returncode, stderr
            except subprocess.TimeoutExpired:
                if _worker_closing():
                    proc.kill()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def run_env(gpus: list[str], worker) -> dict:
    """A run's environment: the worker's, thread pools at one thread unless set, and with ``gpus``
    the GPU of local worker k (named k by the LocalCluster): gpus[k % len(gpus)]."""
    env = dict(os.environ)
    for name in SINGLE_THREAD_ENV:
        env.setdefault(name, "1")
    if gpus and worker is not None:
        env["CUDA_VISIBLE_DEVICES"] = gpus[int(worker) % len(gpus)]
    return env


def _worker_closing() -> bool:
    from distributed import get_worker
    from distributed.core import Status

    try:
        return get_worker().status not in (Status.running, Status.paused)
    except ValueError:  # not on a worker
        return False


def _worker_name():
    try:
        from distributed import get_worker

        return get_worker().name
    except ValueError:  # not on a worker (called directly)
        return None
