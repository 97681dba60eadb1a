"""What the viewer draws: a :class:`SceneSnapshot`, copies of a Simulator's arrays at one moment.

The viewer owns no simulation data. A snapshot is taken after a step (by the headless loop or the
window's simulation thread) and then read by the renderer on its own, so the Simulator may go on
stepping meanwhile. Nothing here imports OpenGL.

Topology and positions come from the Simulator's current model and state (after the step's
rebuild, so a new crack shows at once); stress and separation come from the last StepRecord, the
analysed state before that rebuild. Triangles and nodes the rebuild appended have no analysed
value yet: their stress is NaN and their separation zero until the next step.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from warp_paper.geometry import unique_edges
from warp_paper.model import CrackEdges, Model

__all__ = ["SceneSnapshot", "SnapshotTaker", "sym2_max_eig", "sym2_max_eigenvalue", "crack_tip_nodes",
           "median_edge_length", "unique_edges"]


@dataclass(frozen=True)
class SceneSnapshot:
    """One drawable moment of a simulation (all arrays are private copies, never changed once the
    snapshot is made: a renderer may keep what it derived from a snapshot object).

    step: step counter. node_position: (N, 2) float64 drawn positions [m]. node_rest_position: (N, 2) float64 material
    coordinates [m] (the paper grain sticks to them). tri_nodes: (M, 3) int32 counter-clockwise.
    edge_nodes: (E, 2) int32 unique mesh edges (their median rest length scales the glyphs).
    tri_nodes, edge_nodes, crack_tips and crack_edges are shared, read-only, by every snapshot
    of one topology, so a renderer can tell a topology change by their identity (a
    SnapshotTaker also shares node_rest_position, node_toughness, node_fixed and node_load).
    tri_stress: (M, 2, 2) float64 Cauchy stress [Pa], NaN where not analysed yet.
    node_separation: (N, 2, 2) float64 separation tensor zeta [N] (docs/method.md section 6), zero where unknown.
    node_toughness: (N,) float64 fracture threshold tau_i [N].
    node_fixed: (N,) bool. node_load: (N, 2) float64 applied load [N].
    crack_tips: (K,) int32 nodes where a crack ends inside the sheet.
    crack_edges: the model's paired crack edges (for the torn-edge strips).
    edge_length: median rest length of the edges [m] (the scale of the separation glyphs).
    drag: (node, target (2,) [m]) of the spring the user pulls, or None.
    events: the last step's FractureEvents. message: the last notable thing that happened.
    """

    step: int
    node_position: np.ndarray
    node_rest_position: np.ndarray
    tri_nodes: np.ndarray
    edge_nodes: np.ndarray
    tri_stress: np.ndarray
    node_separation: np.ndarray
    node_toughness: np.ndarray
    node_fixed: np.ndarray
    node_load: np.ndarray
    crack_tips: np.ndarray
    crack_edges: CrackEdges
    edge_length: float
    drag: Optional[tuple] = None
    events: tuple = ()
    message: str = ""

    @classmethod
    def of_model(cls, model: Model, position: Optional[np.ndarray] = None, **fields) -> "SceneSnapshot":
        """A snapshot of a model alone, without a Simulator (tests, benchmarks): at rest or at
        ``position``, no stress, no separation, nothing fixed or loaded, unless ``fields`` say."""
        n, m = model.node_count, model.tri_count
        tri = model.tri_nodes.astype(np.int32)
        edges = unique_edges(tri)
        base = dict(step=0, node_position=model.node_rest_position if position is None else position,
                    node_rest_position=model.node_rest_position, tri_nodes=tri, edge_nodes=edges,
                    tri_stress=np.zeros((m, 2, 2)), node_separation=np.zeros((n, 2, 2)),
                    node_toughness=np.full(n, model.material.tau), node_fixed=np.zeros(n, bool),
                    node_load=np.zeros((n, 2)), crack_tips=crack_tip_nodes(model.crack_edges),
                    crack_edges=model.crack_edges,
                    edge_length=median_edge_length(model.node_rest_position, edges))
        return cls(**dict(base, **fields))

    @property
    def node_count(self) -> int:
        return int(self.node_position.shape[0])

    @property
    def tri_count(self) -> int:
        return int(self.tri_nodes.shape[0])

    def bounds(self) -> np.ndarray:
        """(2, 2) [[xmin, ymin], [xmax, ymax]] of the drawn positions [m]."""
        return np.stack([self.node_position.min(axis=0), self.node_position.max(axis=0)])


class SnapshotTaker:
    """Takes snapshots of one Simulator, copying the rest positions and the control (fixed nodes,
    loads) and recomputing topology-derived arrays (edges, crack tips, toughness, edge length) only
    when the Simulator's model or control object changes: the Simulator replaces, never mutates,
    them (a rebuild or a reset replaces both). Those copies are read-only and shared by the
    snapshots of one model."""

    def __init__(self, sim):
        self.sim = sim
        self._model: Optional[Model] = None
        self._control = None
        self._derived: dict = {}

    def take(self, record=None, message: str = "") -> SceneSnapshot:
        """A snapshot of the Simulator now; ``record`` is the StepRecord of the step just run."""
        sim = self.sim
        model, state = sim.model, sim.state
        if model is not self._model or sim.control is not self._control:
            self._refresh(model, sim.control)
        d = self._derived
        n, m = model.node_count, model.tri_count
        stress = _padded(getattr(record and record.state, "tri_stress", None), m, np.nan)
        separation = _padded(getattr(record and record.state, "node_separation", None), n, 0.0)
        drag = None if sim.drag is None else (sim.drag[0], sim.drag[1].copy())
        return SceneSnapshot(
            step=state.step, node_position=state.node_position.copy(), node_rest_position=d["rest"],
            tri_nodes=d["tri_nodes"], edge_nodes=d["edges"], tri_stress=stress, node_separation=separation,
            node_toughness=d["toughness"], node_fixed=d["fixed"], node_load=d["load"], crack_tips=d["tips"],
            crack_edges=d["cracks"], edge_length=d["edge_length"], drag=drag,
            events=tuple(record.events) if record is not None else (), message=message)

    def _refresh(self, model: Model, control) -> None:
        self._model, self._control = model, control
        # Copies: the rebuild reuses the model's buffers.
        tri_nodes = model.tri_nodes.astype(np.int32)
        rest = model.node_rest_position.copy()
        cracks = model.crack_edges.copy()
        edges = unique_edges(tri_nodes)
        derived = {"tri_nodes": tri_nodes, "rest": rest, "edges": edges, "tips": crack_tip_nodes(cracks),
                   "toughness": self.sim.criterion.node_toughness(model),
                   "fixed": control.node_fixed.copy(), "load": control.node_load.copy()}
        for array in derived.values():
            array.setflags(write=False)
        self._derived = dict(derived, cracks=cracks, edge_length=median_edge_length(rest, edges))


def _padded(values: Optional[np.ndarray], count: int, fill: float) -> np.ndarray:
    """A (count, 2, 2) copy of per-entity tensors, padded with ``fill`` for appended entities."""
    out = np.full((count, 2, 2), fill)
    if values is not None:
        k = min(count, values.shape[0])
        out[:k] = values[:k]
    return out


def crack_tip_nodes(cracks: CrackEdges) -> np.ndarray:
    """(K,) int32 crack-tip nodes: a node shared by a crack edge and its partner.

    Along a crack the two sides have separate copies of every node; only at a tip inside the sheet
    does one node still belong to both sides (docs/method.md section 7: q stays one node).
    """
    if cracks.count == 0:
        return np.zeros(0, np.int32)
    own, other = cracks.nodes, cracks.nodes[cracks.partner]
    shared = (own[:, :, None] == other[:, None, :]).any(axis=2)
    return np.unique(own[shared]).astype(np.int32)


def median_edge_length(node_rest_position: np.ndarray, edge_nodes: np.ndarray) -> float:
    """Median rest length [m] of (E, 2) edges; 0 without edges."""
    e = edge_nodes
    lengths = np.linalg.norm(node_rest_position[e[:, 0]] - node_rest_position[e[:, 1]], axis=1)
    return float(np.median(lengths)) if lengths.size else 0.0


def _sym2_max(tensor: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(largest eigenvalue, (a - c) / 2, b) of symmetric (K, 2, 2) tensors [[a, b], [b, c]]."""
    a, b, c = tensor[:, 0, 0], 0.5 * (tensor[:, 0, 1] + tensor[:, 1, 0]), tensor[:, 1, 1]
    half_diff = 0.5 * (a - c)
    return 0.5 * (a + c) + np.hypot(half_diff, b), half_diff, b


def sym2_max_eigenvalue(tensor: np.ndarray) -> np.ndarray:
    """Largest eigenvalue (K,) of symmetric (K, 2, 2) tensors (closed form); NaN tensors give NaN."""
    return _sym2_max(tensor)[0]


def sym2_max_eig(tensor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Largest eigenvalue (K,) and its unit eigenvector (K, 2) of symmetric (K, 2, 2) tensors.

    Closed form (cheaper than a batched eigh at 1e5 entries); NaN tensors give NaN values.
    """
    value, half_diff, b = _sym2_max(tensor)
    # The eigenvector's angle is half the angle of (a - c, 2b); isotropic tensors pick x.
    angle = 0.5 * np.arctan2(b, half_diff)
    return value, np.stack([np.cos(angle), np.sin(angle)], axis=1)
