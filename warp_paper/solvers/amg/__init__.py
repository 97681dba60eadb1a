"""warp-amg: CG on the Warp device preconditioned by a smoothed-aggregation multigrid V-cycle."""

from .solver import AMGStats, WarpAMGSolver, rigid_body_modes

__all__ = ["WarpAMGSolver", "AMGStats", "rigid_body_modes"]
