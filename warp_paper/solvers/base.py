"""The solver interface: one :class:`LinearSystem` value in, one :class:`SolveResult` out.

Every solver implements :class:`LinearSolver`. The step builds the system of the reduced stiffness
problem K_ff u_f = F_f - K_fp u_p (docs/method.md section 2) and hands it to whatever solver it
holds; the system computes what a solver asks for (the COO values, the right-hand side, a
matrix-free product) on first access and keeps it, so a solver that never reads the values never
pays for their assembly. A rebuild is announced with
:meth:`LinearSolver.notify_topology_changed`, so a solver that keeps state between steps (a
factor, a hierarchy, a warm start) can follow the new numbering.

A new solver is one module implementing :class:`LinearSolver` plus one line in the registry
(:data:`warp_paper.solvers.SOLVERS`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import cached_property
from typing import Optional, Protocol

import numpy as np
import warp as wp

from ..fem.assembly import apply_stiffness, stiffness_values
from ..fem.device_mesh import DeviceMesh
from ..fem.pattern import ENTRIES_PER_TRI, StiffnessPattern
from ..model import Material, NodeMap

__all__ = ["LinearSystem", "SolveResult", "LinearSolver", "SolveStats"]


@dataclass(eq=False)
class LinearSystem:
    """One step's stiffness system, the same value for every solver.

    pattern: the reduced COO pattern (which DOFs are solved for). mesh: the device copy of the
    model. node_position: (N, 2) the configuration K is assembled at [m]. tri_nodes, material,
    element: the rest of what K depends on. node_load: (N, 2) the step's load [N].
    prescribed: (N, 2) the fixed nodes' prescribed displacements [m], None when all are 0.
    node_solved: (N,) bool, the nodes of held pieces (the others are out of the solve).
    version: K's identity: two systems of equal versions (on the same pattern) have equal values,
    so a solver may reuse what it derived from them (a factor) while the version holds; None when
    K is not known to equal any other (the nodes moved).

    values, rhs: computed on first access and kept; assembly_seconds: the time they took.
    """

    pattern: StiffnessPattern
    mesh: DeviceMesh
    node_position: np.ndarray
    tri_nodes: np.ndarray
    material: Material
    element: str
    node_load: np.ndarray
    prescribed: Optional[np.ndarray]
    node_solved: np.ndarray
    version: Optional[tuple]
    assembly_seconds: float = field(default=0.0, init=False)

    @cached_property
    def values(self) -> np.ndarray:
        """(nnz,) float64 COO values of K_ff in the pattern's layout [N/m]."""
        return self._assemble_values()

    def _assemble_values(self) -> np.ndarray:
        """The COO values, assembled now (their seconds added to assembly_seconds)."""
        t0 = time.perf_counter()
        values = stiffness_values(self.mesh, self.node_position, self.tri_nodes, self.material, self.element,
                                  self.pattern)
        self.assembly_seconds += time.perf_counter() - t0
        return values

    def triangles_changed_since(self, touched: np.ndarray, node_count: int) -> np.ndarray:
        """The triangles at the nodes ``touched`` and at those appended after the first
        ``node_count``, ascending, from the mesh's corner table (those nodes' rows alone, no pass
        over the triangles): what a solver whose factor took the rows of ``node_count`` nodes
        reads the changed rows' entries from (a superset of the triangles at their DOFs, the
        others adding no entry there)."""
        n = self.pattern.node_count
        touched = np.asarray(touched, dtype=np.int64)
        owners = np.union1d(touched[touched < n], np.arange(node_count, n))
        return self.mesh.corners(self.tri_nodes, n).triangles_at(owners)

    def triangle_values(self, tris: np.ndarray) -> np.ndarray:
        """The COO values of the entries of the triangles ``tris`` alone, (ENTRIES_PER_TRI
        len(tris),) in their order: read from :attr:`values` where they were assembled, else
        assembled for those triangles only (the bits are the same either way)."""
        values = self.__dict__.get("values")  # the cached property's value, where it was read
        tris = np.asarray(tris, dtype=np.int64)
        if values is not None:
            return values[(tris[:, None] * ENTRIES_PER_TRI + np.arange(ENTRIES_PER_TRI)).reshape(-1)]
        t0 = time.perf_counter()
        part = stiffness_values(self.mesh, self.node_position, self.tri_nodes, self.material, self.element,
                                self.pattern, tris)
        self.assembly_seconds += time.perf_counter() - t0
        return part

    @cached_property
    def rhs(self) -> np.ndarray:
        """(free_count,) the reduced right-hand side F_f - K_fp u_p [N]."""
        t0 = time.perf_counter()
        rhs = self.pattern.reduce(self.node_load)
        if self.prescribed is not None:
            rhs -= self.pattern.reduce(self._apply_full(self.prescribed))
        self.assembly_seconds += time.perf_counter() - t0
        return rhs

    def summed_matrix(self):
        """K_ff as scipy CSR with its duplicates summed, built afresh (StiffnessPattern.summed).
        Values no one has read yet are assembled for it alone and dropped once it is built, so a
        solver that needs K only in this form (the multigrid set-up) never holds both."""
        values = self.__dict__.get("values")  # the cached property's value, where it was read
        return self.pattern.summed(self._assemble_values() if values is None else values)

    def apply(self, v: np.ndarray) -> np.ndarray:
        """K_ff v for a (free_count,) vector, without forming K (the kernel on the expanded vector)."""
        return self.pattern.reduce(self._apply_full(self.pattern.expand(v)))

    def _apply_full(self, node_vector: np.ndarray) -> np.ndarray:
        return apply_stiffness(self.mesh, self.node_position, self.tri_nodes, self.material, self.element,
                               node_vector)

    def matrix(self):
        """K_ff as scipy CSR (the pattern keeps its structure, so a later call gathers the values)."""
        return self.pattern.to_scipy(self.values)

    def expand(self, reduced: np.ndarray) -> np.ndarray:
        """(free_count,) solution -> (N, 2) displacements: the prescribed ones at fixed nodes, 0 on
        the pieces out of the solve (a detached fixed node is not solved for: 0, not its value)."""
        u = self.pattern.expand(reduced, fill=self.prescribed)
        if self.prescribed is not None and not self.node_solved.all():
            u[~self.node_solved] = 0.0
        return u


@dataclass(eq=False)
class SolveResult:
    """What every solver returns.

    node_displacement: (N, 2) float64 [m] over every node. device_position, device_displacement:
    (N,) float64 vec2 device arrays of the positions K was assembled at and of the displacements,
    when the solver holds them on the system's device in its precision (warp-amg); the analysis
    reads them in place instead of uploading both again. None otherwise.
    """

    node_displacement: np.ndarray
    device_position: Optional[wp.array] = None
    device_displacement: Optional[wp.array] = None


@dataclass
class SolveStats:
    """What a solver's last solve did: its CG iterations (0 for a direct solve)."""

    last_iterations: int = 0


class LinearSolver(Protocol):
    """A linear solver of the step (module docstring).

    name: the registry's name. stats: what it has done (a :class:`SolveStats`, or a subclass
    with the solver's own counters).
    """

    name: str
    stats: SolveStats

    def solve(self, system: LinearSystem) -> SolveResult:
        """The displacements of ``system`` (raises SingularSystemError when it cannot be solved)."""

    def notify_topology_changed(self, node_map: NodeMap, touched_nodes: np.ndarray) -> None:
        """A rebuild renumbered the nodes (``node_map``) and changed the stiffness rows of
        ``touched_nodes``; the next system is of the rebuilt mesh."""
