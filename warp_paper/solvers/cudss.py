"""NVIDIA's cuDSS sparse direct solver on the GPU (through nvmath-python's bindings): the solver
'cudss' (docs/method.md section 13.3).

It keeps its factor as the sksparse solver does (:mod:`.cholmod_update`), with cuDSS in place of
CHOLMOD: a Cholesky factor F of the extended matrix [K_ff 0; 0 s I] on the device, one analysis
(reordering and symbolic factorisation) per pattern, a numeric refactorisation on the kept
analysis while the pattern holds, and CG preconditioned by F, warm-started from the last
solution, while F is stale. cuDSS has no rank update, so after a tear F keeps the rows it was
made with (the DOFs a tear appends sit on spare identity slots) and CG makes up the difference;
F is analysed and factored afresh once CG takes more than ``refactor_after`` iterations, when
the spare slots run out, when the DOFs it holds are no longer a prefix of the system's, and when
CG does not converge. While the matrix F factors is the system's (same version, no tear since),
the solve is one direct solve on it.

The matrix is handed to cuDSS as the upper triangle in CSR, which is the lower CSC the step's
:class:`~.lower_matrix.LowerMatrix` keeps, read by rows. The factor, the right-hand side and the
solution live on the solver's CUDA device; CG runs on the host, each preconditioner application
one upload, one cuDSS solve and one download.
"""

from __future__ import annotations

import time

import numpy as np
import warp as wp

from ..errors import InputError, SimulationError, SingularSystemError
from ..fem.cholesky import SINGULAR_PIVOT
from ..fem.pattern import StiffnessPattern
from .cholmod_update import CholmodUpdateSolver
from .config import SolverConfig

__all__ = ["CudssSolver", "CudssFactor", "available", "unavailable", "failure", "MISSING"]

MISSING = ("solver 'cudss' needs NVIDIA's cuDSS through nvmath-python: pip install 'warp-paper[cudss]' "
           "(nvmath-python with the CUDA 13 libraries)")
"""The error's text where nvmath-python or the cuDSS library is not installed."""

_CUDA_R_64F, _CUDA_R_32I = 1, 10  # cudaDataType_t
_LIBRARY_MAJOR = 0  # libraryPropertyType MAJOR_VERSION

_handles: dict = {}  # device alias -> the cuDSS library handle made on it (one per process and device)


def _binding():
    """(nvmath's cuDSS binding, None) where it imports and finds the cuDSS library, else (None, why)."""
    try:
        from nvmath.bindings import cudss
        cudss.get_property(_LIBRARY_MAJOR)  # loads libcudss: fails here where it is not installed
    except Exception as exc:  # ImportError, or the binding's error for a library it cannot load
        return None, f"{type(exc).__name__}: {exc}"
    return cudss, None


def available() -> bool:
    """Whether nvmath-python's cuDSS binding imports and finds the cuDSS library."""
    return _binding()[0] is not None


def unavailable(device: wp.Device | None = None) -> str | None:
    """Why solver 'cudss' cannot run here (on ``device``, when given), or None when it can."""
    cudss, why = _binding()
    if cudss is None:
        return f"{MISSING}; importing it failed with {why}"
    if device is not None and not device.is_cuda:
        return f"solver 'cudss' runs on a CUDA GPU; this run's device is {device.alias} (set run.device = \"cuda\")"
    if device is None and not wp.is_cuda_available():
        return "solver 'cudss' runs on a CUDA GPU, and Warp finds none here"
    return None


def failure(phase: str, exc: Exception, dofs: int) -> str:
    """The error's text for cuDSS's ``exc`` in ``phase`` (a Phase name) on a system of ``dofs``."""
    text = f"cuDSS's {phase.lower()} failed on {dofs} DOFs ({exc})"
    if "ALLOC_FAILED" in str(exc):
        text += ": the factor does not fit in the GPU's free memory; use a smaller sheet or solver 'warp-amg'"
    return text


def _handle(cudss, device: wp.Device):
    """The cuDSS handle of ``device``, made on first use."""
    if device.alias not in _handles:
        with wp.ScopedDevice(device):
            _handles[device.alias] = cudss.create()
    return _handles[device.alias]


