"""The window's simulation workers (viewer.worker, viewer.sim_process, viewer.transport): a
process-backed session publishes the snapshots a thread-backed one does for the same commands,
commands and pauses reach it, its failures and its death reach the window, and stopping it ends
the process and leaves no file behind. Then, on an EGL context, the SheetView draws only when
what it shows changed and the torn-edge mask is rewritten in place as cracks grow.

No timing asserts: waits have generous deadlines and only guard against a hang.
"""

import os
import signal
import time
from dataclasses import fields, replace

import numpy as np
import pytest
from helpers import make_scenario

from warp_paper.errors import SimulationError
from warp_paper.simulation import Simulator

DEADLINE_S = 120.0


# -- simulators the tests run in the simulation process (importable by name there) ------------------

class FailingSimulator(Simulator):
    """Raises an unexpected error in its third step."""

    def step(self, keep_model: bool = False):
        if self.state.step == 2:
            raise ZeroDivisionError("the third step divides by zero")
        return super().step(keep_model)


class HaltingSimulator(Simulator):
    """Raises SimulationError (the session halts, the process goes on) in its second step."""

    def step(self, keep_model: bool = False):
        if self.state.step == 1:
            raise SimulationError("triangle 7 inverted")
        return super().step(keep_model)


class SlowSimulator(Simulator):
    """A step far longer than any test waits for."""

    def step(self, keep_model: bool = False):
        time.sleep(600.0)
        return super().step(keep_model)


def simulator(kind=Simulator, *overrides):
    """A ``kind`` on the paper's scene at grid 8 with ``overrides`` ('table.key=value')."""
    s = make_scenario("paper-fig1b", "mesh.grid=8", *overrides)
    return kind(s.model, s.control, s.settings.run, s.settings.solver)


def wait_until(worker, condition, what: str, deadline_s: float = DEADLINE_S) -> None:
    deadline = time.monotonic() + deadline_s
    while True:
        worker.poll()
        worker.raise_failure()
        if condition():
            return
        assert time.monotonic() < deadline, f"the worker did not get there: {what}"
        time.sleep(0.005)


def run_commands(worker, commands) -> list:
    """Each (name, *args) submitted once the one before is done; the snapshot after each."""
    wait_until(worker, lambda: worker.ready, "ready")
    snaps = []
    for name, *args in commands:
        worker.submit(name, *args)
        wait_until(worker, lambda: not worker.busy, f"{name} done")
        snaps.append((worker.snapshot, worker.status))
    return snaps


def assert_same_snapshot(a, b) -> None:
    for f in fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if f.name == "crack_edges":
            for g in fields(x):
                np.testing.assert_array_equal(getattr(x, g.name), getattr(y, g.name), err_msg=g.name)
        elif f.name == "drag":
            assert (x is None) == (y is None)
            if x is not None:
                assert x[0] == y[0]
                np.testing.assert_array_equal(x[1], y[1])
        elif isinstance(x, np.ndarray):
            np.testing.assert_array_equal(x, y, err_msg=f.name)  # NaN equals NaN here
        else:
            assert x == y, f.name


# -- workers (no GL) -----------------------------------------------------------------------------

