"""The step and the run: :class:`Simulator` owns a model, its control and state, and steps them
(``simulator``); the [run] table (``config``); the two modes (``modes``); what the step derives
from the topology (``topology_cache``)."""

from .config import UNTIL, RunConfig
from .simulator import Simulator, SimulatorSnapshot, StepRecord

__all__ = ["RunConfig", "UNTIL", "Simulator", "SimulatorSnapshot", "StepRecord"]
