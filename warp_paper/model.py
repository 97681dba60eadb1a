"""The one data path: Model (topology, rest data, material), Control (loads, fixed nodes), State
(positions, displacement, analysis outputs), and the NodeMap a rebuild returns.

Arrays live on the host as NumPy; :mod:`warp_paper.fracture.analysis` mirrors what the kernels need on the
device. Only :func:`warp_paper.fracture.rebuild.rebuild` changes topology.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field, fields, replace
from typing import TYPE_CHECKING, Optional

import numpy as np

from .errors import InputError
from .geometry import signed_areas, unique_edges
from .settings import Table, number, setting

if TYPE_CHECKING:  # for annotations only: the model layer imports nothing above it
    from .fracture.analysis import AnalysisResult
    from .mesh.topology import Topology

__all__ = ["Material", "CrackEdges", "Model", "Region", "Regions", "REGION_KINDS", "Control", "State", "NodeMap",
           "FractureEvent", "DEFAULT_LOAD_RATE"]

DEFAULT_LOAD_RATE = 1.0
"""Growth of the load factor per simulated second in elastic mode [1/s], when none is given."""


@dataclass(frozen=True)
class FractureEvent:
    """A node that fractures: the crack runs through it perpendicular to ``normal`` (docs/method.md section 6).

    node: node index. normal: (2,) unit crack normal (the separation tensor's eigenvector, or the
    material criterion's direction, docs/method.md section 18). eigenvalue: the separation
    tensor's largest eigenvalue there [N]. load_factor: the load factor at which it fractured
    (docs/method.md section 19). crack: the id of the crack it grew (set by the rebuild; -1 before,
    or where the rebuild skipped it). score: the criterion's ratio there.
    """

    node: int
    normal: tuple
    eigenvalue: float = 0.0
    load_factor: float = 0.0
    crack: int = -1
    score: float = 0.0


def _poisson_ratio(where, value):
    value = number()(where, value)
    if not -1.0 < value < 0.5:
        raise InputError(f"{where} must lie in (-1, 0.5), got {value!r}")
    return value


@dataclass(frozen=True)
class Material(Table):
    """Sheet material (docs/method.md sections 2 and 6), the [material] table; SI units."""

    TABLE = "material"

    E: float = setting(3.0e9, "Young's modulus", number(positive=True), "Pa")
    A: float = setting(1.0e-6, "cross-section of every truss bar", number(positive=True), "m^2")
    t: float = setting(1.0e-4, "sheet thickness", number(positive=True), "m")
    nu: float = setting(0.3, "Poisson ratio (the CST model)", _poisson_ratio)
    tau: float = setting(2.0, "toughness: the separation eigenvalue a node fractures above", number(positive=True),
                         "N")
    strength: Optional[float] = setting(None, "tensile strength sigma_c, an input of run.criterion = 'material' "
                                        "(docs/method.md section 15)", number(positive=True), "Pa")
    toughness: Optional[float] = setting(None, "fracture toughness K_Ic, an input of run.criterion = 'material'",
                                         number(positive=True), "Pa m^0.5")


@dataclass
class CrackEdges:
    """Boundary edges made by fracture, in pairs (one per side of a crack).

    nodes: (K, 2) int32, the edge's nodes ordered as in its triangle (counter-clockwise).
    partner: (K,) int32, index of the edge on the other side of the crack (same material points).
    crack: (K,) int32, the crack the edge belongs to.
    arc: (K, 2) float64, material arc length along the crack at nodes[:, 0] and nodes[:, 1]; the
    partner edge has the same values at the same material points, so both halves share texture.
    """

    nodes: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int32))
    partner: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))
    crack: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))
    arc: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.float64))

    @property
    def count(self) -> int:
        return int(self.nodes.shape[0])

    def copy(self) -> "CrackEdges":
        return CrackEdges(*(getattr(self, f.name).copy() for f in fields(self)))


@dataclass(eq=False)
class Model:
    """Topology, rest data and material of a sheet.

    node_rest_position: (N, 2) float64, material coordinates [m].
    tri_nodes: (M, 3) int32, counter-clockwise triangles.
    material: the sheet's :class:`Material`.
    crack_edges: the fracture-made boundary edges, paired.
    topology: incremental adjacency owned by the rebuild (None until first needed).
    """

    node_rest_position: np.ndarray
    tri_nodes: np.ndarray
    material: Material = field(default_factory=Material)
    crack_edges: CrackEdges = field(default_factory=CrackEdges)
    topology: Optional[Topology] = None

    @classmethod
    def from_mesh(cls, mesh, material: Material | None = None) -> "Model":
        """The model of a :class:`~warp_paper.mesh.Mesh` (its positions as the rest positions)
        with ``material`` (the default one when None)."""
        return cls(mesh.node_position.copy(), mesh.tri_nodes.copy(), material or Material())

    @property
    def node_count(self) -> int:
        return int(self.node_rest_position.shape[0])

    @property
    def tri_count(self) -> int:
        return int(self.tri_nodes.shape[0])

    def copy(self) -> "Model":
        """An independent copy (arrays copied, incremental topology dropped and rebuilt lazily)."""
        return Model(self.node_rest_position.copy(), self.tri_nodes.copy(), self.material, self.crack_edges.copy())

    def tri_rest_area(self) -> np.ndarray:
        """(M,) float64 rest area of each triangle [m^2]."""
        return signed_areas(self.node_rest_position, self.tri_nodes)

    def rest_area(self) -> float:
        """Total rest area [m^2]; every rebuild conserves it."""
        return float(self.tri_rest_area().sum())

    def edges(self) -> np.ndarray:
        """(E, 2) int32 unique undirected edges, sorted pairs."""
        return unique_edges(self.tri_nodes)

    def pieces(self) -> np.ndarray:
        """(N,) int32 connected-component label of each node (triangles joined through nodes)."""
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components

        t = self.tri_nodes
        rows = np.concatenate([t[:, 0], t[:, 1], t[:, 2]])
        cols = np.concatenate([t[:, 1], t[:, 2], t[:, 0]])
        g = coo_matrix((np.ones(rows.size, np.int8), (rows, cols)), shape=(self.node_count,) * 2)
        return connected_components(g, directed=False)[1].astype(np.int32)


REGION_KINDS = ("fixed", "force", "displacement")
"""A region's kind: clamped nodes, a force, or a prescribed displacement."""


@dataclass(frozen=True)
class Region:
    """One region of the configuration (docs/method.md section 23).

    name: its place in the configuration, e.g. 'boundary.fixed[0]', 'load.loads[1]'. kind: one of
    :data:`REGION_KINDS`. vector: (2,) the region's total force at load factor 1 [N] (force), its
    prescribed displacement [m] (displacement), (0, 0) for a clamped region.
    """

    name: str
    kind: str
    vector: tuple = (0.0, 0.0)

    @property
    def supported(self) -> bool:
        """Its nodes are fixed, so it has a reaction."""
        return self.kind != "force"

    def describe(self) -> dict:
        """The region as summary.json lists it."""
        out = {"name": self.name, "kind": self.kind}
        if self.kind != "fixed":
            out[self.kind] = list(self.vector)
        return out


@dataclass(frozen=True, eq=False)
class Regions:
    """The regions of a sheet and their nodes, in segments: region r holds the nodes
    ``node[offset[r]:offset[r + 1]]`` with the weights ``weight[...]`` of its mean displacement
    (summing to one). Never changed once made: a rebuild makes new Regions (:meth:`remapped`).

    regions: tuple of :class:`Region`. node_count: nodes of the mesh the indices refer to.
    offset: (R + 1,) int64. node: (S,) int64 node indices. weight: (S,) float64.
    """

    regions: tuple
    node_count: int
    offset: np.ndarray
    node: np.ndarray
    weight: np.ndarray

    @classmethod
    def of(cls, selected: list, node_count: int) -> "Regions":
        """Regions from (Region, node indices) pairs; a region's nodes weigh equally."""
        nodes = [np.unique(np.asarray(n, dtype=np.int64)) for _, n in selected]
        counts = np.array([len(n) for n in nodes], dtype=np.int64)
        weight = np.concatenate([np.full(len(n), 1.0 / len(n)) for n in nodes]) if nodes else np.zeros(0)
        node = np.concatenate(nodes) if nodes else np.zeros(0, np.int64)
        return cls(tuple(r for r, _ in selected), int(node_count), np.concatenate([[0], np.cumsum(counts)]),
                   node, weight)

    @property
    def entry_region(self) -> np.ndarray:
        """(S,) the region of each entry."""
        return np.repeat(np.arange(len(self.regions)), np.diff(self.offset))

    @functools.cached_property
    def support(self) -> tuple:
        """(the entries of supported regions, their regions, the fixed nodes they hold, each once)."""
        flag = np.array([r.supported for r in self.regions], dtype=bool)
        region = self.entry_region
        entries = np.flatnonzero(flag[region]) if len(self.regions) else np.zeros(0, np.int64)
        return entries, region[entries], np.unique(self.node[entries])

    def members(self, k: int) -> np.ndarray:
        """The nodes of region ``k``."""
        return self.node[self.offset[k]:self.offset[k + 1]]

    def describe(self) -> list:
        return [r.describe() for r in self.regions]

    def remapped(self, node_map: "NodeMap") -> "Regions":
        """The regions on the numbering a rebuild made, by the rules :meth:`Control.remapped`
        applies to the loads and the fixed nodes (docs/method.md section 23): a copy joins every
        region of its source and shares the source's weight equally with it; a node inserted on a
        cut edge joins no force region, and each supported region holding both ends (or, where
        both ends are fixed but no region holds both, each holding either) with weight zero."""
        s, w = node_map.node_source, node_map.node_weight
        n_old = node_map.old_node_count
        if s.shape[0] == 0:
            return replace(self, node_count=node_map.new_node_count)
        is_copy = (s[:, 0] == s[:, 1]) | (w == 0.0)  # Control.remapped's rule
        src = np.where(w == 0.0, s[:, 0], s[:, 1])
        region, weight = self.entry_region, self.weight.copy()
        copies = _copy_entries(self.node, weight, region, n_old + np.flatnonzero(is_copy), src[is_copy])
        inserted = self._inserted_entries(s[~is_copy], n_old + np.flatnonzero(~is_copy))
        region_all = np.concatenate([region, copies[0], inserted[0]])
        order = np.argsort(region_all, kind="stable")
        node_all = np.concatenate([self.node, copies[1], inserted[1]])[order]
        weight_all = np.concatenate([weight, copies[2], inserted[2]])[order]
        offset = np.searchsorted(region_all[order], np.arange(len(self.regions) + 1))
        return Regions(self.regions, node_map.new_node_count, offset.astype(np.int64), node_all, weight_all)

    def _inserted_entries(self, ends: np.ndarray, new_nodes: np.ndarray) -> tuple:
        """(regions, nodes, weights) of the entries of the nodes inserted between ``ends`` (K, 2)."""
        supported = [k for k, r in enumerate(self.regions) if r.supported]
        if not len(new_nodes) or not supported:
            return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0)
        in_a = np.array([np.isin(ends[:, 0], self.members(k)) for k in supported])  # (regions, K)
        in_b = np.array([np.isin(ends[:, 1], self.members(k)) for k in supported])
        both = in_a & in_b
        orphan = in_a.any(axis=0) & in_b.any(axis=0) & ~both.any(axis=0)  # fixed, in no region with both ends
        which, j = np.nonzero(both | (orphan & (in_a | in_b)))
        return np.asarray(supported, dtype=np.int64)[which], new_nodes[j].astype(np.int64), np.zeros(len(j))


