"""Shared fixtures: the Warp devices to test on (cpu always, cuda when present), a seeded random
generator, and ``scenario``, a preset built with overrides."""

import os
import sys
import zlib

import numpy as np
import pytest
import warp as wp

sys.path.insert(0, os.path.dirname(__file__))

from warp_paper.app.warp_init import init_warp  # noqa: E402

init_warp()  # Warp's greeting and, on a CPU machine, its no-driver line are noise in test logs

DEVICES = ["cpu"] + (["cuda"] if wp.is_cuda_available() else [])

REQUIRE_ALL = os.environ.get("WARP_PAPER_REQUIRE_ALL") == "1"
"""Set by .ci/run: a test that would skip (a package, EGL, Xvfb or OpenCL missing) fails instead,
so a set-up that lost a dependency cannot pass by skipping."""


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    if REQUIRE_ALL and report.skipped and not hasattr(report, "wasxfail"):
        report.outcome = "failed"
        report.longrepr = f"skipped, but WARP_PAPER_REQUIRE_ALL=1 requires every test to run: {report.longrepr}"


def pytest_generate_tests(metafunc):
    if "device" in metafunc.fixturenames:
        metafunc.parametrize("device", DEVICES)


@pytest.fixture
def rng(request):
    """A fresh random generator per test, seeded from the test name so failures reproduce (a CRC of
    the name: Python's own str hash differs from process to process)."""
    return np.random.default_rng(zlib.crc32(request.node.nodeid.encode()))


@pytest.fixture
def scenario():
    """``scenario(name, *sets, **keys)``: the preset ``name`` with overrides, built (see
    helpers.make_scenario: ``scenario("pull-apart", mesh_grid=8, run_device="cpu")``)."""
    from helpers import make_scenario

    return make_scenario