def test_a_process_worker_publishes_the_thread_workers_snapshots():
    """The same commands give the same snapshots, field by field, through a drag that tears the
    sheet (new topology, crack edges, events), a release, more steps, a reset."""
    from warp_paper.viewer.session import default_drag_stiffness
    from warp_paper.viewer.sim_process import SimProcess
    from warp_paper.viewer.snapshot import SnapshotTaker
    from warp_paper.viewer.transport import SHARED_DIR, file_prefix
    from warp_paper.viewer.worker import SimThread, start_worker

    sim = simulator(Simulator, "material.tau=0.05", "load.loads=[]")
    top = int(np.argmax(sim.model.node_rest_position[:, 1] + 1e-3 * sim.model.node_rest_position[:, 0]))
    target = tuple(sim.model.node_rest_position[top] + [0.005, 0.02])
    stiffness = default_drag_stiffness(sim, SnapshotTaker(sim).take().edge_length)
    commands = [("set_drag", top, target, stiffness), ("advance", 4), ("advance", 3), ("set_drag", None),
                ("advance", 2), ("reset",), ("advance", 1)]
    results = {}
    for kind in ("thread", "process"):
        worker = start_worker(simulator(Simulator, "material.tau=0.05", "load.loads=[]"), kind, paused=True)
        assert isinstance(worker, SimThread if kind == "thread" else SimProcess)
        try:
            results[kind] = run_commands(worker, commands)
        finally:
            worker.stop()
    assert worker.returncode == 0, "stop ends the process"
    assert not list(SHARED_DIR.glob(file_prefix(worker.pid) + "*")), "every snapshot file was read and removed"
    for (snap_t, status_t), (snap_p, status_p) in zip(results["thread"], results["process"]):
        assert_same_snapshot(snap_t, snap_p)
        assert replace(status_t, steps_per_second=0.0) == replace(status_p, steps_per_second=0.0)
    torn, status = results["process"][2]
    assert torn.step == 7 and torn.crack_edges.count > 0 and status.fracture_count >= 4, "the drag tore the sheet"
    assert not status.halted
    assert results["process"][-2][0].step == 0 and results["process"][-1][0].crack_edges.count == 0


def test_a_process_worker_shares_topology_between_snapshots_and_keeps_them_read_only():
    from warp_paper.viewer.worker import start_worker

    worker = start_worker(simulator(Simulator, "material.tau=1e9"), "process", paused=True)
    try:
        (first, _), (second, _) = run_commands(worker, [("advance", 1), ("advance", 1)])
    finally:
        worker.stop()
    assert second.tri_nodes is first.tri_nodes and second.crack_edges is first.crack_edges
    assert second.node_position is not first.node_position
    assert not first.tri_nodes.flags.writeable and not first.node_rest_position.flags.writeable


def test_pause_and_frames_reach_the_process():
    """Paused, frame requests step nothing; resumed, they step; the run ends at run.steps."""
    from warp_paper.viewer.worker import start_worker

    worker = start_worker(simulator(Simulator, "material.tau=1e9"), "process", paused=True, steps=3)
    try:
        wait_until(worker, lambda: worker.ready, "ready")
        for _ in range(20):
            worker.request_frame()
            time.sleep(0.01)
        wait_until(worker, lambda: not worker.busy, "idle")
        assert worker.snapshot.step == 0 and worker.paused, "a paused worker steps only on command"
        worker.toggle_pause()
        wait_until(worker, lambda: not worker.busy, "resumed")

        def request_and_check():
            worker.request_frame()
            return worker.status.finished

        wait_until(worker, request_and_check, "the run's 3 steps")
        assert worker.snapshot.step == 3 and "3 steps done" in worker.snapshot.message
    finally:
        worker.stop()


def test_the_simulation_process_runs_below_the_windows_priority_and_the_rasteriser_gets_the_cores(monkeypatch):
    """The frames come first: the simulation process is niced by SIMULATION_NICE (capped at the
    lowest priority, 19), and llvmpipe is given every core beside it (the other cores beside a
    simulation thread, which shares the window's priority); a user's LP_NUM_THREADS wins."""
    from warp_paper.viewer.gpu import share_cores_with_the_simulation
    from warp_paper.viewer.sim_process import SIMULATION_NICE
    from warp_paper.viewer.worker import start_worker

    worker = start_worker(simulator(Simulator, "material.tau=1e9"), "process", paused=True)
    try:
        wait_until(worker, lambda: worker.ready, "ready")
        ours = os.getpriority(os.PRIO_PROCESS, 0)
        assert os.getpriority(os.PRIO_PROCESS, worker.pid) == min(ours + SIMULATION_NICE, 19)
    finally:
        worker.stop()
    cores = os.cpu_count() or 1
    for kind, threads in (("process", cores), ("thread", max(1, cores - 1))):
        monkeypatch.delenv("LP_NUM_THREADS", raising=False)
        share_cores_with_the_simulation(kind)
        assert os.environ["LP_NUM_THREADS"] == str(threads)
    monkeypatch.setenv("LP_NUM_THREADS", "7")
    share_cores_with_the_simulation("process")
    assert os.environ["LP_NUM_THREADS"] == "7"


