"""The elastic solve on the sheet's mesh refined around its crack tips, from which the material
criterion reads K_I and K_II (docs/method.md section 17).

The refined mesh (:mod:`warp_paper.mesh.refine`) keeps every node of the sheet, so the sheet's nodal
loads, fixed DOFs and prescribed displacements apply to the same nodes; an appended node (an edge
midpoint) is fixed in a DOF where both its sources are and takes the mean of their prescribed
displacements. Edge tractions are integrated anew on the refined boundary (:mod:`warp_paper.fem.traction`);
point loads stay on their nodes. Plane-stress constant-strain triangles, assembled with NumPy and
factored with CHOLMOD (through scikit-sparse where installed, else cholespy) each time the sheet's
topology changes.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..blas import all_threads
from ..errors import SingularSystemError
from ..fem.cholesky import cholmod, singular_pivots
from ..fem.plane_stress import cst_stiffness
from ..fem.traction import traction_loads
from ..mesh.refine import RefinedMesh, refine_near
from ..model import Material

__all__ = ["REFINE_LEVELS", "REFINE_RADIUS", "RefinedSolver", "solve_refined",
           "tip_schedule"]

REFINE_LEVELS = 3
"""Levels of refinement around a tip; each halves the element size within half the radius of the
previous one."""

REFINE_RADIUS = 1.5
"""Radius of the first level, in units of the tip's mean edge length."""


def tip_schedule(size: np.ndarray) -> np.ndarray:
    """(K, REFINE_LEVELS) refinement radii [m] around tips of mean edge lengths ``size`` (K,)."""
    return REFINE_RADIUS * np.asarray(size, dtype=np.float64)[:, None] * 0.5 ** np.arange(REFINE_LEVELS)[None, :]


class RefinedSolver:
    """Solves the sheet refined around given points, keeping the refined mesh and its factor while
    the sheet's topology, the points and the eliminated DOFs stay the same (a step that tears
    nothing then costs one forward and back substitution)."""

    def __init__(self):
        self._held = None  # (key, mesh, stiffness, fixed DOFs, free DOFs, factor)

    def solve(self, node_position: np.ndarray, tri_nodes: np.ndarray, material: Material, node_load: np.ndarray,
              traction: np.ndarray, dof_fixed: np.ndarray, dof_value: np.ndarray, centre: np.ndarray,
              radius: np.ndarray) -> tuple[RefinedMesh, np.ndarray]:
        """(refined mesh, its (N', 2) displacement [m]) of the sheet refined around ``centre``
        (K, 2) with the radii ``radius`` (K, L) of :func:`~warp_paper.mesh.refine.refine_near`.
        node_load: (N, 2) [N], of which ``traction`` (S, 6) (see Control.edge_traction, scaled to
        the step) is the edge-traction part, integrated anew on the refined boundary; dof_fixed:
        (N, 2) bool DOFs not solved for (fixed, or in a piece left out of the solve); dof_value:
        (N, 2) their displacement [m]. The cache is keyed on the arrays' contents: call it with
        one sheet's topology only (make a new solver after a rebuild)."""
        key = (centre.tobytes(), radius.tobytes(), dof_fixed.tobytes())
        if self._held is None or self._held[0] != key:
            mesh = refine_near(node_position, tri_nodes, centre, radius)
            fixed = mesh.appended(dof_fixed, combine=np.logical_and).reshape(-1)
            K = cst_stiffness(mesh.node_position, mesh.tri_nodes, material)
            free = np.flatnonzero(~fixed)
            self._held = (key, mesh, K, fixed, free, _factor(K, free))
        _, mesh, K, fixed, free, factor = self._held
        value = mesh.appended(np.where(dof_fixed, dof_value, 0.0)).reshape(-1)
        load = np.zeros((mesh.node_position.shape[0], 2))
        load[: node_load.shape[0]] = node_load
        if traction is not None and len(traction):
            load[: node_load.shape[0]] -= traction_loads(node_position, tri_nodes, traction)
            load += traction_loads(mesh.node_position, mesh.tri_nodes, traction)
        u = np.where(fixed, value, 0.0)
        rhs = load.reshape(-1) - K @ u if np.any(u) else load.reshape(-1)
        x = np.empty(free.size)
        factor.solve(np.ascontiguousarray(rhs[free]), x)
        u[free] = x
        return mesh, u.reshape(-1, 2)


def _factor(K: sp.csr_matrix, free: np.ndarray):
    """CHOLMOD's factor of K[free, free] (its lower triangle): through scikit-sparse where it is
    installed (its supernodal factorisation, chosen by CHOLMOD for a system of this size, takes
    about half cholespy's time), else through cholespy. Either has ``solve(rhs, x)``."""
    if cholmod is not None:
        return _SksparseFactor(sp.tril(K[free][:, free], format="csc"))
    from cholespy import CholeskySolverD, MatrixType

    K_ff = K[free][:, free].tocoo()
    lower = K_ff.row >= K_ff.col
    try:
        return CholeskySolverD(free.size, K_ff.row[lower].astype(np.int32), K_ff.col[lower].astype(np.int32),
                               np.ascontiguousarray(K_ff.data[lower]), MatrixType.COO)
    except (RuntimeError, ValueError) as exc:
        raise _not_definite(exc) from exc


def _not_definite(reason) -> SingularSystemError:
    return SingularSystemError(f"the refined stiffness near the crack tips is not positive definite ({reason})")


class _SksparseFactor:
    """A CHOLMOD factor through scikit-sparse, with cholespy's ``solve(rhs, x)``."""

    def __init__(self, lower: sp.csc_matrix):
        try:
            with all_threads():  # CHOLMOD may pick a supernodal factor, whose dense blocks pay for threads
                self.factor = cholmod.cholesky(lower)
        except cholmod.CholmodNotPositiveDefiniteError as exc:
            raise _not_definite(exc) from exc
        singular = singular_pivots(self.factor)
        if singular is not None:
            raise _not_definite(singular)

    def solve(self, rhs: np.ndarray, x: np.ndarray) -> None:
        x[:] = self.factor.solve_A(rhs)


def solve_refined(node_position: np.ndarray, tri_nodes: np.ndarray, material: Material, node_load: np.ndarray,
                  dof_fixed: np.ndarray, dof_value: np.ndarray, tip_position: np.ndarray,
                  tip_size: np.ndarray, traction=None) -> tuple[RefinedMesh, np.ndarray]:
    """:meth:`RefinedSolver.solve` refined around tips at ``tip_position`` (K, 2) of mean edge
    lengths ``tip_size`` (K,) [m] (:func:`tip_schedule`)."""
    return RefinedSolver().solve(node_position, tri_nodes, material, node_load, traction, dof_fixed, dof_value,
                                 np.asarray(tip_position, dtype=np.float64).reshape(-1, 2), tip_schedule(tip_size))
