"""The simulation in a process of its own (a worker of :mod:`.worker`'s interface): the window's
process only draws, so a step (the solve, the rebuild, their Python) and a frame never wait for
the same interpreter lock, and the window stays responsive however long a step takes.

The process is a fresh interpreter (``python -m warp_paper.viewer.sim_process FD``): nothing of
the window's process (its OpenGL context, threads, locks, or its ``__main__`` script, which
multiprocessing's spawn would run again) is copied into it. It runs the caller's picklable
``prepare`` (the application passes its quiet Warp start-up; the viewer imports nothing above the
simulation) and builds its own Simulator from a picklable factory. Messages, in order, over a
socket pair (multiprocessing Connections):

- window -> simulation: the window's sys.path; ("start", path, inline): the pickle of (prepare,
  factory, session options, paused), in a shared-memory file (:func:`~.transport.write_shared`)
  so the window does not wait the new interpreter's start-up for it to read a model through the
  socket, or inline where no file can be written;
  then ("frame",) a batch is wanted; ("pause", flag); ("command", name, args) a session command
  (:data:`~.session.COMMANDS`); ("stop",).
- simulation -> window: ("snapshot", message, status, acked) after each batch, command or pause
  (the snapshot's arrays through shared memory, :mod:`.transport`; acked counts the commands and
  pauses done so far, so the window knows when all it sent is done); ("failed", exception,
  traceback) when the simulation raised what the session does not handle (it halts on
  SimulationError), after which the process exits.

The simulation process exits on "stop", when the window's end of the connection closes (the
window's process ended), or after a failure. The window's process stops it on close and ends it
if it has not stopped within STOP_WAIT_S; a process that exits by itself is reported by
raise_failure with its exit code. SIGINT is the window's to handle: the process ignores it.
"""

from __future__ import annotations

import functools
import os
import pickle
import signal
import socket
import subprocess
import sys
import traceback
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Callable, Optional

from warp_paper.viewer.session import SessionStatus, SimSession
from warp_paper.viewer.snapshot import SceneSnapshot, SnapshotTaker
from warp_paper.viewer.transport import (
    SHARED_DIR,
    SnapshotReceiver,
    SnapshotSender,
    file_prefix,
    take_shared,
    write_shared,
)

__all__ = ["SimProcess", "simulator_factory", "can_rebuild", "SIMULATION_NICE"]

SIMULATION_NICE = 10
"""How much lower the simulation process's scheduling priority is than the window's (os.nice): on
a machine with few cores the frames come first, and the simulation steps in the CPU time they leave
(bench/bench_viewer.py measures both the frame rate and the steps per second)."""
STOP_WAIT_S = 3.0  # on close, a step still running gets this long before the process is ended


def why_not_rebuilt(sim) -> str:
    """Why a process of its own cannot step a Simulator like ``sim`` ('' if it can): ``sim`` must
    not have stepped or be dragged (its model and control are then its initial ones), its class
    must import by name (not be defined in a ``__main__`` script), and an interpreter must start
    that is handed a socket (POSIX, sys.executable known)."""
    if sim.state.step or sim.events or sim.drag is not None:
        return "the Simulator has stepped already"
    if type(sim).__module__ == "__main__":
        return f"{type(sim).__name__} is defined in __main__, which another interpreter cannot import"
    if os.name != "posix" or not sys.executable:
        return "no interpreter can be started and handed a socket here"
    return ""


def can_rebuild(sim) -> bool:
    """A process of its own can step a Simulator like ``sim`` (see :func:`why_not_rebuilt`)."""
    return not why_not_rebuilt(sim)


def simulator_factory(sim) -> Callable:
    """A picklable callable that builds, in another process, a Simulator like ``sim``: of its
    class, model, control and config. A ValueError says why where that cannot be done."""
    reason = why_not_rebuilt(sim)
    if reason:
        raise ValueError(f"cannot step this simulation in a process of its own: {reason}; "
                         "step it on a thread (worker='thread')")
    return functools.partial(type(sim), sim.model, sim.control, sim.config, sim.solver_config)


