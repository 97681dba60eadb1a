"""The viewer's only caller of the Simulator: steps it in frame-sized batches and publishes
snapshots, reporting fractures and stopping cleanly when the simulation cannot go on."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Optional

from warp_paper.errors import SimulationError
from warp_paper.simulation import Simulator, StepRecord
from warp_paper.viewer.snapshot import SceneSnapshot, SnapshotTaker

__all__ = ["SimSession", "SessionStatus", "COMMANDS", "default_drag_stiffness", "describe_step"]

COMMANDS = ("advance", "reset", "set_drag")
"""The SimSession methods a window may ask its simulation worker to run, by name (a name and
plain arguments travel to another process where a function would not)."""


def default_drag_stiffness(sim: Simulator, edge_length: float) -> float:
    """Spring stiffness of a mouse drag [N/m]: a fifth of one bar's E A / h (E t for CST), so a
    dragged node closes a good part of its distance to the cursor per step without overshooting.
    edge_length: h, the median rest edge length [m] (SceneSnapshot.edge_length of the sheet now)."""
    material = sim.model.material
    if sim.config.element == "cst":
        return 0.2 * material.E * material.t
    return 0.2 * material.E * material.A / edge_length


def describe_step(record: StepRecord) -> str:
    """One line on what a step did that a user would want to see, or '' if nothing notable."""
    parts = [f"node {e.node} fractured (v = {e.eigenvalue:.3g} N)" for e in record.events]
    parts += [f"a piece of {d['node_count']} nodes came loose" for d in record.detached_pieces]
    return f"step {record.step}: " + ", ".join(parts) if parts else ""


@dataclass(frozen=True)
class SessionStatus:
    """What a window shows of a session besides its snapshot (see SimSession): fracture_count,
    steps_per_second, halted, end, resets (how many times the session was reset); finished: the
    run is over."""

    fracture_count: int = 0
    steps_per_second: float = 0.0
    halted: bool = False
    end: str = ""
    resets: int = 0

    @property
    def finished(self) -> bool:
        return bool(self.end)


class SimSession:
    """Steps one Simulator for a viewer.

    steps_per_frame: most steps per :meth:`advance`. budget_s: a batch stops early once it has
    taken this long (None: no limit), so a frame never waits for many slow steps.
    steps, until: the run's length and stop condition (run.steps, run.until; None: no limit), as
    ``warp-paper run`` applies them: once the run is over the session steps no more.
    snapshot: the latest SceneSnapshot. message: the last fracture or stop. halted: the
    simulation raised and cannot step again until :meth:`reset`. end: why the run is over ('' while
    it goes on); finished: it is (until :meth:`reset`). fracture_count: events so far.
    steps_per_second: measured over the last batch.
    """

    def __init__(self, sim: Simulator, steps_per_frame: int = 1, budget_s: Optional[float] = None,
                 steps: Optional[int] = None, until: str = "steps"):
        self.sim = sim
        self.steps_per_frame = steps_per_frame
        self.budget_s = budget_s
        self.steps, self.until = steps, until
        self.end = ""
        self._taker = SnapshotTaker(sim)
        self._record: Optional[StepRecord] = None
        self.message = ""
        self.resets = 0  # how many times reset() ran (the window's r key)
        self.halted = False
        self.steps_per_second = 0.0
        self.snapshot: SceneSnapshot = self._taker.take()

    @property
    def fracture_count(self) -> int:
        return len(self.sim.events)

    @property
    def finished(self) -> bool:
        return bool(self.end)

    @property
    def over(self) -> bool:
        """No more steps: the run is finished or the simulation halted."""
        return self.finished or self.halted

    def status(self) -> SessionStatus:
        return SessionStatus(self.fracture_count, self.steps_per_second, self.halted, self.end, self.resets)

    def run_command(self, name: str, *args):
        """Run the method ``name`` of :data:`COMMANDS` with ``args``; any other name is refused."""
        if name not in COMMANDS:
            raise ValueError(f"unknown session command {name!r}; choose from {', '.join(COMMANDS)}")
        return getattr(self, name)(*args)

    def advance(self, steps: Optional[int] = None) -> SceneSnapshot:
        """Run up to ``steps`` (default steps_per_frame) steps within the time budget."""
        steps = self.steps_per_frame if steps is None else steps
        start = time.perf_counter()
        done = 0
        while done < steps and not self.over:
            self._step()
            done += 1
            if self.budget_s is not None and time.perf_counter() - start > self.budget_s:
                break
        if done:
            self.steps_per_second = done / max(time.perf_counter() - start, 1e-9)
        return self.refresh()

    def _step(self) -> None:
        try:
            self._record = self.sim.step()
        except SimulationError as exc:
            self.halted = True
            self.message = f"stopped: {exc}"
            return
        note = describe_step(self._record)
        if note:
            self.message = note
        self.end = self._end_of_run(self._record)
        if self.end:
            self.message = f"{note + '; ' if note else ''}run over: {self.end}"

    def _end_of_run(self, record: StepRecord) -> str:
        """Why the run is over after ``record``'s step, or '' while it goes on."""
        if self.steps is not None and self.sim.state.step >= self.steps:
            return f"{self.steps} steps done"
        if self.sim.stops(record, self.until):
            return "the sheet separated" if self.until == "separated" else f"no fracture in step {record.step}"
        return ""

    def refresh(self) -> SceneSnapshot:
        """Take a new snapshot now (after a drag or a reset) and return it."""
        self.snapshot = self._taker.take(self._record, self.message)
        return self.snapshot

    def reset(self) -> SceneSnapshot:
        """Back to the initial sheet (Simulator.reset)."""
        self.sim.reset()
        self._record = None
        self.halted, self.end = False, ""
        self.message = "reset"
        self.resets += 1
        return self.refresh()

    def set_drag(self, node: Optional[int], target=None, stiffness: float = 0.0) -> None:
        """Pull ``node`` toward ``target`` [m] with a spring (None releases it)."""
        self.sim.set_drag(node, target, stiffness)