def test_a_simulation_error_halts_the_process_session_without_failing_it():
    from warp_paper.viewer.worker import start_worker

    worker = start_worker(simulator(HaltingSimulator, "material.tau=1e9"), "process", paused=True)
    try:
        run_commands(worker, [("advance", 3)])
        assert worker.status.halted and "triangle 7 inverted" in worker.snapshot.message
        assert worker.snapshot.step == 1
        (snap, status), = run_commands(worker, [("reset",)])
        assert not status.halted and snap.step == 0, "the session goes on after a reset"
    finally:
        worker.stop()


def test_a_failure_in_the_simulation_process_is_raised_in_the_window():
    from warp_paper.viewer.worker import start_worker

    worker = start_worker(simulator(FailingSimulator, "material.tau=1e9"), "process", paused=True)
    try:
        wait_until(worker, lambda: worker.ready, "ready")
        worker.submit("advance", 5)
        with pytest.raises(RuntimeError, match="simulation process failed") as raised:
            wait_until(worker, lambda: False, "the failure")
        assert isinstance(raised.value.__cause__, ZeroDivisionError)
        assert "the third step divides by zero" in str(raised.value) and "Traceback" in str(raised.value)
        assert worker.snapshot.step == 0, "no snapshot of the failed command"
        with pytest.raises(RuntimeError):
            worker.raise_failure()  # it stays raised
    finally:
        worker.stop()
    assert worker.returncode is not None


def test_a_simulation_process_that_dies_is_reported():
    from warp_paper.viewer.worker import start_worker

    worker = start_worker(simulator(Simulator, "material.tau=1e9"), "process", paused=True)
    try:
        wait_until(worker, lambda: worker.ready, "ready")
        os.kill(worker.pid, signal.SIGKILL)
        with pytest.raises(RuntimeError, match=f"exited with code {-signal.SIGKILL}"):
            wait_until(worker, lambda: False, "the death")
    finally:
        worker.stop()


def test_stop_ends_the_process_even_mid_step_and_leaves_no_files():
    from warp_paper.viewer.transport import SHARED_DIR, file_prefix
    from warp_paper.viewer.worker import start_worker

    worker = start_worker(simulator(SlowSimulator, "material.tau=1e9"), "process")
    wait_until(worker, lambda: worker.ready, "ready")
    worker.request_frame()
    worker.submit("advance", 1)
    time.sleep(0.5)
    worker.stop(timeout=0.5)
    assert worker.returncode is not None, "the process is gone"
    assert not list(SHARED_DIR.glob(file_prefix(worker.pid) + "*"))
    assert not list(SHARED_DIR.glob(file_prefix(os.getpid()) + "*")), "the start message's file is gone too"
    worker.stop()  # a second stop does nothing


def test_start_worker_falls_back_to_a_thread_for_a_simulator_that_has_stepped():
    from warp_paper.viewer.worker import SimThread, start_worker

    sim = simulator(Simulator, "material.tau=1e9")
    sim.step()
    worker = start_worker(sim, "process", paused=True)
    try:
        assert isinstance(worker, SimThread) and worker.snapshot.step == 1
    finally:
        worker.stop()
    with pytest.raises(ValueError, match="worker must be one of process, thread"):
        start_worker(sim, "fork")