class SimProcess:
    """Steps a SimSession of ``factory()`` in a process of its own (see the module docstring).

    snapshot: what to show until the process publishes its first snapshot (SnapshotTaker of a
    Simulator like the one the factory builds). session_options: SimSession's steps_per_frame,
    budget_s, steps and until. paused: no batches until resumed (commands still run). prepare:
    a picklable callable the process runs before it builds the Simulator (None: nothing).
    """

    def __init__(self, factory: Callable, snapshot: SceneSnapshot, paused: bool = False,
                 prepare: Optional[Callable] = None, **session_options):
        # Pickled here, so an unpicklable factory fails in the window, not in the process.
        self._start_message = pickle.dumps((prepare, factory, session_options, paused))
        self._start_path: Optional[str] = None
        self.snapshot = snapshot
        self.status = SessionStatus()
        self.paused = paused
        self._receiver = SnapshotReceiver()
        self._sent = self._acked = 0
        self._failure: Optional[tuple] = None
        self._process: Optional[subprocess.Popen] = None
        self._conn: Optional[Connection] = None
        self._stopped = self._published = self._closed_by_child = False

    @classmethod
    def of_simulator(cls, sim, paused: bool = False, prepare: Optional[Callable] = None,
                     **session_options) -> "SimProcess":
        """A process stepping a Simulator built like ``sim`` (which must not have stepped)."""
        return cls(simulator_factory(sim), SnapshotTaker(sim).take(), paused, prepare, **session_options)

    @property
    def busy(self) -> bool:
        """A command or pause sent is not done yet (a batch already running keeps the process
        from reading it, so once a pause is done no step runs until the next resume)."""
        return self._acked < self._sent

    @property
    def ready(self) -> bool:
        """The process has published its first snapshot (until then ``snapshot`` is the one given)."""
        return self._published

    @property
    def pid(self) -> Optional[int]:
        return None if self._process is None else self._process.pid

    @property
    def returncode(self) -> Optional[int]:
        """The process's exit status once it has ended (None before it started or while it runs)."""
        return None if self._process is None else self._process.poll()

    def start(self) -> None:
        ours, theirs = socket.socketpair()
        with theirs:
            self._process = subprocess.Popen([sys.executable, "-m", __name__, str(theirs.fileno())],
                                             pass_fds=(theirs.fileno(),), stdin=subprocess.DEVNULL)
        self._conn = Connection(ours.detach())
        self._send(list(sys.path))
        try:
            self._start_path = write_shared(self._start_message)
            self._send(("start", self._start_path, None))
        except OSError:  # no room for the file: the connection carries it, once the process reads
            self._send(("start", None, self._start_message))

    def stop(self, timeout: float = STOP_WAIT_S) -> None:
        """Ask the process to finish after its current step; end it if it has not within
        ``timeout`` seconds. Snapshot files never read are removed."""
        if self._stopped:
            return
        self._stopped = True
        if self._process is None:
            return
        self._send(("stop",), stopping=True)
        try:
            self._process.wait(timeout)
        except subprocess.TimeoutExpired:
            self._process.terminate()
            self._process.wait()
        self._discard_unread()
        self._conn.close()
        if self._start_path is not None:  # the process never read it
            Path(self._start_path).unlink(missing_ok=True)
        for path in SHARED_DIR.glob(file_prefix(self._process.pid) + "*"):  # written, never announced
            path.unlink(missing_ok=True)

    def poll(self) -> SceneSnapshot:
        """Take in every message published since the last poll; returns the latest snapshot."""
        while self._failure is None and not self._stopped and self._readable():
            try:
                message = self._conn.recv()
            except (EOFError, OSError):
                self._closed_by_child = True
                break
            if message[0] == "snapshot":
                _, packed, self.status, self._acked = message
                self.snapshot = self._receiver.unpack(packed)
                self._published = True
            else:
                self._failure = message[1:]
        if self._failure is None and self._process is not None and not self._stopped and self._closed_by_child:
            code = self._process.wait()
            self._failure = (None, f"the simulation process exited with code {code}")
        return self.snapshot

    def request_frame(self) -> None:
        """Allow one batch of steps (requests do not pile up: one pending at most)."""
        self._send(("frame",))

    def submit(self, name: str, *args) -> None:
        """Run the session command ``name(*args)`` in the simulation process, then publish a snapshot."""
        self._sent += 1
        self._send(("command", name, args))

    def toggle_pause(self) -> None:
        self.paused = not self.paused
        self._sent += 1
        self._send(("pause", self.paused))

    def raise_failure(self) -> None:
        """Re-raise, in the window, what ended the simulation process (with its traceback)."""
        if self._failure is None:
            return
        exc, text = self._failure
        raise RuntimeError(f"the simulation process failed:\n{text}") from exc

    def _readable(self) -> bool:
        if self._conn is None or self._closed_by_child:
            return False
        try:
            return self._conn.poll()
        except (EOFError, OSError):
            self._closed_by_child = True
            return False

    def _send(self, message, stopping: bool = False) -> None:
        if self._conn is None or (self._stopped and not stopping):
            return
        try:
            self._conn.send(message)
        except OSError:
            pass  # the process is gone: poll() reports how it ended

    def _discard_unread(self) -> None:
        while self._readable():
            try:
                message = self._conn.recv()
            except (EOFError, OSError):
                return
            if message[0] == "snapshot":
                SnapshotReceiver.discard(message[1])