def _copy_entries(node, weight, region, copy_node, copy_source) -> tuple:
    """(regions, nodes, weights) of the copies' entries; the ``weight`` of their sources' entries
    is divided in place among each source and its copies."""
    if not len(copy_node):
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0)
    order = np.argsort(copy_source, kind="stable")
    source, copy_node = copy_source[order], copy_node[order]
    lo, hi = np.searchsorted(source, node, "left"), np.searchsorted(source, node, "right")
    count = hi - lo  # copies of each entry's node
    entries = np.flatnonzero(count)
    weight[entries] /= 1.0 + count[entries]
    repeat = np.repeat(entries, count[entries])
    first = np.repeat(lo[entries] - np.concatenate([[0], np.cumsum(count[entries])[:-1]]), count[entries])
    copy_index = first + np.arange(len(repeat))
    return region[repeat], copy_node[copy_index].astype(np.int64), weight[repeat]


@dataclass
class Control:
    """What drives the sheet.

    node_fixed: (N,) bool, nodes whose both displacement components are prescribed.
    node_fixed_displacement: (N, 2) float64, the prescribed displacement of fixed DOFs [m]
    (zero for clamped nodes; in paper mode an increment per step, in elastic mode scaled by the
    load factor).
    node_load: (N, 2) float64 applied nodal force [N] (per step in paper mode; scaled by the load
    factor in elastic mode).
    load_rate: growth of the load factor per simulated second (elastic mode) [1/s].
    regions: the configuration's fixed and load regions and their nodes (:class:`Regions`, which
    the load-displacement curves read), None for a control made without a configuration.
    node_fixed_dof: (N, 2) bool, the prescribed DOFs (x, y) of each node: a roller fixes one of
    them (docs/method.md section 20). None means both DOFs of every node_fixed node; when given,
    node_fixed must be the nodes with both DOFs fixed.
    edge_traction: (S, 6) float64 rows (x0, y0, x1, y1, tx, ty): the part of node_load that is a
    traction [N/m] on segments of the outline, in rest coordinates (docs/method.md section 21), so
    that a solve on a refined mesh can load its own boundary edges; None when there is none.

    Its arrays are not changed in place once it drives a run: a changed control is a new one
    (``dataclasses.replace``), and the controls a run's rebuilds make share their rows
    (:meth:`remapped`).
    """

    node_fixed: np.ndarray
    node_load: np.ndarray
    node_fixed_displacement: Optional[np.ndarray] = None
    load_rate: float = DEFAULT_LOAD_RATE
    regions: Optional[Regions] = None
    node_fixed_dof: Optional[np.ndarray] = None
    edge_traction: Optional[np.ndarray] = None

    def __post_init__(self):
        self.node_fixed = np.ascontiguousarray(self.node_fixed, dtype=bool)
        self.node_load = np.ascontiguousarray(self.node_load, dtype=np.float64)
        n = self.node_fixed.shape[0]
        if self.node_fixed_displacement is None:
            self.node_fixed_displacement = np.zeros((n, 2))
        self.node_fixed_displacement = np.ascontiguousarray(self.node_fixed_displacement, dtype=np.float64)
        if self.node_fixed_dof is None:
            self.node_fixed_dof = np.repeat(self.node_fixed[:, None], 2, axis=1)
        self.node_fixed_dof = np.ascontiguousarray(self.node_fixed_dof, dtype=bool)
        if (self.node_load.shape != (n, 2) or self.node_fixed_displacement.shape != (n, 2)
                or self.node_fixed_dof.shape != (n, 2)):
            raise InputError(f"control arrays disagree on the node count: node_fixed {self.node_fixed.shape}, "
                             f"node_load {self.node_load.shape}, node_fixed_displacement "
                             f"{self.node_fixed_displacement.shape}, node_fixed_dof {self.node_fixed_dof.shape}")
        if not np.array_equal(self.node_fixed, self.node_fixed_dof.all(axis=1)):
            bad = int(np.flatnonzero(self.node_fixed != self.node_fixed_dof.all(axis=1))[0])
            raise InputError(f"control.node_fixed of node {bad} is {bool(self.node_fixed[bad])} but its fixed DOFs "
                             f"are {self.node_fixed_dof[bad].tolist()}: node_fixed means both DOFs fixed")
        if self.edge_traction is not None:
            self.edge_traction = np.ascontiguousarray(self.edge_traction, dtype=np.float64).reshape(-1, 6)
            if not np.isfinite(self.edge_traction).all():
                raise InputError("control.edge_traction is not finite")
        for name in ("node_load", "node_fixed_displacement"):
            v = getattr(self, name)
            if not np.isfinite(v).all():
                bad = int(np.flatnonzero(~np.isfinite(v).all(axis=1))[0])
                raise InputError(f"control.{name} of node {bad} is not finite: {v[bad].tolist()}")
        if not (np.isfinite(self.load_rate) and self.load_rate > 0):
            raise InputError(f"control.load_rate must be positive, got {self.load_rate!r}")
        if self.regions is not None and self.regions.node_count != n:
            raise InputError(f"control.regions index {self.regions.node_count} nodes, the control {n}")

    @property
    def node_count(self) -> int:
        return int(self.node_fixed.shape[0])

    @functools.cached_property
    def prescribes_displacement(self) -> bool:
        """Whether some fixed DOF has a nonzero prescribed displacement (found once per control:
        its arrays are never changed in place)."""
        return bool(np.any(self.node_fixed_displacement[self.node_fixed_dof]))

    @property
    def has_rollers(self) -> bool:
        """Whether some node has exactly one of its two DOFs fixed."""
        return bool(np.any(self.node_fixed_dof.any(axis=1) & ~self.node_fixed))

    def copy(self) -> "Control":
        """An independent copy (arrays copied)."""
        return Control(self.node_fixed.copy(), self.node_load.copy(), self.node_fixed_displacement.copy(),
                       self.load_rate, self.regions, self.node_fixed_dof.copy(),  # Regions are never changed
                       None if self.edge_traction is None else self.edge_traction.copy())

    def remapped(self, node_map: "NodeMap") -> "Control":
        """The control after a rebuild: copies of a fixed node stay fixed (with its prescribed
        displacement); a node inserted on an edge between two fixed nodes is fixed; a loaded node's
        load is divided equally among its copies so that the total load is unchanged; the regions
        follow by the same rules (:meth:`Regions.remapped`).

        Existing nodes keep their rows, so the new arrays extend this control's in the spare rows of
        shared buffers (:class:`_SpareRows`): the work is that of the appended nodes, not of the
        mesh, and this control's arrays are unchanged. A load divided at a loaded source is the one
        exception: the loads are copied then, since this control's must stay as they are."""
        s, w = node_map.node_source, node_map.node_weight
        n_old, k = node_map.old_node_count, int(s.shape[0])
        if n_old != self.node_count:
            raise ValueError(f"Control.remapped: the node map is of a mesh of {n_old} nodes, the control has "
                             f"{self.node_count}")
        m = n_old + k
        is_copy = (s[:, 0] == s[:, 1]) | (w == 0.0)
        src = np.where(w == 0.0, s[:, 0], s[:, 1])
        spare = _SpareRows.extending(self, m)
        fixed, fixed_dof = spare.rows["node_fixed"][:m], spare.rows["node_fixed_dof"][:m]
        fixed[n_old:] = np.where(is_copy, self.node_fixed[s[:, 0]], self.node_fixed[s[:, 0]] & self.node_fixed[s[:, 1]])
        # Per DOF by the same rule: a copy of a roller keeps its flags, an inserted node is fixed in
        # a DOF where both its sources are (docs/method.md section 20).
        fixed_dof[n_old:] = np.where(is_copy[:, None], self.node_fixed_dof[s[:, 0]],
                                     self.node_fixed_dof[s[:, 0]] & self.node_fixed_dof[s[:, 1]])
        # Each copy takes an equal share of its source's load: only the sources' rows change.
        shared, copies = np.unique(src[is_copy], return_counts=True)
        if np.any(self.node_load[shared]):
            spare.renew("node_load", self.node_load)
        load = spare.rows["node_load"][:m]
        load[shared] /= (1.0 + copies)[:, None]
        load[n_old:] = np.where(is_copy[:, None], load[src], 0.0)
        disp = spare.rows["node_fixed_displacement"][:m]
        disp[n_old:] = node_map.appended(self.node_fixed_displacement)
        # Built from a validated control by finite operations: the O(N) checks of __init__ are skipped.
        out = object.__new__(Control)
        out.node_fixed, out.node_load, out.node_fixed_displacement, out.load_rate = fixed, load, disp, self.load_rate
        out.regions = None if self.regions is None else self.regions.remapped(node_map)
        out.node_fixed_dof, out.edge_traction = fixed_dof, self.edge_traction  # rest coordinates: unchanged
        out._spare = spare
        if "prescribes_displacement" in self.__dict__:  # known here: from the appended rows alone
            out.prescribes_displacement = self.prescribes_displacement or bool(np.any(disp[n_old:][fixed_dof[n_old:]]))
        return out


