"""A step's host BLAS runs on one thread (warp_paper/blas.py, docs/method.md section 13.2)."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest
from threadpoolctl import threadpool_info, threadpool_limits

from tests.helpers import make_scenario
from warp_paper import blas


def _counts() -> list[int]:
    """The thread count of every BLAS / OpenMP pool loaded in the process."""
    return [lib["num_threads"] for lib in threadpool_info()]


@pytest.fixture
def two_threads():
    """Every pool at two threads for the test (the default on the CI's two cores)."""
    blas.pool_threads()  # the pools are found before the limit, with their own counts
    with threadpool_limits(limits=2):
        yield


def test_one_thread_limits_every_pool_and_restores_them(two_threads):
    assert set(_counts()) == {2}
    with blas.one_thread():
        assert set(_counts()) == {1}
        with blas.one_thread():  # nested: still one
            assert set(_counts()) == {1}
        assert set(_counts()) == {1}
    assert set(_counts()) == {2}


def test_all_threads_gives_the_pools_back_inside_one_thread(two_threads):
    with blas.one_thread():
        with blas.all_threads():
            assert set(_counts()) == {blas.pool_threads()}
        assert set(_counts()) == {1}


def test_a_step_solves_on_one_thread(two_threads):
    """Inside Simulator.step the solver sees one thread in every pool; after it, two again."""
    sim = make_scenario("pull-apart", "mesh.grid=8").simulator()
    seen = []
    inner = sim.solver.solve

    def solve(system):
        seen.append(_counts())
        return inner(system)

    sim.solver.solve = solve
    for _ in range(3):
        sim.step()
    assert seen and all(set(c) == {1} for c in seen)
    assert set(_counts()) == {2}


def test_a_step_is_the_same_whatever_the_pools_had():
    """The step's bits do not depend on the threads the process's pools were set to."""
    runs = []
    for threads in (1, 2):
        with threadpool_limits(limits=threads):
            sim = make_scenario("pull-apart", "mesh.grid=8").simulator()
            displacement = [sim.step().state.node_displacement.copy() for _ in range(4)]
        runs.append(displacement)
    for a, b in zip(*runs):
        np.testing.assert_array_equal(a, b)


def test_without_threadpoolctl_the_blocks_do_nothing():
    """Where threadpoolctl cannot be imported, both blocks run their code and change no pool."""
    script = textwrap.dedent("""
        import sys
        sys.modules["threadpoolctl"] = None  # import threadpoolctl now raises ImportError
        from warp_paper import blas
        ran = []
        with blas.one_thread(), blas.all_threads():
            ran.append(True)
        assert ran and blas.pool_threads() == 1
        print("ok")
    """)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and done.stdout.strip() == "ok", done.stderr
