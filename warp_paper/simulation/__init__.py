"""The step and the run: :class:`Simulator` owns a model, its control and state, and steps them."""

from .simulator import SimConfig, Simulator, SimulatorSnapshot, StepRecord

__all__ = ["SimConfig", "Simulator", "SimulatorSnapshot", "StepRecord"]