class _SpareRows:
    """The buffers behind the per-node arrays of the controls a run's rebuilds make one from
    another, with spare rows: each such control's arrays are views of their first rows. ``held`` is
    the node count of the newest control on them. Extending the newest writes the appended rows in
    place; extending an older control (its rows past its own may hold a newer one's), or past the
    capacity, copies into new buffers with a quarter more rows than needed (appends amortised O(1))."""

    NAMES = ("node_fixed", "node_fixed_dof", "node_load", "node_fixed_displacement")

    def __init__(self, control: "Control", capacity: int):
        self.rows = {}
        for name in self.NAMES:
            a = getattr(control, name)
            self.rows[name] = np.empty((capacity,) + a.shape[1:], a.dtype)
            self.rows[name][: a.shape[0]] = a
        self.held = control.node_count

    @classmethod
    def extending(cls, control: "Control", rows: int) -> "_SpareRows":
        """Buffers of at least ``rows`` rows whose first rows are ``control``'s arrays, now held by
        the control of ``rows`` nodes about to be made on them."""
        spare = getattr(control, "_spare", None)
        if (spare is None or spare.held != control.node_count or spare.rows["node_load"].shape[0] < rows
                or any(getattr(control, name).base is not spare.rows[name] for name in cls.NAMES)):
            spare = cls(control, max(16, rows + rows // 4))
        spare.held = rows
        return spare

    def renew(self, name: str, old: np.ndarray) -> None:
        """A new buffer for ``name`` holding ``old``'s rows, for a change to rows that ``old`` (a
        view of the current buffer) must keep."""
        buf = np.empty_like(self.rows[name])
        buf[: old.shape[0]] = old
        self.rows[name] = buf


@dataclass
class NodeMap:
    """How a rebuild renumbered nodes and triangles.

    Existing nodes keep their index; nodes appended by the rebuild (copies of a cut node, nodes
    inserted on a cut edge) take values (1 - w) * old[source[:, 0]] + w * old[source[:, 1]].
    Sources always name nodes that existed before the rebuild; a copy has source (p, p), w = 0.
    Triangles: existing indices are kept (``tri_changed`` lists those whose nodes changed);
    appended triangles come from ``tri_source``.

    old_node_count: nodes before the rebuild. node_source: (K, 2) int64. node_weight: (K,) float64.
    old_tri_count: triangles before. tri_source: (J,) int64 parent of each appended triangle.
    tri_changed: (C,) int64 existing triangles whose node list changed.
    skipped_events: (event index, reason) of each event the rebuild did not apply.
    """

    old_node_count: int
    node_source: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int64))
    node_weight: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float64))
    old_tri_count: int = 0
    tri_source: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    tri_changed: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    skipped_events: tuple = ()

    @property
    def new_node_count(self) -> int:
        return self.old_node_count + int(self.node_source.shape[0])

    def interpolate(self, old_values: np.ndarray) -> np.ndarray:
        """Per-node values (positions, displacements) on the new numbering."""
        return np.concatenate([old_values, self.appended(old_values)])

    def appended(self, old_values: np.ndarray) -> np.ndarray:
        """The appended nodes' values, interpolated from their sources' ``old_values``."""
        s, w = self.node_source, self.node_weight.reshape((-1,) + (1,) * (old_values.ndim - 1))
        return ((1.0 - w) * old_values[s[:, 0]] + w * old_values[s[:, 1]]).astype(old_values.dtype)


