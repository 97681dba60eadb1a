"""scipy: scipy.sparse.linalg.spsolve, a direct solve fresh every call (a reference and a peer;
docs/method.md section 13)."""

from __future__ import annotations

import numpy as np

from ..errors import SingularSystemError
from ..fem.pattern import StiffnessPattern
from .base import SolveStats

__all__ = ["ScipySolver"]


class ScipySolver:
    """scipy.sparse.linalg.spsolve on the full symmetric matrix, fresh every call."""

    name = "scipy"

    def __init__(self):
        self.stats = SolveStats()

    def solve(self, pattern: StiffnessPattern, values: np.ndarray, rhs: np.ndarray, key=None,
              touched_nodes=None, matvec=None, operator=None) -> np.ndarray:
        from scipy.sparse.linalg import spsolve

        if pattern.free_count == 0:
            return np.zeros(0)
        x = spsolve(pattern.to_scipy(values).tocsc(), rhs)
        if not np.all(np.isfinite(x)):
            raise SingularSystemError("stiffness matrix is singular (spsolve returned non-finite values)")
        self.stats.factorizations += 1
        return x
