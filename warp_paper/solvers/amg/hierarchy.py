"""warp-amg's multigrid hierarchy and its V-cycle (docs/method.md section 13).

The coarse levels are built once by PyAMG's smoothed aggregation on the host, with the plane's
rigid-body modes as near-null space, and uploaded (krylov.DeviceMatrix, values in float32 or
float64). The fine level is matrix-free (:class:`~warp_paper.solvers.amg.fine.FineLevel`) and
runs over all 2N DOFs, so the fine prolongation P0 has a row per DOF, 0 at the unsolved ones.

A rebuild appends DOFs; :meth:`Hierarchy.follow` gives each its sources' interpolated row of P0
(so both sides of a new crack stay in the coarse space), and :meth:`Hierarchy.appended` puts those
rows on the device as one more prolongation / restriction pair.

A set-up runs with NumPy's global generator seeded (and restored after), so the same system always
gets the same hierarchy: the spectral radius estimates start from random vectors. Each level's
spectral radius rho(D^-1 A) is estimated once: PyAMG's prolongation smoother and the V-cycle's
Jacobi weight need the same one (:func:`_shared_radii`).
"""

from __future__ import annotations

import threading
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Optional

import numpy as np
import warp as wp

from warp_paper.kernels.solvers import krylov
from warp_paper.kernels.solvers.krylov import Product

from .fine import FineLevel
from .vectors import DeviceVectors

__all__ = ["Level", "AppendedRows", "HierarchyOptions", "Hierarchy", "rigid_body_modes"]


RANDOM_SEED = 0
"""The seed of NumPy's global generator while a hierarchy is built (module docstring)."""


@contextmanager
def _fixed_random_state():
    """NumPy's global generator seeded with RANDOM_SEED inside, restored after. PyAMG's spectral
    radius estimates (its smoother's and the levels' Jacobi weights) start from np.random.rand
    vectors: unseeded, the same system got another hierarchy on each set-up, and a run's bits (a
    resumed run's too) changed from run to run."""
    state = np.random.get_state()
    np.random.seed(RANDOM_SEED)
    try:
        yield
    finally:
        np.random.set_state(state)


_radii_lock = threading.Lock()


@contextmanager
def _shared_radii(fine_size: int, fine_rho: float):
    """Inside, PyAMG's estimates of rho(D^-1 A_k) (its Jacobi prolongation smoother's, one per
    level it smooths a prolongation on) share those of the V-cycle's Jacobi weights, which are
    the same radii (D^-1 A and D^-1/2 A D^-1/2 have one spectrum): the fine level's, estimated
    before PyAMG runs, is handed to it, and PyAMG's on the coarser levels are recorded, by level
    size, into the dict yielded. Each radius is then estimated once (at 1e6 triangles they were
    1.5 s of an 8.2 s set-up on the CPU, every level's estimated twice). The estimator is
    replaced in PyAMG's smoothing module for the block (under a lock: the module is the process's)."""
    from pyamg.aggregation import smooth

    radii: dict[int, float] = {}
    estimate = smooth.approximate_spectral_radius

    def shared(A, *args, **kwargs):
        n = A.shape[0]
        if n == fine_size:
            return fine_rho
        radii[n] = rho = estimate(A, *args, **kwargs)
        return rho

    with _radii_lock:
        smooth.approximate_spectral_radius = shared
        try:
            yield radii
        finally:
            smooth.approximate_spectral_radius = estimate


def _diagonal(A) -> np.ndarray:
    """A's diagonal, inf where it is not positive (a zero column of P, a rank-deficient aggregate:
    that DOF is not smoothed)."""
    d = A.diagonal()
    return np.where(d > 0, d, np.inf)


def rigid_body_modes(x: np.ndarray) -> np.ndarray:
    """(2N, 3) the plane's rigid-body modes at positions x (N, 2): the two translations and the
    rotation, in interleaved (x, y) DOF order; smoothed aggregation's near-null space."""
    B = np.zeros((2 * len(x), 3))
    B[0::2, 0], B[1::2, 1] = 1.0, 1.0
    B[0::2, 2], B[1::2, 2] = -x[:, 1], x[:, 0]
    return B


@dataclass(eq=False)
class Level:
    """A coarse level on the device: its matrix, the prolongation from the next level and the
    restriction to it (krylov.DeviceMatrix), the damped Jacobi scaling, and its work vectors."""

    A: Optional[krylov.DeviceMatrix]
    P: Optional[krylov.DeviceMatrix]
    R: Optional[krylov.DeviceMatrix]
    w: Optional[wp.array]
    b: wp.array
    x: wp.array
    x2: wp.array
    r: wp.array