@dataclass
class State:
    """Time-varying data of one step.

    time: simulated time [s]; step: step counter.
    node_position: (N, 2) float64, the configuration K is assembled on [m].
    node_displacement: (N, 2) float64, the last solve's displacement [m].
    analysis: the step's :class:`~warp_paper.fracture.analysis.AnalysisResult`, None before one
    ran. Through it the state gives tri_stress, tri_stress_tensile, tri_stress_compressive
    ((M, 2, 2) [Pa]), node_force_tensile, node_force_compressive ((N, 2) [N]) and
    node_separation ((N, 2, 2) [N]), read from the device on first access (None without an
    analysis).
    """

    node_position: np.ndarray
    node_displacement: np.ndarray
    time: float = 0.0
    step: int = 0
    analysis: Optional[AnalysisResult] = None

    @property
    def tri_stress(self) -> Optional[np.ndarray]:
        return None if self.analysis is None else self.analysis.tri_stress

    @property
    def tri_stress_tensile(self) -> Optional[np.ndarray]:
        return None if self.analysis is None else self.analysis.tri_stress_tensile

    @property
    def tri_stress_compressive(self) -> Optional[np.ndarray]:
        return None if self.analysis is None else self.analysis.tri_stress_compressive

    @property
    def node_force_tensile(self) -> Optional[np.ndarray]:
        return None if self.analysis is None else self.analysis.node_force_tensile

    @property
    def node_force_compressive(self) -> Optional[np.ndarray]:
        return None if self.analysis is None else self.analysis.node_force_compressive

    @property
    def node_separation(self) -> Optional[np.ndarray]:
        return None if self.analysis is None else self.analysis.node_separation

    @classmethod
    def at_rest(cls, model: Model) -> "State":
        return cls(model.node_rest_position.copy(), np.zeros_like(model.node_rest_position))

    def remapped(self, node_map: NodeMap) -> "State":
        """Positions and displacements on the rebuilt numbering; the analysis is dropped."""
        return replace(
            self,
            node_position=node_map.interpolate(self.node_position),
            node_displacement=node_map.interpolate(self.node_displacement),
            analysis=None,
        )
