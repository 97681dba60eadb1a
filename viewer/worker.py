"""The window's simulation workers: step a :class:`SimSession` while the window draws, so the
window stays responsive however long a step takes.

Two workers share one interface (the window and the viewer benchmark use either):

- :class:`SimThread` steps the session on a thread of the window's process;
- :class:`~.sim_process.SimProcess` steps it in a process of its own and publishes snapshots
  through shared memory, so the step and the draw do not share an interpreter lock.

The window never touches the Simulator: it queues commands (:data:`~.session.COMMANDS` by name:
drag, reset, one step) and asks for one batch of steps per drawn frame; the worker publishes a
new snapshot after each. A batch is at most ``steps_per_frame`` steps within the session's time
budget, so the sheet moves at the same pace whatever the frame rate, and an unexpected exception
is handed back to the window by :meth:`raise_failure`.

The interface: start(), stop(), poll() (take in what the worker published; call once per frame),
request_frame(), submit(name, *args), toggle_pause(), raise_failure(); snapshot (the latest
SceneSnapshot), status (the latest SessionStatus), ready (the worker has published a snapshot
of its own: a process takes a moment to start), paused, busy (a command or a batch is still
running: once paused and not busy, no step runs until resumed).
"""

from __future__ import annotations

import threading
from typing import Callable, Optional

from warp_paper.viewer.session import SessionStatus, SimSession
from warp_paper.viewer.snapshot import SceneSnapshot

__all__ = ["SimThread", "WORKERS", "start_worker"]

WORKERS = ("process", "thread")
"""Where a window steps its simulation: a process of its own (the default) or a thread."""


def start_worker(sim, worker: str = "process", paused: bool = False, prepare: Optional[Callable] = None,
                 **session_options):
    """A started simulation worker for ``sim`` (:data:`WORKERS`). "process" steps a Simulator
    rebuilt like ``sim`` in a process of its own (the caller's ``sim`` stays as it is); where
    that cannot be done (:func:`~.sim_process.can_rebuild`: ``sim`` has stepped already, say) it
    is stepped on a thread. prepare: a picklable callable a process runs first (the thread's
    process is prepared already). session_options: SimSession's steps_per_frame, budget_s, steps,
    until."""
    from warp_paper.viewer.sim_process import SimProcess, can_rebuild

    if worker not in WORKERS:
        raise ValueError(f"worker must be one of {', '.join(WORKERS)}, got {worker!r}")
    if worker == "process" and can_rebuild(sim):
        started = SimProcess.of_simulator(sim, paused, prepare, **session_options)
    else:
        started = SimThread(SimSession(sim, **session_options), paused)
    started.start()
    return started


class SimThread:
    """Runs ``session`` on a daemon thread. paused: no batches until resumed (commands still run)."""

    ready = True  # the session is this process's: its snapshot is the worker's from the start

    def __init__(self, session: SimSession, paused: bool = False):
        self.session = session
        self.paused = paused
        self.snapshot: SceneSnapshot = session.snapshot
        self.status: SessionStatus = session.status()
        self._running = False  # commands or a batch are being run
        self._sent = self._done = 0  # commands submitted, commands run
        self._wake = threading.Condition()
        self._commands: list = []
        self._frame_wanted = False
        self._stopping = False
        self._failure: Optional[BaseException] = None
        self._thread = threading.Thread(target=self._run, name="warp-paper-sim", daemon=True)

    @property
    def busy(self) -> bool:
        """A command submitted is not done yet, or a batch is running."""
        return self._running or self._done < self._sent

    def start(self) -> None:
        self._thread.start()

    def stop(self, timeout: float = 10.0) -> None:
        """Ask the thread to finish after its current step and wait for it."""
        with self._wake:
            self._stopping = True
            self._wake.notify()
        if self._thread.is_alive():
            self._thread.join(timeout)

    def poll(self) -> SceneSnapshot:
        """The latest snapshot (the thread publishes it directly)."""
        return self.snapshot

    def request_frame(self) -> None:
        """Allow one batch of steps (requests do not pile up: one pending at most)."""
        with self._wake:
            self._frame_wanted = True
            self._wake.notify()

    def submit(self, name: str, *args) -> None:
        """Run the session command ``name(*args)`` on the simulation thread, then publish a snapshot."""
        with self._wake:
            self._commands.append((name, args))
            self._sent += 1
            self._wake.notify()

    def toggle_pause(self) -> None:
        with self._wake:
            self.paused = not self.paused
            self._wake.notify()

    def raise_failure(self) -> None:
        """Re-raise, on the calling thread, an exception that ended the simulation thread."""
        if self._failure is not None:
            raise RuntimeError("the simulation thread failed") from self._failure

    def _next_work(self):
        with self._wake:
            while not (self._stopping or self._commands or (self._frame_wanted and not self.paused)):
                self._wake.wait()
            commands, self._commands = self._commands, []
            batch = self._frame_wanted and not self.paused
            if batch:
                self._frame_wanted = False
            self._running = True  # set under the lock, so "paused and not busy" means no step is running
            return commands, batch

    def _run(self) -> None:
        try:
            while True:
                commands, batch = self._next_work()
                if self._stopping:
                    return
                for name, args in commands:
                    self.session.run_command(name, *args)
                self.snapshot = self.session.advance() if batch else self.session.refresh()
                self.status = self.session.status()
                self._done += len(commands)
                self._running = False
        except BaseException as exc:  # handed to the main thread by raise_failure
            self._failure = exc