@dataclass(eq=False)
class AppendedRows:
    """The fine prolongation's rows of the DOFs appended since the set-up, on the device: for the
    mask ``tail`` of those DOFs, P_ext (rows of unsolved DOFs zeroed) and its transpose R_ext."""

    tail: np.ndarray
    P: krylov.DeviceMatrix
    R: krylov.DeviceMatrix


@dataclass
class HierarchyOptions:
    """How the hierarchy is built: PyAMG's strength threshold ``theta``, the coarsest size
    ``max_coarse``, the Jacobi damping ``omega`` (divided by each level's rho(D^-1 A)) and the
    ``precision`` of the stored values."""

    theta: float
    max_coarse: int
    omega: float
    precision: str


class Hierarchy:
    """The levels of one set-up (module docstring).

    levels: the :class:`Level` list, the fine one first (its A is the matrix-free fine level).
    coarse_inverse: the coarsest level's dense inverse on the device. fine_weight: omega / rho of
    the fine level. mask: the (2N,) int32 mask the hierarchy was built for. sizes: each level's
    order. P0: the host fine prolongation over the set-up's 2N DOFs (None with a single level),
    P0_device its device copy. appended_version: changes whenever :meth:`appended` makes new
    device rows (a captured CG iteration depends on them).
    """

    def __init__(self, device: wp.Device, options: HierarchyOptions):
        self.device, self.options = device, options
        self.levels: list[Level] = []
        self.coarse_inverse: Optional[wp.array] = None
        self.fine_weight = 1.0
        self.mask: Optional[np.ndarray] = None
        self.sizes: tuple = ()
        self.P0 = None
        self.P0_device: Optional[krylov.DeviceMatrix] = None
        self._P0_ext = None  # host rows of the DOFs appended since the set-up (interpolated from their sources)
        self._appended: Optional[AppendedRows] = None
        self.appended_version = 0

    @classmethod
    def build(cls, device: wp.Device, options: HierarchyOptions, K, x: np.ndarray, mask: np.ndarray) -> "Hierarchy":
        """The hierarchy of the reduced matrix ``K`` (scipy CSR, duplicates summed) at positions
        ``x`` (N, 2) for the solved DOFs ``mask`` (2N,)."""
        import pyamg

        self = cls(device, options)
        with _fixed_random_state():  # the same system, the same hierarchy (module docstring)
            n_full = mask.shape[0]
            solved = np.flatnonzero(mask)  # full index of each reduced DOF (ascending)
            # The host's peak memory at 1e6 triangles is this set-up's: each step below holds no more
            # than it needs. The fine weight first, while only K is held (its spectral radius's Krylov
            # vectors are the size of PyAMG's own transients).
            fine_rho, _ = self._radius(K)
            self.fine_weight = options.omega / fine_rho
            B = rigid_body_modes(x)[solved]  # the full-size modes are not held through PyAMG
            with _shared_radii(K.shape[0], fine_rho) as radii:
                ml = pyamg.smoothed_aggregation_solver(K, B=B, max_coarse=options.max_coarse, max_levels=12,
                                                       keep=False, strength=("symmetric", {"theta": options.theta}))
            del K, B
            count = len(ml.levels)
            self.sizes = tuple(lvl.A.shape[0] for lvl in ml.levels)
            coarse = ml.levels[-1].A.toarray()
            for lvl in ml.levels:  # PyAMG's restrictions (R = P') and near-null spaces: the device rows are made from P
                lvl.R = lvl.B = None
            ml.levels[0].A = None  # K: the fine level is matrix-free
            if count > 1:
                self._set_fine_prolongation(ml.levels[0].P, solved, n_full)
            for k in range(count):
                self.levels.append(self._level(k, ml.levels[k], count, radii))
                ml.levels[k] = None  # its host matrices are on the device now: the next level's copy has their room
            if count == 1:  # the whole system is the coarsest level: embed it in the 2N DOFs
                full = np.eye(n_full)
                full[np.ix_(solved, solved)] = coarse
                coarse = full
        self.coarse_inverse = wp.array(np.linalg.pinv(coarse, hermitian=True), dtype=wp.float64, device=device)
        self.mask = mask.copy()
        return self

    def _weight(self, A, radii: dict):
        """(omega / rho(D^-1 A), the diagonal D): rho as PyAMG estimated it for the level's
        prolongation (``radii``, by level size: :func:`_shared_radii`), else estimated here
        (:meth:`_radius`)."""
        rho = radii.get(A.shape[0])
        if rho is None:
            rho, d = self._radius(A)
        else:
            d = _diagonal(A)
        return self.options.omega / rho, d

    @staticmethod
    def _radius(A):
        """(rho(D^-1 A), the diagonal D), rho through the symmetric D^-1/2 A D^-1/2 (the same
        spectrum): a dense eigensolve when small."""
        from pyamg.util.linalg import approximate_spectral_radius

        d = _diagonal(A)
        s = 1.0 / np.sqrt(d)
        # S = diag(s) A diag(s) on one copy of A, scaled in place: the same bits as the two sparse
        # products, which also drop the entries that are zero, and half their memory at 1e6 triangles
        S = A.tocsr(copy=True)
        S.data *= np.repeat(s, np.diff(S.indptr))
        S.data *= s[S.indices]
        S.eliminate_zeros()
        if S.shape[0] <= 400:
            return float(np.linalg.eigvalsh(S.toarray())[-1]), d
        return approximate_spectral_radius(S, symmetric=True), d

    def _set_fine_prolongation(self, P, solved: np.ndarray, n_full: int) -> None:
        """P0 over all 2N DOFs: PyAMG's rows go to the solved DOFs, the rest stay 0."""
        import scipy.sparse as sp

        P = P.tocsr()
        counts = np.zeros(n_full, dtype=np.int64)
        counts[solved] = np.diff(P.indptr)  # ``solved`` ascends: P's rows keep their order, spread out
        indptr = np.concatenate([[0], np.cumsum(counts)])
        P0 = sp.csr_matrix((P.data, P.indices, indptr), shape=(n_full, P.shape[1]))  # P's arrays, no COO copy
        P0.sort_indices()
        self.P0, self.P0_device = P0, self.matrix(P0)

    def _level(self, k: int, lvl, count: int, radii: dict) -> Level:
        last = k == count - 1
        w, d = self._weight(lvl.A, radii) if k > 0 else (None, None)
        vec = [wp.zeros(self.sizes[k], dtype=wp.float64, device=self.device) for _ in range(4)]
        return Level(A=self.matrix(lvl.A) if k > 0 else None,
                     P=None if last else (self.matrix(lvl.P) if k > 0 else None),
                     R=None if last else self.matrix((self.P0 if k == 0 else lvl.P).T),
                     w=wp.array(w / d, dtype=wp.float64, device=self.device) if k > 0 else None,
                     b=vec[0], x=vec[1], x2=vec[2], r=vec[3])

    def matrix(self, M, layout: Optional[str] = None) -> krylov.DeviceMatrix:
        """A hierarchy matrix (scipy sparse) on the device, its values in the options' precision."""
        return krylov.DeviceMatrix(M, self.device, dtype=np.dtype(self.options.precision), layout=layout)

    def compatible(self, mask: np.ndarray) -> bool:
        """Whether the hierarchy still serves the solved DOFs ``mask``: those it was built for keep
        their flags (new DOFs may be appended; a single dense level serves its own DOFs only)."""
        old = self.mask
        if old is None or (len(self.levels) == 1 and old.shape[0] != mask.shape[0]):
            return False
        return old.shape[0] <= mask.shape[0] and np.array_equal(old, mask[: old.shape[0]])

    def follow(self, S, n_old: int) -> None:
        """A rebuild appended the DOFs whose values are ``S`` (2k, n_old) times the old ones: they
        take the interpolated rows of P0 (of the DOFs appended before them too)."""
        import scipy.sparse as sp

        if self.P0 is None or self.mask is None:
            return
        n_base = self.P0.shape[0]
        if n_old < n_base:
            return
        new = S[:, :n_base] @ self.P0
        if self._P0_ext is not None and n_old > n_base:
            new = new + S[:, n_base:] @ self._P0_ext
        self._P0_ext = new.tocsr() if self._P0_ext is None else sp.vstack([self._P0_ext, new]).tocsr()
        self._appended = None

    def appended(self, mask: np.ndarray) -> Optional[AppendedRows]:
        """The device rows of the DOFs appended since the set-up for the mask ``mask``, or None
        when there are none."""
        import scipy.sparse as sp

        n_base = self.P0.shape[0]
        if mask.shape[0] == n_base:
            return None
        if self._P0_ext is None:
            self._P0_ext = sp.csr_matrix((0, self.P0.shape[1]))
        held = self._appended
        tail = mask[n_base:]
        if held is None or not np.array_equal(held.tail, tail):
            ext = self._P0_ext[: tail.shape[0]]
            if ext.shape[0] < tail.shape[0]:  # appended without a remap: those DOFs get no coarse row
                ext = sp.vstack([ext, sp.csr_matrix((tail.shape[0] - ext.shape[0], ext.shape[1]))]).tocsr()
            ext = (sp.diags(tail.astype(np.float64)) @ ext).tocsr()
            # The restriction has a row per coarse DOF, few of them nonempty: compressed rows. Both
            # layouts are fixed, whatever the sizes, so that the CG graph's kernels stay the same.
            # R_ext from ext's entries: no pass over the coarse level's rows at a tear.
            R = krylov.DeviceMatrix.transpose_rows(ext, self.device, dtype=np.dtype(self.options.precision))
            held = self._appended = AppendedRows(tail.copy(), self.matrix(ext, layout="sell"), R)
            self.appended_version += 1
        return held

    def vcycle(self, fine: FineLevel, b0: wp.array, z: wp.array, ext: Optional[AppendedRows],
               vectors: DeviceVectors, sweeps: int) -> None:
        """z = M^-1 b0: one V-cycle, ``sweeps`` damped Jacobi sweeps on the fine level and one on
        each coarse level, before and after each coarse correction."""
        levels = self.levels
        w0 = fine.weight
        if len(levels) == 1:
            krylov.dense_apply(self.coarse_inverse, b0, z)
            return
        n_full = b0.shape[0]
        top = levels[0]
        x0, r0 = vectors.get("v_x0", n_full), vectors.get("v_r0", n_full)
        krylov.scale(w0, b0, x0)  # the first sweep, from 0
        _extra_sweeps(fine, x0, b0, w0, r0, sweeps)
        fine.apply(x0, b0, w0, Product.RESIDUAL, r0)
        n_base = self.P0.shape[0]
        top.R.apply(r0, r0, r0, Product.MULTIPLY, levels[1].b)
        if ext is not None:  # the appended DOFs' share of the restriction
            tail = r0[n_base:]
            ext.R.apply(tail, levels[1].b, tail, Product.ADD, levels[1].b)
        self._descend()
        last = levels[-1]
        krylov.dense_apply(self.coarse_inverse, last.b, last.x2)
        self._ascend()
        head = x0[:n_base] if n_full > n_base else x0
        self.P0_device.apply(levels[1].x2, head, head, Product.ADD, head)
        if ext is not None:
            tail = x0[n_base:]
            ext.P.apply(levels[1].x2, tail, tail, Product.ADD, tail)
        _extra_sweeps(fine, x0, b0, w0, r0, sweeps)
        fine.apply(x0, b0, w0, Product.SWEEP, z)

    def _descend(self) -> None:
        """Down the coarse levels: a sweep from 0, then the residual restricted to the next."""
        levels = self.levels
        for k in range(1, len(levels) - 1):
            lv, nxt = levels[k], levels[k + 1]
            krylov.scale(lv.w, lv.b, lv.x)
            lv.A.apply(lv.x, lv.b, lv.w, Product.RESIDUAL, lv.r)
            lv.R.apply(lv.r, lv.r, lv.r, Product.MULTIPLY, nxt.b)

    def _ascend(self) -> None:
        """Up the coarse levels: the next level's correction prolongated, then a sweep."""
        levels = self.levels
        for k in range(len(levels) - 2, 0, -1):
            lv, nxt = levels[k], levels[k + 1]
            lv.P.apply(nxt.x2, lv.x, lv.x, Product.ADD, lv.x)
            lv.A.apply(lv.x, lv.b, lv.w, Product.SWEEP, lv.x2)


def _extra_sweeps(fine: FineLevel, x: wp.array, b: wp.array, w: wp.array, scratch: wp.array, sweeps: int) -> None:
    """The fine-level sweeps beyond the first: x <- x + w (b - K x), through ``scratch``."""
    for _ in range(sweeps - 1):
        fine.apply(x, b, w, Product.SWEEP, scratch)
        wp.copy(x, scratch)