# -- the simulation process ------------------------------------------------------------------------

def main(argv=None) -> None:
    """The simulation process: ``python -m warp_paper.viewer.sim_process FD`` (FD: its end of the
    socket pair). Takes the window's sys.path, builds the session and serves the window."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    os.nice(SIMULATION_NICE)
    conn = Connection(int((sys.argv[1:] if argv is None else argv)[0]))
    try:
        sys.path[:0] = [p for p in conn.recv() if p not in sys.path]
        _, path, inline = conn.recv()
        prepare, factory, session_options, paused = pickle.loads(inline if path is None else take_shared(path))
        if prepare is not None:
            prepare()
        _Server(conn, SimSession(factory(), **session_options), paused).run()
    except (EOFError, BrokenPipeError, ConnectionResetError):
        return  # the window's process is gone
    except BaseException as exc:  # handed to the window, which re-raises it (raise_failure)
        _report_failure(conn, exc)
    finally:
        conn.close()


def _report_failure(conn, exc: BaseException) -> None:
    text = traceback.format_exc()
    try:
        pickle.dumps(exc)
    except Exception:  # an exception that cannot cross: its text still does
        exc = RuntimeError(repr(exc))
    try:
        conn.send(("failed", exc, text))
    except (BrokenPipeError, EOFError, OSError):
        pass


class _Server:
    """Reads the window's messages and runs commands and batches in the order the thread worker
    does: the commands received, then a batch if one is wanted and not paused."""

    def __init__(self, conn, session: SimSession, paused: bool):
        self.conn, self.session, self.paused = conn, session, paused
        self.sender = SnapshotSender()
        self.frame_wanted = False
        self.acked = 0

    def run(self) -> None:
        self._publish(self.session.snapshot)
        while True:
            received = self._receive(block=not (self.frame_wanted and not self.paused))
            if received is None:
                return
            commands, acked = received
            batch = self.frame_wanted and not self.paused
            if not (acked or batch):
                continue
            for name, args in commands:
                self.session.run_command(name, *args)
            self.acked += acked
            if batch:
                self.frame_wanted = False
            self._publish(self.session.advance() if batch else self.session.refresh())

    def _receive(self, block: bool):
        """(commands, how many commands and pauses) received, waiting for one message if
        ``block``; None on "stop"."""
        commands, acked = [], 0
        if block:
            self.conn.poll(None)
        while self.conn.poll():
            message = self.conn.recv()
            kind = message[0]
            if kind == "stop":
                return None
            if kind == "frame":
                self.frame_wanted = True
            elif kind == "pause":
                self.paused, acked = message[1], acked + 1
            else:
                commands.append(message[1:])
                acked += 1
        return commands, acked

    def _publish(self, snap: SceneSnapshot) -> None:
        self.conn.send(("snapshot", self.sender.pack(snap), self.session.status(), self.acked))


if __name__ == "__main__":
    main()
