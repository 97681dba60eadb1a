"""The linear solvers bench_solvers.py times beside the project's own: direct strategies that factor
every changed system (CHOLMOD through scikit-sparse, MKL Pardiso through pypardiso, scipy's
SuperLU), each implementing the solver interface (warp_paper.solvers.base.LinearSolver).

Each keeps its analysis while the pattern is the same object (a rebuild makes a new one), factors
numerically when the values change, and solves directly; a system with the version of the one
factored, and no rebuild since, reuses the factor (elastic mode between rebuilds).
"""

from __future__ import annotations

import ctypes

import numpy as np

from warp_paper.solvers import SolveResult
from warp_paper.solvers.cholmod import FactorStats
from warp_paper.solvers.lower_matrix import LowerMatrix


class _Direct:
    """The common bookkeeping: which analysis and factor can be kept for the next system."""

    name = "direct"

    def __init__(self):
        self.stats = FactorStats()
        self._pattern = self._key = self._lower = None
        self._rebuilt = False
        self.analyses = 0

    def notify_topology_changed(self, node_map, touched_nodes) -> None:
        self._rebuilt = True

    def solve(self, system) -> SolveResult:
        pattern = system.pattern
        if pattern.free_count == 0:
            return SolveResult(system.expand(np.zeros(0)))
        same_pattern = pattern is self._pattern
        version = system.version
        if not (same_pattern and version is not None and version == self._key and not self._rebuilt):
            if not same_pattern:
                self._lower = LowerMatrix(pattern)
                self._analyse(self._lower.csc(system.values))
                self._pattern = pattern
                self.analyses += 1
            self._factor(self._lower.csc(system.values))
            self._key, self._rebuilt = version, False
            self.stats.factorizations += 1
            self.stats.last_factored = True
        else:
            self.stats.last_factored = False
        return SolveResult(system.expand(self._solve(system.rhs)))


class SksparseDirect(_Direct):
    """CHOLMOD (scikit-sparse): analyze once per pattern, cholesky_inplace for new values."""

    name = "sksparse-direct"

    def __init__(self, mode: str = "auto"):
        super().__init__()
        from sksparse import cholmod

        self._cholmod, self.mode = cholmod, mode

    def _analyse(self, lower):
        self._symbolic = self._cholmod.analyze(lower, mode=self.mode)

    def _factor(self, lower):
        self._f = self._symbolic.copy()
        self._f.cholesky_inplace(lower)

    def _solve(self, rhs):
        return self._f.solve_A(rhs)


class PardisoDirect(_Direct):
    """MKL Pardiso (pypardiso's library), real SPD (mtype 2): phase 11 (analysis) once per
    pattern, 22 (numeric) for new values, 33 (solve). The lower CSC is Pardiso's upper CSR."""

    name = "pardiso-direct"

    def __init__(self):
        super().__init__()
        import pypardiso

        self._lib = pypardiso.PyPardisoSolver().libmkl.pardiso
        self._lib.argtypes = [ctypes.c_void_p] * 16
        self._lib.restype = None
        self._handle = np.zeros(64, dtype=np.int64)
        self._iparm = np.zeros(64, dtype=np.int32)
        self._iparm[0], self._iparm[1], self._iparm[34] = 1, 2, 1  # own iparm, METIS ordering, 0-based
        self._perm = np.zeros(1, dtype=np.int32)

    def _call(self, phase, lower, b=None):
        n = lower.shape[0]
        b = np.zeros(n) if b is None else np.ascontiguousarray(b, dtype=np.float64)
        x, error = np.zeros(n), ctypes.c_int32(0)

        def i32(v):
            return ctypes.byref(ctypes.c_int32(v))

        self._lib(self._handle.ctypes.data, i32(1), i32(1), i32(2), i32(phase), i32(n), lower.data.ctypes.data,
                  self._indptr.ctypes.data, self._indices.ctypes.data, self._perm.ctypes.data, i32(1),
                  self._iparm.ctypes.data, i32(0), b.ctypes.data, x.ctypes.data, ctypes.byref(error))
        if error.value:
            raise RuntimeError(f"pardiso phase {phase} failed with error {error.value}")
        return x

    def _analyse(self, lower):
        if self.analyses:
            self._call(-1, self._current)  # release the previous analysis
        self._indptr, self._indices = lower.indptr.astype(np.int32), lower.indices.astype(np.int32)
        self._call(11, lower)

    def _factor(self, lower):
        self._current = lower
        self._call(22, lower)

    def _solve(self, rhs):
        return self._call(33, self._current, rhs)


class SuperLUDirect(_Direct):
    """scipy's SuperLU (splu) on the full symmetric matrix, factored afresh for each system."""

    name = "scipy-splu"

    def _analyse(self, lower):
        pass

    def _factor(self, lower):
        from scipy.sparse.linalg import splu

        full = (lower + lower.T).tocsc()
        full.setdiag(lower.diagonal())
        self._lu = splu(full)

    def _solve(self, rhs):
        return self._lu.solve(rhs)