class CudssFactor:
    """A cuDSS Cholesky factor of the extended lower CSC ``lower_ext`` (its first ``covered`` DOFs
    real), analysed and factored on ``device``; refactored in place for new values on the same
    structure. SingularSystemError when the matrix is not positive definite."""

    def __init__(self, device: wp.Device, lower_ext, covered: int, permutation: np.ndarray | None = None):
        self._cudss, _ = _binding()
        cudss = self._cudss
        self.device, self.covered = device, covered
        self.size = n = lower_ext.shape[0]
        self.indptr = lower_ext.indptr.astype(np.int32)
        self.indices = lower_ext.indices.astype(np.int32)
        self._matrix = self._config = self._data = None
        self.seconds: dict = {}  # cuDSS phase name -> seconds of its last run
        with wp.ScopedDevice(device):
            self._handle = _handle(cudss, device)
            self._row_start = wp.array(self.indptr, dtype=wp.int32, device=device)
            self._columns = wp.array(self.indices, dtype=wp.int32, device=device)
            self._values = wp.array(lower_ext.data, dtype=wp.float64, device=device)
            self._b = wp.zeros(n, dtype=wp.float64, device=device)
            self._x = wp.zeros(n, dtype=wp.float64, device=device)
            self._config = cudss.config_create()
            deterministic = np.ones(1, dtype=np.int32)  # the same factor and solution bits on every run
            cudss.config_set(self._config, cudss.ConfigParam.DETERMINISTIC_MODE, deterministic.ctypes.data, 4)
            self._data = cudss.data_create(self._handle)
            self._matrix = cudss.matrix_create_csr(
                n, n, int(self.indptr[-1]), self._row_start.ptr, 0, self._columns.ptr, self._values.ptr,
                _CUDA_R_32I, _CUDA_R_32I, _CUDA_R_64F, cudss.MatrixType.SPD, cudss.MatrixViewType.UPPER,
                cudss.IndexBase.ZERO)  # row and column index types, then the values' type
            self._dense_b = cudss.matrix_create_dn(n, 1, n, self._b.ptr, _CUDA_R_64F, cudss.Layout.COL_MAJOR)
            self._dense_x = cudss.matrix_create_dn(n, 1, n, self._x.ptr, _CUDA_R_64F, cudss.Layout.COL_MAJOR)
            if permutation is not None:  # a fill-reducing order to take instead of cuDSS's own reordering
                self._permutation = np.ascontiguousarray(permutation, dtype=np.int32)
                cudss.data_set(self._handle, self._data, cudss.DataParam.USER_PERM, self._permutation.ctypes.data,
                               self._permutation.nbytes)
            self._execute(cudss.Phase.ANALYSIS)
            self._factorize(cudss.Phase.FACTORIZATION)

    def diagonal(self) -> np.ndarray:
        """The factor's diagonal L_ii, as cuDSS reports it (in the matrix's order)."""
        diagonal = np.empty(self.size)
        written = np.zeros(1, dtype=np.uint64)
        self._cudss.data_get(self._handle, self._data, self._cudss.DataParam.DIAG, diagonal.ctypes.data,
                             diagonal.nbytes, written.ctypes.data)
        return diagonal

    def permutation(self) -> np.ndarray:
        """The fill-reducing order cuDSS's analysis chose (or was given)."""
        perm = np.empty(self.size, dtype=np.int32)
        written = np.zeros(1, dtype=np.uint64)
        self._cudss.data_get(self._handle, self._data, self._cudss.DataParam.PERM_REORDER_ROW, perm.ctypes.data,
                             perm.nbytes, written.ctypes.data)
        return perm

    def same_structure(self, lower_ext) -> bool:
        """Whether ``lower_ext`` has this factor's structure (so it can be refactored in place)."""
        return (lower_ext.shape[0] == self.size and np.array_equal(lower_ext.indptr, self.indptr)
                and np.array_equal(lower_ext.indices, self.indices))

    def refactor(self, lower_ext) -> None:
        """Factor the new values of a matrix of this structure on the kept analysis."""
        with wp.ScopedDevice(self.device):
            self._values.assign(lower_ext.data)
            self._factorize(self._cudss.Phase.REFACTORIZATION)

    def solve(self, r: np.ndarray) -> np.ndarray:
        """F^-1 r for r over the first len(r) DOFs (the rest of the extension is zero)."""
        padded = np.zeros(self.size)
        padded[: r.shape[0]] = r
        with wp.ScopedDevice(self.device):
            self._b.assign(padded)
            self._execute(self._cudss.Phase.SOLVE)
            return self._x.numpy()[: r.shape[0]]

    def _execute(self, phase) -> None:
        """Run one cuDSS phase on the device's Warp stream, to its end (its seconds in ``seconds``)."""
        cudss = self._cudss
        t0 = time.perf_counter()
        stream = wp.get_stream(self.device)
        cudss.set_stream(self._handle, stream.cuda_stream)
        try:
            cudss.execute(self._handle, phase, self._config, self._data, self._matrix, self._dense_x, self._dense_b)
        except cudss.cuDSSError as exc:
            raise SimulationError(failure(phase.name, exc, self.covered)) from exc
        wp.synchronize_stream(stream)
        self.seconds[phase.name.lower()] = time.perf_counter() - t0

    def _factorize(self, phase) -> None:
        """Run a factorisation phase; SingularSystemError where cuDSS met a pivot that is not positive."""
        self._execute(phase)
        info = np.zeros(1, dtype=np.int32)
        written = np.zeros(1, dtype=np.uint64)
        self._cudss.data_get(self._handle, self._data, self._cudss.DataParam.INFO, info.ctypes.data, 4,
                             written.ctypes.data)
        why = f"cuDSS stopped at pivot {info[0]}" if info[0] != 0 else self._small_pivots()
        if why is not None:
            raise SingularSystemError(f"stiffness matrix is not positive definite ({why}); "
                                      "is every piece held by at least two fixed nodes?")

    def _small_pivots(self) -> str | None:
        """Why the factor is of a singular matrix (its pivots, as fem.cholesky judges CHOLMOD's), or
        None. A rigid-body mode left in the solve does not stop a Cholesky factorisation: its pivot
        is at rounding level. cuDSS reports the factor's diagonal, L_ii, whose squares are the pivots."""
        pivot = np.abs(self.diagonal()) ** 2
        if pivot.min() > SINGULAR_PIVOT * pivot.max():
            return None
        return f"smallest pivot {pivot.min():.3g}, largest {pivot.max():.3g}"

    def free(self) -> None:
        """Release cuDSS's objects (the arrays go with the factor)."""
        cudss = self._cudss
        if cudss is None:
            return
        with wp.ScopedDevice(self.device):
            for matrix in (getattr(self, "_dense_x", None), getattr(self, "_dense_b", None), self._matrix):
                if matrix is not None:
                    cudss.matrix_destroy(matrix)
            if self._data is not None:
                cudss.data_destroy(self._handle, self._data)
            if self._config is not None:
                cudss.config_destroy(self._config)
        self._cudss = None
        self._row_start = self._columns = self._values = self._b = self._x = None  # the device arrays

    def __del__(self):
        try:
            self.free()
        except Exception:  # at interpreter exit the binding may be gone already
            pass


