"""The window's simulation thread: steps a :class:`SimSession` while the main thread draws, so the
window stays responsive however long a step takes.

The main thread never touches the Simulator: it queues commands (drag, reset, one step) and asks
for one batch of steps per drawn frame; the thread publishes a new snapshot after each. A batch is
at most ``steps_per_frame`` steps within the session's time budget, so the sheet moves at the
same pace whatever the frame rate, and an unexpected exception is handed back to the main thread.
"""

from __future__ import annotations

import threading
from typing import Callable, Optional

from warp_paper.viewer.session import SimSession
from warp_paper.viewer.snapshot import SceneSnapshot

__all__ = ["SimThread"]


class SimThread:
    """Runs ``session`` on a daemon thread. paused: no batches until resumed (commands still run).
    busy: the thread is running commands or a batch. snapshot: the latest published snapshot."""

    def __init__(self, session: SimSession, paused: bool = False):
        self.session = session
        self.paused = paused
        self.snapshot: SceneSnapshot = session.snapshot
        self.busy = False
        self._wake = threading.Condition()
        self._commands: list = []
        self._frame_wanted = False
        self._stopping = False
        self._failure: Optional[BaseException] = None
        self._thread = threading.Thread(target=self._run, name="warp-paper-sim", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self, timeout: float = 10.0) -> None:
        """Ask the thread to finish after its current step and wait for it."""
        with self._wake:
            self._stopping = True
            self._wake.notify()
        self._thread.join(timeout)

    def request_frame(self) -> None:
        """Allow one batch of steps (requests do not pile up: one pending at most)."""
        with self._wake:
            self._frame_wanted = True
            self._wake.notify()

    def submit(self, command: Callable[[SimSession], object]) -> None:
        """Run ``command(session)`` on the simulation thread, then publish a snapshot."""
        with self._wake:
            self._commands.append(command)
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
            self.busy = True  # set under the lock, so "paused and not busy" means no step is running
            return commands, batch

    def _run(self) -> None:
        try:
            while True:
                commands, batch = self._next_work()
                if self._stopping:
                    return
                for command in commands:
                    command(self.session)
                self.snapshot = self.session.advance() if batch else self.session.refresh()
                self.busy = False
        except BaseException as exc:  # handed to the main thread by raise_failure
            self._failure = exc
