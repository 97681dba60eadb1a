"""Everything the step derives from the mesh's topology, kept until a rebuild changes it.

A step reuses the stiffness pattern, the per-node toughness, the pieces and the nodes in the
solve while the topology stands. A rebuild (:meth:`TopologyCache.rebuilt`) clears what it
invalidates and follows what it can: the pattern is updated for the triangles the rebuild changed
(by the next step), reading the solved flags of the appended nodes alone when the old nodes keep
theirs (the pieces followed, the control the rebuild's remap), and the pieces are followed
through the cut without a global search (docs/method.md section 12).
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from ..fem.device_mesh import DeviceMesh
from ..fem.pattern import StiffnessPattern
from ..mesh.pieces import follow_rebuild
from ..model import Control, Material, Model, NodeMap

__all__ = ["TopologyCache"]


class TopologyCache:
    """The topology-derived data of one simulator.

    version: rebuilds so far (checkpoints record it). stiffness_version: rebuilds that changed a
    stiffness row (K at rest is the same between them). piece: (N,) piece labels; node_solved:
    (N,) bool, the nodes of held pieces; node_toughness: (N,) the criterion's tau_i;
    criterion_geometry: what the material criterion derives from the mesh (its tips, averaging
    operator and refined solvers); each None until computed for the current topology.
    new_pieces: the unheld pieces found with node_solved that no step has recorded yet
    (:meth:`take_new_pieces`).
    """

    def __init__(self, version: int = 0):
        self.version = version
        self.stiffness_version = 0
        self.piece: Optional[np.ndarray] = None
        self.node_solved: Optional[np.ndarray] = None
        self.node_toughness: Optional[np.ndarray] = None
        self.criterion_geometry: Optional[tuple] = None
        self.toughness_material: Optional[Material] = None  # the material node_toughness is of
        self.new_pieces: list = []
        self._pattern: Optional[StiffnessPattern] = None  # the last pattern built
        self._pattern_current = False
        self._changed_tris: Optional[np.ndarray] = None  # triangles changed or appended since it was built
        # The control whose fixed DOFs, with node_solved, give the last pattern's flags on its nodes:
        # the one it was made for, then its remap through each rebuild whose pieces were followed
        # (node_solved carried); None once that chain breaks. The next pattern then reads the
        # appended nodes' flags alone.
        self._flags_control: Optional[Control] = None

    def piece_labels(self, model: Model) -> np.ndarray:
        """(N,) piece of each node: followed through the last rebuild when possible, else from a
        global connected-components pass."""
        if self.piece is None:
            self.piece = model.pieces()
        return self.piece

    def take_new_pieces(self) -> list:
        """The newly unheld pieces, once: a step records them as detached."""
        new, self.new_pieces = self.new_pieces, []
        return new

    def pattern(self, model: Model, control: Control, node_solved: np.ndarray) -> StiffnessPattern:
        """The stiffness pattern of the nodes solved for, updated incrementally for the triangles
        the rebuilds changed."""
        if not self._pattern_current:
            last, changed = self._pattern, self._changed_tris
            if (last is not None and changed is not None and control is self._flags_control
                    and node_solved is self.node_solved):  # the old nodes keep their flags: the appended ones only
                n = last.node_count
                tail = node_solved[n:, None] & ~control.node_fixed_dof[n:]
                self._pattern = last.updated(model.tri_nodes, tail, changed, appended_only=True)
            else:
                solve_mask = node_solved[:, None] & ~control.node_fixed_dof  # per DOF: a roller solves one
                self._pattern = (StiffnessPattern.build(model.tri_nodes, solve_mask) if last is None or changed is None
                                 else last.updated(model.tri_nodes, solve_mask, changed))
            self._pattern_current, self._changed_tris, self._flags_control = True, None, control
        return self._pattern

    def control_replaced(self) -> None:
        """A control was put in place of the one the cache's data were derived with: the nodes in
        the solve and the pattern are derived anew by the next step (the pattern compared whole;
        the pieces stand)."""
        self.node_solved, self._flags_control = None, None
        if self._pattern is not None:
            self._pattern_current = False
            if self._changed_tris is None:
                self._changed_tris = np.zeros(0, dtype=np.int64)

    def rebuilt(self, model: Model, node_map: NodeMap, changed: np.ndarray, touched: np.ndarray,
                mesh: DeviceMesh, control: Optional[Control] = None, remapped: Optional[Control] = None) -> None:
        """Follow a rebuild that made ``model``, changed (or appended) the triangles ``changed``
        and touched the nodes ``touched``; ``mesh`` (brought up to date first) gives the corner
        table the pieces are followed through. ``remapped``: ``control`` (the one before the
        rebuild) remapped through it (Control.remapped, which keeps the old nodes' fixed DOFs)."""
        carried = self._pattern is not None and None not in (control, remapped) and control is self._flags_control
        self.version += 1
        if touched.size:
            self.stiffness_version += 1
        if self._pattern is not None:
            self._changed_tris = changed if self._changed_tris is None else np.union1d(self._changed_tris, changed)
        self._pattern_current = False
        self.node_toughness = None
        self.criterion_geometry = None
        labels = None
        if self.piece is not None:
            n = model.node_count
            table = mesh.corners(model.tri_nodes, n)
            labels = follow_rebuild(self.piece, node_map.node_source, touched, model.tri_nodes, table.count[:n],
                                    table.table[:n])
        if labels is not None and self.node_solved is not None:
            # No piece split, and the cut was in a held piece (only solved nodes fracture), whose
            # fixed nodes only grew in number: every node keeps its flag, new ones their source's.
            self.node_solved = np.concatenate([self.node_solved, self.node_solved[node_map.node_source[:, 0]]])
        else:
            self.node_solved, carried = None, False
        # node_solved and the control's fixed DOFs keep the old nodes' values: so do the pattern's flags
        self._flags_control = remapped if carried else None
        self.piece = labels