def test_transport_round_trip_inline_and_discard(monkeypatch, tmp_path):
    """Through a file or (no room for one) inline, the receiver rebuilds the snapshot; a topology
    is sent once; discard removes an unread message's file."""
    import warp_paper.viewer.transport as transport
    from warp_paper.viewer.snapshot import SnapshotTaker

    sim = simulator(Simulator, "material.tau=0.05")
    taker, sender, receiver = SnapshotTaker(sim), transport.SnapshotSender(), transport.SnapshotReceiver()
    record = next(r for r in (sim.step() for _ in range(10)) if r.events)
    snap = taker.take(record, "a message")
    message = sender.pack(snap)
    assert message["path"] and message["inline"] is None and os.path.isfile(message["path"])
    assert_same_snapshot(receiver.unpack(message), snap)
    assert not os.path.exists(message["path"]), "the receiver removes the file it read"

    monkeypatch.setattr(transport, "SHARED_DIR", tmp_path / "gone")  # no file can be made there
    again = taker.take(record, "again")
    inline = sender.pack(again)
    assert inline["path"] is None and "tri_nodes" not in inline["data"].decode("latin-1"), "topology sent once"
    assert_same_snapshot(receiver.unpack(inline), again)
    monkeypatch.undo()
    unread = sender.pack(taker.take(record))
    transport.SnapshotReceiver.discard(unread)
    assert not os.path.exists(unread["path"])


# -- the SheetView and the mask texture (EGL) --------------------------------------------------------

class StillWorker:
    """A worker whose snapshot the test sets; counts the batches asked for."""

    ready, paused, busy = True, False, False

    def __init__(self, snapshot):
        self.snapshot, self.frames = snapshot, 0

    def poll(self):
        return self.snapshot

    def raise_failure(self):
        pass

    def request_frame(self):
        self.frames += 1


@pytest.mark.gl
def test_the_view_draws_only_when_what_it_shows_changed(gl):
    from warp_paper.viewer.snapshot import SnapshotTaker
    from warp_paper.viewer.view import BATCH_S, SheetView

    sim = simulator(Simulator, "material.tau=0.05")
    taker = SnapshotTaker(sim)
    worker = StillWorker(taker.take())
    view = SheetView(gl, 160, 120, worker)
    try:
        assert view.tick(0.0) and not view.tick(0.001), "the same frame is not drawn twice"
        assert worker.frames == 1 and view.tick(BATCH_S) is False and worker.frames == 2, "a batch every BATCH_S"
        changes = [lambda: view.camera.pan(3.0, 0.0), lambda: setattr(view.options, "wireframe", True),
                   lambda: view.set_octaves(view.torn.octaves - 1), lambda: view.resize(200, 150),
                   lambda: setattr(worker, "snapshot", taker.take()), view.invalidate]
        for change in changes:
            change()
            assert view.tick(0.0), "a change is drawn"
            assert not view.tick(0.0)
    finally:
        view.release()


@pytest.mark.gl
def test_the_mask_texture_follows_the_mask_as_cracks_grow(gl):
    """Rewritten in place (only the new columns) while the cracks grow in their slots, as a whole
    when a crack is added; the texture equals the mask throughout."""
    from warp_paper.fracture.rebuild import rebuild
    from warp_paper.kernels.texture.noise import NumpyNoise
    from warp_paper.mesh import grid_mesh
    from warp_paper.model import FractureEvent, Model
    from warp_paper.viewer.camera import Camera
    from warp_paper.viewer.renderer import Renderer
    from warp_paper.viewer.snapshot import SceneSnapshot
    from warp_paper.viewer.torn import TornEdgeBuilder

    n = 17
    model = Model.from_mesh(grid_mesh(0.2, 0.2, n, n))
    renderer = Renderer(gl, 320, 240)
    camera = Camera.fit(np.array([[0.0, 0.0], [0.2, 0.2]]), 320, 240)
    builder = TornEdgeBuilder(camera.pixel_size(), backend=NumpyNoise())
    in_place = 0
    try:
        for node in [8 * n + c for c in range(8)] + [3 * n + c for c in range(4)]:
            model, _ = rebuild(model, [FractureEvent(node, (0.0, 1.0))])
            torn = builder.build(SceneSnapshot.of_model(model))
            if torn is None:
                continue
            in_place += torn.mask_base is not None
            renderer.render(SceneSnapshot.of_model(model), camera, torn=torn)
            texture = renderer.torn_mask_texture
            held = np.frombuffer(texture.read(), np.float32).reshape(texture.height, texture.width)
            np.testing.assert_array_equal(held, torn.mask)
    finally:
        renderer.release()
    assert in_place >= 3, "growing cracks rewrite the mask in place"
