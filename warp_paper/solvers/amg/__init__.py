"""warp-amg: CG on the Warp device preconditioned by a smoothed-aggregation multigrid V-cycle
(docs/method.md section 13).

- ``solver``: :class:`WarpAMGSolver`, the solver interface, the set-up policy and host transfers;
- ``hierarchy``: the levels PyAMG builds, on the device, and the V-cycle;
- ``fine``: the matrix-free fine level;
- ``cg``: the CG loop and its captured graph;
- ``warm_start``: CG's starting values, followed through rebuilds;
- ``vectors``: the device work vectors.
"""

from .hierarchy import Hierarchy, rigid_body_modes
from .solver import AMGStats, WarpAMGSolver

__all__ = ["WarpAMGSolver", "AMGStats", "Hierarchy", "rigid_body_modes"]
