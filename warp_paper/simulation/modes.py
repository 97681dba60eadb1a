"""The two modes of a run (docs/method.md section 10), as the few things the step asks a mode.

``paper`` follows the paper: K is assembled at the current positions, the load is applied once
per step and the nodes move by the solved u, so deformation accumulates. ``elastic`` assembles K
at the rest configuration and scales the loads by a factor that grows with simulated time
(load_rate per second), so results depend on time, not on the step count.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from warp_paper.kernels import parallel

from ..errors import SimulationError
from ..fem.pattern import StiffnessPattern
from ..model import Control, Model, NodeMap, State

__all__ = ["StepFrame", "PaperMode", "ElasticMode", "MODES"]


@dataclass(eq=False)
class StepFrame:
    """What the step's phases share, from its preparation: the nodes in the solve (node_solved,
    (N,) bool), the configuration K is assembled at (x, (N, 2)), the simulated time the step
    reaches and the load factor there, the stiffness pattern, the load (N, 2) and the prescribed
    displacements (N, 2) or None."""

    node_solved: np.ndarray
    x: np.ndarray
    sim_time: float
    load_factor: float
    pattern: StiffnessPattern
    node_load: np.ndarray
    prescribed: Optional[np.ndarray]


class PaperMode:
    """The paper's mode: K at the current positions, deformation accumulating step by step."""

    name = "paper"

    def load_factor(self, control: Control, t: float) -> float:
        """The load is applied once per step, whole."""
        return 1.0

    def configuration(self, model: Model, state: State) -> np.ndarray:
        """K is assembled at the current positions."""
        return state.node_position

    def matrix_version(self, stiffness_version: int) -> Optional[tuple]:
        """None: the nodes move every step, so no two steps' K are known to be equal."""
        return None

    def shown_displacement(self, u: np.ndarray, frame: StepFrame, state: State) -> np.ndarray:
        """The step's own displacement."""
        return u

    def recorded_position(self, x: np.ndarray) -> np.ndarray:
        """The state's own position array, which the step replaces and never changes."""
        return x

    def check(self, inverted_triangle: int, step: int) -> None:
        """A triangle that inverts under the load stops the run (the nodes are moved by u)."""
        if inverted_triangle >= 0:
            raise SimulationError(f"step {step}: triangle {inverted_triangle} inverted under the load "
                                  "(reduce the load or the step size)")

    def advance(self, state: State, frame: StepFrame, u: np.ndarray, node_map: Optional[NodeMap]) -> State:
        """Move the nodes by u. The rebuild came first (the cut is decided in rest coordinates), so
        the positions are written once, at their new size, the appended nodes interpolated as
        :meth:`State.remapped` does."""
        x = frame.x
        n, k = x.shape[0], 0 if node_map is None else node_map.node_source.shape[0]
        position, displacement = np.empty((n + k, 2)), np.empty((n + k, 2))
        d = state.node_displacement

        def add(a: int, b: int) -> None:  # the two sums of a range of rows (on the host's cores on a large mesh)
            np.add(x[a:b], u[a:b], out=position[a:b])
            np.add(d[a:b], u[a:b], out=displacement[a:b])

        parallel.host_rows(add, n)
        if k:
            position[n:] = node_map.appended(position[:n])
            displacement[n:] = node_map.appended(displacement[:n])
        return State(position, displacement, time=frame.sim_time, step=state.step + 1)


class ElasticMode:
    """Linear elasticity under a load factor growing with simulated time: K at rest."""

    name = "elastic"

    def load_factor(self, control: Control, t: float) -> float:
        """load_rate * t."""
        return control.load_rate * t

    def configuration(self, model: Model, state: State) -> np.ndarray:
        """K is assembled at the rest configuration."""
        return model.node_rest_position

    def matrix_version(self, stiffness_version: int) -> Optional[tuple]:
        """K at rest changes only when a rebuild changes the mesh."""
        return ("rest", stiffness_version)

    def shown_displacement(self, u: np.ndarray, frame: StepFrame, state: State) -> np.ndarray:
        """u where solved; detached pieces keep the displacement they had."""
        return np.where(frame.node_solved[:, None], u, state.node_displacement)

    def recorded_position(self, x: np.ndarray) -> np.ndarray:
        """A copy of the rest positions (the model's array, which a rebuild may reuse)."""
        return x.copy()

    def check(self, inverted_triangle: int, step: int) -> None:
        """Nothing stops an elastic run: the shown configuration is rest + u, K stays at rest."""

    def advance(self, state: State, frame: StepFrame, u: np.ndarray, node_map: Optional[NodeMap]) -> State:
        """Show rest + u (detached pieces keep the position they had), on the rebuilt numbering
        when the step tore (frame.x: the rest positions of the mesh before the rebuild)."""
        displacement = np.where(frame.node_solved[:, None], u, state.node_displacement)
        moved = State(frame.x + displacement, displacement, time=frame.sim_time, step=state.step + 1)
        return moved if node_map is None else moved.remapped(node_map)


MODES = {"paper": PaperMode(), "elastic": ElasticMode()}
"""Mode name (``run.mode``) -> its strategy."""