class CudssSolver(CholmodUpdateSolver):
    """cuDSS's Cholesky factor kept across steps and tears, CG on it while it is stale (module
    docstring).

    Options (``config``, the [solver] table's ``cudss_`` keys): rtol, CG's relative residual
    ||K u - b|| <= rtol ||b||; max_iterations, CG's limit before the factor is made afresh;
    refactor_after, the CG iterations past which the next solve refactors; spare_min and
    spare_fraction, the spare slots of a new analysis. ``device``: a CUDA device. InputError
    where nvmath-python or cuDSS is not installed, or the device is not a GPU.
    """

    name = "cudss"

    def __init__(self, device: wp.Device, config: SolverConfig = SolverConfig()):
        why = unavailable(device)
        if why is not None:
            raise InputError(why)
        self.device = device
        self.rtol, self.max_iterations = config.cudss_rtol, config.cudss_max_iterations
        self.spare_min, self.spare_fraction = config.cudss_spare_min, config.cudss_spare_fraction
        self.simplicial_below, self.adaptive = 0, False
        self.refactor_after = config.cudss_refactor_after
        self.start_over()

    def _new_factor(self, pattern: StiffnessPattern, lower_ext, n: int, analyse: bool):
        """F of ``lower_ext``: the kept factor refactored where the analysis holds, else a new one."""
        old = self._factor
        self._factor = None  # until a factor stands: a failed one is not kept
        if not analyse and old is not None and old.same_structure(lower_ext):
            try:
                old.refactor(lower_ext)
            except Exception:
                old.free()
                raise
            old.covered = n
            return old
        if old is not None:
            old.free()  # its device memory too, before the new analysis asks for its own
        factor = CudssFactor(self.device, lower_ext, n)
        self._analysed = pattern
        self.stats.analyses += 1
        return factor

    def _update(self, pattern: StiffnessPattern, values: np.ndarray, tri_nodes) -> None:
        """cuDSS has no rank update: the touched rows stay as F was made, and CG corrects for them
        until F is refactored."""
