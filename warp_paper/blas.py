"""How many threads the host's BLAS and OpenMP pools use during a step (docs/method.md section 13.2).

A step's host linear algebra is vectors and small dense blocks: CG's dot products and axpys, the
rank update's eigendecomposition, CHOLMOD's triangular solves and updates. OpenBLAS splits such
calls over every core, and its threads then spin waiting for the next call, so on a small machine
the step takes both cores and runs no faster (at 2e4 triangles on two cores: 52 ms of wall time
and 103 ms of CPU time a step with the default pools, 45-49 ms and the same CPU time with one
thread), and a viewer rendering beside it loses the core. :func:`one_thread` limits every pool in
the process (NumPy's, SciPy's and CHOLMOD's OpenBLAS, OpenMP) to one thread for its block;
:func:`all_threads` gives a large factorisation inside it the threads the pools had before (its
dense blocks do pay: a supernodal factorisation of 2e5 DOFs, 1.36-1.42 s on two threads against
1.56-1.84 s on one).

The pools are found through threadpoolctl when the first block is entered (every library the step
uses is loaded by then: its solvers are made, and SciPy's linear algebra is imported first);
without threadpoolctl both blocks do nothing. The limit is the process's, as the pools are; a
block nested in one of the same limit costs nothing.
"""

from __future__ import annotations

import threading
from contextlib import contextmanager

__all__ = ["one_thread", "all_threads", "pool_threads"]

_lock = threading.Lock()
_controller = None  # threadpoolctl.ThreadpoolController, or False where threadpoolctl is missing
_threads = 1  # the largest pool's thread count when the controller was made
_limit = None  # the limit in force (the pools are the process's, so the limit is too), or None


def _get():
    """The process's ThreadpoolController (made once), or None without threadpoolctl."""
    global _controller, _threads
    with _lock:
        if _controller is None:
            try:
                from threadpoolctl import ThreadpoolController
            except ImportError:
                _controller = False
            else:
                import scipy.linalg  # noqa: F401  (SciPy's OpenBLAS: loaded with scipy.linalg, maybe later)

                _controller = ThreadpoolController()
                _threads = max([c.num_threads for c in _controller.lib_controllers] or [1])
    return _controller or None


@contextmanager
def _limited(threads: int):
    """Every pool at ``threads`` threads for the block (unless that limit is already in force)."""
    global _limit
    if _limit == threads:
        yield
        return
    controller = _get()
    if controller is None:
        yield
        return
    outer, _limit = _limit, threads
    try:
        with controller.limit(limits=threads):
            yield
    finally:
        _limit = outer


def one_thread():
    """A block in which the BLAS and OpenMP pools use one thread (module docstring)."""
    return _limited(1)


def all_threads():
    """A block in which the pools use the threads they had before any limit (for a factorisation
    inside a :func:`one_thread` block)."""
    _get()
    return _limited(_threads)


def pool_threads() -> int:
    """The threads of the largest pool when the pools were found (what :func:`all_threads` gives
    them); 1 without threadpoolctl."""
    return _threads if _get() is not None else 1
