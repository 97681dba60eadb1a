"""scipy: scipy.sparse.linalg.spsolve, a direct solve fresh every call (a reference and a peer;
docs/method.md section 13)."""

from __future__ import annotations

import time

import numpy as np
import warp as wp

from ..errors import SingularSystemError
from ..model import NodeMap
from .base import LinearSystem, SolveResult
from .cholmod import FactorStats
from .config import SolverConfig

__all__ = ["ScipySolver"]


class ScipySolver:
    """scipy.sparse.linalg.spsolve on the full symmetric matrix, fresh every call (it keeps
    nothing between solves, so a rebuild is nothing to it). ``device``: the step's Warp device
    (spsolve runs on the host)."""

    name = "scipy"

    def __init__(self, device: wp.Device, config: SolverConfig = SolverConfig()):
        self.stats = FactorStats()

    def notify_topology_changed(self, node_map: NodeMap, touched_nodes: np.ndarray) -> None:
        """Nothing to follow: every solve starts afresh."""

    def solve(self, system: LinearSystem) -> SolveResult:
        from scipy.sparse.linalg import spsolve

        if system.pattern.free_count == 0:
            return SolveResult(system.expand(np.zeros(0)))
        t0 = time.perf_counter()
        x = spsolve(system.matrix().tocsc(), system.rhs)
        if not np.all(np.isfinite(x)):
            raise SingularSystemError("stiffness matrix is singular (spsolve returned non-finite values)")
        self.stats.factorizations += 1
        self.stats.last_factored, self.stats.factor_seconds = True, self.stats.factor_seconds + time.perf_counter() - t0
        return SolveResult(system.expand(x))
