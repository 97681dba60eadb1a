"""Simulator.reset() after a tear: the steps that follow are a new Simulator's, bit for bit, on
the CPU (nothing of the torn mesh survives: corner table, buffers, solver, topology caches), and
the viewer's reset (the window's r key) works after a tear."""

import time

import numpy as np
import pytest
from helpers import PAPER_CRITERION, PAPER_PULL_APART, make_scenario

STEPS = 14

# (preset, overrides, solver): paper mode with trusses, elastic mode with CST (its corner table
# is used by the deterministic force gather), each with a factor-keeping and a warm-starting solver,
# and the material criterion under equilibrium propagation (its refined solves are kept too).
CASES = [
    ("pull-apart", [*PAPER_PULL_APART, "mesh.grid=10"], "cholmod"),
    ("pull-apart", [*PAPER_PULL_APART, "mesh.grid=10", "run.deterministic=true"], "warp-amg"),
    ("edge-notch", [*PAPER_CRITERION, "mesh.edge_length=0.02", "run.dt=0.02", "run.deterministic=true"], "cholmod"),
    ("edge-notch", [*PAPER_CRITERION, "mesh.edge_length=0.02", "run.dt=0.02"], "warp-amg"),
    ("edge-notch", ["mesh.edge_length=0.02", "run.dt=3.0"], "cholmod"),  # the material criterion, equilibrium
]


def simulator(preset, sets, solver):
    return make_scenario(preset, *sets, run_device="cpu", run_solver=solver).simulator()


def trace(sim, steps=STEPS):
    """Every analysed array of ``steps`` steps, copied, and the events."""
    out = []
    for _ in range(steps):
        rec = sim.step(keep_model=True)
        s = rec.state
        out.append({"events": [(e.node, e.normal, e.eigenvalue) for e in rec.events],
                    "tri_nodes": rec.model.tri_nodes.copy(), "node_position": s.node_position.copy(),
                    "node_displacement": s.node_displacement.copy(), "tri_stress": s.tri_stress.copy(),
                    "node_separation": s.node_separation.copy(), "node_load": rec.node_load.copy()})
    out.append({"node_position": sim.state.node_position.copy(), "crack_edges": sim.model.crack_edges.nodes.copy(),
                "pieces": sim.piece_count()})
    return out


def assert_bitwise_equal(got, want):
    assert len(got) == len(want)
    for step, (g, w) in enumerate(zip(got, want)):
        assert g.keys() == w.keys()
        for key in w:
            if isinstance(w[key], np.ndarray):
                assert g[key].dtype == w[key].dtype and g[key].shape == w[key].shape, (step, key)
                assert np.array_equal(g[key], w[key]), f"step {step}: {key} differs"
            else:
                assert g[key] == w[key], f"step {step}: {key} differs"


@pytest.mark.parametrize("preset,sets,solver", CASES)
def test_reset_after_a_tear_reproduces_a_fresh_run(preset, sets, solver):
    fresh = trace(simulator(preset, sets, solver))
    assert sum(len(s["events"]) for s in fresh[:-1]) >= 3, "the compared steps tear"
    sim = simulator(preset, sets, solver)
    trace(sim, STEPS + 3)
    assert sim.model.crack_edges.count > 0, "torn before the reset"  # a cut along lattice lines adds no triangle
    sim.reset()
    assert sim.state.step == 0 and sim.events == [] and sim.detached == []
    assert_bitwise_equal(trace(sim), fresh)
    sim.reset()  # and again, from a run torn by the same steps
    assert_bitwise_equal(trace(sim), fresh)


def test_viewer_session_resets_after_a_tear():
    from warp_paper.viewer.session import SimSession

    session = SimSession(simulator("pull-apart", [*PAPER_PULL_APART, "mesh.grid=10"], "cholmod"), steps_per_frame=4)
    for _ in range(4):
        session.advance()
    assert session.fracture_count > 0 and not session.halted
    torn_tris = session.snapshot.tri_count
    snap = session.reset()
    assert snap.step == 0 and session.fracture_count == 0 and snap.tri_count < torn_tris
    fresh = SimSession(simulator("pull-apart", [*PAPER_PULL_APART, "mesh.grid=10"], "cholmod"), steps_per_frame=4)
    for _ in range(4):
        a, b = session.advance(), fresh.advance()
        assert not session.halted, session.message
        assert a.step == b.step and np.array_equal(a.node_position, b.node_position)
        assert np.array_equal(a.tri_nodes, b.tri_nodes)
    assert session.fracture_count == fresh.fracture_count > 0


@pytest.mark.parametrize("worker_kind", ["process", "thread"])
def test_the_windows_reset_key_path_survives_a_tear(worker_kind):
    """The r key submits the session command "reset" to the window's simulation worker (a
    process of its own by default, a thread on request); after a tear the worker must keep
    stepping (the thread used to die with an IndexError in pieces.py)."""
    from warp_paper.app.warp_init import init_warp
    from warp_paper.viewer.sim_process import SimProcess
    from warp_paper.viewer.worker import SimThread, start_worker

    worker = start_worker(simulator("pull-apart", [*PAPER_PULL_APART, "mesh.grid=10"], "cholmod"), worker_kind,
                          prepare=init_warp, steps_per_frame=4)
    assert isinstance(worker, SimProcess if worker_kind == "process" else SimThread)
    try:
        def wait_for(condition, what):
            deadline = time.monotonic() + 120.0
            while True:
                worker.poll()
                worker.raise_failure()
                if condition():
                    return
                status = worker.status
                assert time.monotonic() < deadline, (
                    f"timed out waiting for {what}: step {worker.snapshot.step}, busy {worker.busy}, "
                    f"resets {status.resets}, message {worker.snapshot.message!r}, halted {status.halted}")
                worker.request_frame()
                time.sleep(0.01)

        wait_for(lambda: worker.status.fracture_count > 0 and worker.snapshot.step >= 8, "a tear")
        worker.submit("reset")  # what the window's r key does (ViewerWindow's actions)
        wait_for(lambda: worker.status.resets == 1, "the reset")
        wait_for(lambda: worker.status.fracture_count > 0 and worker.snapshot.step >= 8, "a tear after the reset")
        assert not worker.status.halted, worker.snapshot.message
        assert worker.status.resets == 1
    finally:
        worker.stop()
