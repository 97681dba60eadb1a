"""Mesh rebuild along a crack (docs/method.md section 7): the only code that changes a Model's topology.

A fracture event (node p, unit crack normal n) cuts the sheet along the two **rays** from p in the
directions +-d, d = (-n_y, n_x), decided in rest (material) coordinates. The general rule:
after the cut, triangles share a node exactly when they are connected around it through uncut
edges, and each such fan gets its own copy of the node. A node whose fan closes around it (no
boundary, no crack) is cut along both rays. A node whose fan is open (it lies on the outline, a
hole, a slit or a crack) is cut along one ray only, the one deepest inside the fan's angular span,
and only where that ray is more than ANGLE_SNAP from the fan's boundary edges. So a node on the
outline is cut into the sheet, and a crack tip (whose fan spans 360 degrees, both boundary edges
pointing back along the crack) only forward, even where snapping bent the crack's last edge away
from the crack line.

Per ray, in the triangle (p, a, b) it crosses, with q = X_a + t (X_b - X_a) where it meets ab:

- **snap** to the existing edge p-a (p-b) when the ray is within ANGLE_SNAP of it, or t < T_SNAP
  (t > 1 - T_SNAP); a cut along an edge adds no triangle;
- otherwise **split**: insert q, split (p, a, b) into (p, a, q), (p, q, b) and the neighbour
  across ab, (b, a, c), into (b, q, c), (q, a, c), so that no T-junction appears. Where ab is a
  boundary edge there is no neighbour, q lies on the boundary and the cut duplicates it. Where ab
  is a crack edge (or a slit side) the coincident edge on the other side of the cut is split at
  the same material point too, so crack edges stay paired 1:1;
- a split that would make a triangle of :func:`~warp_paper.mesh.topology.tri_quality` below the
  topology's quality floor, or a snap onto a boundary edge, is replaced by the other choice, and
  failing that by a cut along the nearer edge of the triangle (the crack then deviates by at most
  half the triangle's angle at p). Where that nearer edge is a boundary edge the ray is not cut.

**Quality bound.** Cutting along an edge makes no triangle and every split is checked, so no
rebuild ever makes a triangle of quality below ``min(QUALITY_FLOOR, worst quality of the mesh the
topology was built from)``; :func:`validate` checks it. The floor is kept in the Topology so that
long runs do not drift.

**Cracks.** Both sides of every cut edge are recorded in ``model.crack_edges`` as partners. A cut
from a node with no crack edge starts a new crack id whose arc length is signed from p (+ along d,
- along -d); a cut from a node on a crack continues the crack whose edge points most nearly
against the ray, and its arc length keeps growing away from that crack's start.

**Cost and ownership.** The adjacency (:class:`~warp_paper.mesh.topology.Topology`) is built on the
first rebuild and then updated in place, so an event costs O(valence), independent of the mesh
size. The returned Model shares its buffers with the input: a rebuild **consumes** its input (it
raises :class:`RebuildError` if given a consumed model again). Keep a :func:`copy_model` copy to
compare before with after.

**Several events** in one call are applied in order, each to the fan that holds its node's index
then. An event none of whose rays can be cut is skipped and listed, with its reason, in
``NodeMap.skipped_events``. NodeMap sources always name pre-call nodes; a split whose new node
would need three of them (an edge between nodes inserted earlier in the same call) is treated like
a split below the quality floor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Optional, Sequence

import numpy as np

from ..errors import MeshError, RebuildError
from ..mesh import check_mesh
from ..mesh.topology import Topology, boundary_half_edges, check_crack_edges, check_t_junctions, half_edge, tri_quality
from ..model import FractureEvent, Model, NodeMap

__all__ = ["rebuild", "validate", "copy_model", "T_SNAP", "ANGLE_SNAP", "QUALITY_FLOOR"]

T_SNAP = 0.15
"""Snap when q would land within this fraction of the edge length from a or b (docs/method.md section 7: 0.1-0.2)."""

ANGLE_SNAP = math.radians(8.0)
"""Snap when the ray is within this angle of an existing edge from p [rad] (docs/method.md section 7: 5-13 deg)."""

QUALITY_FLOOR = 0.25
"""Lowest tri_quality a rebuild may create (0.25 is a right triangle with an 8.4 degree angle), or
the input mesh's worst quality where that is lower."""


class Wedge(NamedTuple):
    """Triangle (p, a, b) of p's fan: its corner of p, and its angular range at p [rad] counter-
    clockwise from the fan's first edge."""

    tri: int
    corner: int
    a: int
    b: int
    start: float
    angle: float


class Fan(NamedTuple):
    """p's wedges in counter-clockwise order; closed when they surround p; first: X_a0 - X_p [m]."""

    wedges: list
    closed: bool
    first: tuple


@dataclass
class _Split:
    """A planned split of edge a -> b (edge ``edge`` of triangle ``tri``) at q, and of the
    triangle across (the neighbour, or the owner of the twin boundary edge b2 -> a2)."""

    tri: int
    edge: int
    t: float
    source_q: tuple
    across: int
    across_edge: int
    twin: Optional[tuple]
    source_q2: Optional[tuple]


def rebuild(model: Model, events: Sequence[FractureEvent]) -> tuple[Model, NodeMap]:
    """Cut ``model`` through each event's node (in order) and return (new model, node map).

    The cut is decided in rest coordinates (remap current positions with ``NodeMap.interpolate``
    or ``State.remapped``). The input model is consumed (see the module docstring). Raises
    :class:`RebuildError` on a bad event or a consumed model before changing anything.
    """
    checked = _checked_events(model, events)
    topo = _topology_of(model)
    for i, (p, _) in enumerate(checked):
        if topo.node_tri.item(p) < 0:
            raise RebuildError(f"events[{i}].node {p} belongs to no triangle")
    call = _Rebuild(topo)
    skipped = []
    for i, (p, normal) in enumerate(checked):
        reason = call.fracture(p, normal)
        if reason is not None:
            skipped.append((i, reason))
    node_rest, tri_nodes, crack = topo.views()
    return Model(node_rest, tri_nodes, model.material, crack, topo), call.node_map(tuple(skipped))


def copy_model(model: Model) -> Model:
    """An independent copy, topology (and its quality floor) included: rebuilding one leaves the
    other valid."""
    topo = model.topology
    if topo is None:
        return model.copy()
    _check_fresh(topo, model)
    new = topo.copy()
    node_rest, tri_nodes, crack = new.views()
    return Model(node_rest, tri_nodes, model.material, crack, new)


def _checked_events(model: Model, events) -> list:
    """[(node, (nx, ny) unit normal)] of the events, or RebuildError naming the bad field."""
    out = []
    for i, e in enumerate(events):
        node = e.node
        if isinstance(node, bool) or not isinstance(node, (int, np.integer)) or not 0 <= node < model.node_count:
            raise RebuildError(f"events[{i}].node must be a node index in [0, {model.node_count}), got {node!r}")
        try:
            nx, ny = (float(v) for v in e.normal)
        except (TypeError, ValueError):
            nx = ny = math.nan
        length = math.hypot(nx, ny)
        if not (math.isfinite(length) and length > 0.0):
            raise RebuildError(f"events[{i}].normal must be a finite non-zero 2-vector, got {e.normal!r}")
        out.append((int(node), (nx / length, ny / length)))
    return out


def _check_fresh(topo, model: Model) -> None:
    if not isinstance(topo, Topology):
        raise RebuildError(f"model.topology must be None or a Topology, got {type(topo).__name__}")
    if not topo.describes(model):
        raise RebuildError("model.topology does not describe this model: the model was consumed by an "
                           "earlier rebuild (use the model it returned, or rebuild a copy_model() copy), or "
                           "its arrays were replaced (set topology=None)")


def _topology_of(model: Model) -> Topology:
    if model.topology is None:
        return Topology.build(model, QUALITY_FLOOR)
    _check_fresh(model.topology, model)
    return model.topology


def _quality(pa, pb, pc) -> float:
    """tri_quality of one triangle given its corner positions (scalar version)."""
    ux, uy = pb[0] - pa[0], pb[1] - pa[1]
    vx, vy = pc[0] - pa[0], pc[1] - pa[1]
    wx, wy = pc[0] - pb[0], pc[1] - pb[1]
    sq = ux * ux + uy * uy + vx * vx + vy * vy + wx * wx + wy * wy
    return 2.0 * math.sqrt(3.0) * (ux * vy - uy * vx) / sq


class _Rebuild:
    """One rebuild call: applies its events to the topology and records what the NodeMap needs."""

    def __init__(self, topo: Topology):
        self.topo = topo
        self.old_node_count, self.old_tri_count = topo.node_count, topo.tri_count
        self.node_source: list = []  # (s0, s1, w) of each appended node, over pre-call nodes
        self.tri_source: list = []  # pre-call parent of each appended triangle
        self.tri_changed: set = set()

    # -- records ------------------------------------------------------------------------------

    def source(self, v: int) -> tuple:
        i = v - self.old_node_count
        return (v, v, 0.0) if i < 0 else self.node_source[i]

    def blend(self, a: int, b: int, t: float):
        """Source (s0, s1, w) of the point (1 - t) a + t b over pre-call nodes, or None where that
        takes more than two of them."""
        weight: dict = {}
        for (s0, s1, w), f in ((self.source(a), 1.0 - t), (self.source(b), t)):
            weight[s0] = weight.get(s0, 0.0) + f * (1.0 - w)
            if w != 0.0:
                weight[s1] = weight.get(s1, 0.0) + f * w
        nodes = [s for s, c in weight.items() if c != 0.0]
        if len(nodes) > 2:
            return None
        return (nodes[0], nodes[0], 0.0) if len(nodes) == 1 else (nodes[0], nodes[1], weight[nodes[1]])

    def at(self, source: tuple) -> tuple:
        """Rest position of a source, computed as NodeMap.interpolate does (so rest area is exact)."""
        s0, s1, w = source
        (x0, y0), (x1, y1) = self.topo.position(s0), self.topo.position(s1)
        return (1.0 - w) * x0 + w * x1, (1.0 - w) * y0 + w * y1

    def new_node(self, source: tuple) -> int:
        self.node_source.append(source)
        return self.topo.add_node(*self.at(source))

    def copy_node(self, v: int) -> int:
        self.node_source.append(self.source(v))
        return self.topo.add_node(*self.topo.position(v))

    def split(self, t: int, k: int, q: int) -> int:
        t2 = self.topo.split_edge(t, k, q)
        self._changed(t)
        self.tri_source.append(t if t < self.old_tri_count else self.tri_source[t - self.old_tri_count])
        return t2

    def rename(self, t: int, c: int, v2: int) -> None:
        self.topo.rename(t, c, v2)
        self._changed(t)

    def _changed(self, t: int) -> None:
        if t < self.old_tri_count:
            self.tri_changed.add(t)

    def node_map(self, skipped: tuple) -> NodeMap:
        src = np.array([(s0, s1) for s0, s1, _ in self.node_source], dtype=np.int64).reshape(-1, 2)
        return NodeMap(
            old_node_count=self.old_node_count,
            node_source=src,
            node_weight=np.array([w for _, _, w in self.node_source], dtype=np.float64),
            old_tri_count=self.old_tri_count,
            tri_source=np.array(self.tri_source, dtype=np.int64),
            tri_changed=np.array(sorted(self.tri_changed), dtype=np.int64),
            skipped_events=skipped,
        )

    # -- one event ----------------------------------------------------------------------------

    def fracture(self, p: int, normal: tuple) -> Optional[str]:
        """Cut through node p perpendicular to the unit ``normal``; returns why nothing was cut, or None."""
        d = (-normal[1], normal[0])
        fan = self.fan(p)
        rays = [(sign, (sign * d[0], sign * d[1])) for sign in (1.0, -1.0)]
        if not fan.closed:  # a node on a boundary or a crack is cut once, into its material
            rays = [max(rays, key=lambda ray: _clearance(fan, ray[1]))]
            rays = rays if _clearance(fan, rays[0][1]) > ANGLE_SNAP else []
        if not rays:
            return "the crack line does not enter the material at the node (it runs along the boundary)"
        ends = self.crack_ends(p, fan)
        cuts = []
        for sign, r in rays:  # each ray sees the fan as the previous one left it
            cut = self.cut_ray(p, r, fan)
            if cut is not None:
                cuts.append(cut + (sign, r))
        if not cuts:
            return "no cut along the crack line keeps the triangles above the quality floor"
        self.open_cuts(p, fan, cuts, ends)
        return None

    def fan(self, p: int) -> Fan:
        topo = self.topo
        tris, closed = topo.fan(p)
        pos, tri = topo.node_rest, topo.tri_nodes
        xp, yp = pos[p].tolist()
        t, c = tris[0]
        a = tri.item(t, (c + 1) % 3)
        ax, ay = pos[a].tolist()
        ax, ay = ax - xp, ay - yp
        first, wedges, start = (ax, ay), [], 0.0
        for t, c in tris:  # consecutive wedges share an edge: this b is the next a
            b = tri.item(t, (c + 2) % 3)
            bx, by = pos[b].tolist()
            bx, by = bx - xp, by - yp
            angle = math.atan2(ax * by - ay * bx, ax * bx + ay * by)
            wedges.append(Wedge(t, c, a, b, start, angle))
            start += angle
            a, ax, ay = b, bx, by
        return Fan(wedges, closed, first)

    def crack_ends(self, p: int, fan: Fan) -> list:
        """[(crack edge, X_far - X_p, arc at p, arc at its far end)] of the crack edges bounding p's
        fan, read before the cut adds more."""
        if fan.closed:
            return []
        topo, out = self.topo, []
        xp, yp = topo.position(p)
        for u, w in ((p, fan.wedges[0].a), (fan.wedges[-1].b, p)):
            e = topo.crack_of.get(half_edge(u, w))
            if e is None:
                continue
            far = w if u == p else u
            arc_u, arc_w = topo.crack_arc[e].tolist()
            arc_p, arc_far = (arc_u, arc_w) if u == p else (arc_w, arc_u)
            fx, fy = topo.position(far)
            out.append((e, (fx - xp, fy - yp), arc_p, arc_far))
        return out

    def cut_ray(self, p: int, r: tuple, fan: Fan) -> Optional[tuple]:
        """Prepare the cut along ray r from p (splitting triangles where needed, and their wedges in
        ``fan``). Returns (x, surrounded): the far node of the cut edge (p, x), and whether x was
        inserted inside an interior edge (its four triangles surround it, so the cut leaves them one
        fan: the new crack tip). None where no cut is acceptable."""
        psi = _ray_angle(fan, r)
        i = next((i for i, w in enumerate(fan.wedges) if psi < w.start + w.angle), len(fan.wedges) - 1)
        wedge = fan.wedges[i]
        to_a, to_b = psi - wedge.start, wedge.start + wedge.angle - psi
        free_a = fan.closed or wedge is not fan.wedges[0]  # p-a is not a boundary edge
        free_b = fan.closed or wedge is not fan.wedges[-1]
        t = self.crossing(p, wedge, r)
        if min(to_a, to_b) < ANGLE_SNAP:
            snap = wedge.a if to_a <= to_b else wedge.b
        elif t < T_SNAP or t > 1.0 - T_SNAP:
            snap = wedge.a if t < 0.5 else wedge.b
        else:
            snap = None
        if snap is not None and (free_a if snap == wedge.a else free_b):
            return snap, False
        plan = self.plan_split(p, wedge, t)
        if plan is not None:
            q, t2 = self.apply_split(plan)
            self.halve(p, fan, i, q, t2)
            return q, plan.twin is None and plan.across >= 0
        nearer, free = (wedge.a, free_a) if to_a <= to_b else (wedge.b, free_b)
        return (nearer, False) if free else None

    def crossing(self, p: int, wedge: Wedge, r: tuple) -> float:
        """t where the ray meets ab: t = d_a / (d_a - d_b), d the signed distance from the crack line."""
        (xp, yp), (ax, ay), (bx, by) = (self.topo.position(v) for v in (p, wedge.a, wedge.b))
        da = r[0] * (ay - yp) - r[1] * (ax - xp)
        db = r[0] * (by - yp) - r[1] * (bx - xp)
        return da / (da - db)

    def plan_split(self, p: int, wedge: Wedge, t: float) -> Optional[_Split]:
        """The split of wedge's edge ab at t, or None where it needs more than two pre-call sources
        or makes a triangle below the quality floor."""
        topo = self.topo
        a, b, k = wedge.a, wedge.b, (wedge.corner + 1) % 3
        source_q = self.blend(a, b, t)
        if source_q is None:
            return None
        q = self.at(source_q)
        pos = topo.position
        pieces = [(pos(p), pos(a), q), (pos(p), q, pos(b))]
        across, twin, source_q2 = topo.tri_adj.item(wedge.tri, k), None, None
        if across >= 0:
            j = topo.tri_adj[across].tolist().index(wedge.tri)
        else:
            twin = topo.boundary_twin(a, b)
            if twin is None:
                return _Split(wedge.tri, k, t, source_q, -1, -1, None, None) if _above(topo, pieces) else None
            across, j = topo.edge_owner(*twin)
            source_q2 = self.blend(twin[1], twin[0], t)
            if source_q2 is None:
                return None
        b2, a2, apex = (topo.row(across)[(j + i) % 3] for i in range(3))
        q2 = q if source_q2 is None else self.at(source_q2)
        pieces += [(pos(b2), q2, pos(apex)), (q2, pos(a2), pos(apex))]
        return _Split(wedge.tri, k, t, source_q, across, j, twin, source_q2) if _above(topo, pieces) else None

    def apply_split(self, plan: _Split) -> tuple[int, int]:
        """Split as planned: the wedge (p, a, b) becomes (p, a, q) + the new (q, b, p); returns (q, new)."""
        topo = self.topo
        a, b = (topo.tri_nodes.item(plan.tri, (plan.edge + i) % 3) for i in range(2))
        q = self.new_node(plan.source_q)
        t2 = self.split(plan.tri, plan.edge, q)
        if plan.twin is not None:
            q2 = self.new_node(plan.source_q2)
            self.split(plan.across, plan.across_edge, q2)
            topo.split_twins(a, b, q, plan.twin[1], plan.twin[0], q2, plan.t)
        elif plan.across >= 0:  # the neighbour (b, a, c) becomes (b, q, c) + (q, a, c)
            n2 = self.split(plan.across, plan.across_edge, q)
            topo.link(plan.tri, plan.edge, n2, 0)
            topo.link(t2, 0, plan.across, plan.across_edge)
        return q, t2

    def halve(self, p: int, fan: Fan, i: int, q: int, t2: int) -> None:
        """Replace wedge i of p's fan, split at q, by its halves (p, a, q) and (q, b, p)."""
        w = fan.wedges[i]
        (xp, yp), (ax, ay), (qx, qy) = (self.topo.position(v) for v in (p, w.a, q))
        ax, ay, qx, qy = ax - xp, ay - yp, qx - xp, qy - yp
        angle = math.atan2(ax * qy - ay * qx, ax * qx + ay * qy)
        fan.wedges[i:i + 1] = [Wedge(w.tri, w.corner, w.a, q, w.start, angle),
                               Wedge(t2, 2, q, w.b, w.start + angle, w.angle - angle)]

    def open_cuts(self, p: int, fan: Fan, cuts: list, ends: list) -> None:
        """Turn the edges (p, x) of the cuts into crack edges, then give each fan around p and
        around every x its own node (docs/method.md section 7's general rule)."""
        topo = self.topo
        fan_p = [(w.tri, w.corner) for w in fan.wedges]
        # Walked before severing, as afterwards they fall apart; a surrounded x keeps one fan.
        fans_x = [None if surrounded else topo.fan(x)[0] for x, surrounded, _, _ in cuts]
        new_crack = None
        for x, _, sign, r in cuts:
            t, c = next((w.tri, w.corner) for w in fan.wedges if w.a == x)
            topo.sever(t, c)
            (xp, yp), (xx, yx) = topo.position(p), topo.position(x)
            length = math.hypot(xx - xp, yx - yp)
            if ends:
                e, _, arc_p, arc_far = min(ends, key=lambda end: end[1][0] * r[0] + end[1][1] * r[1])
                crack, sign = topo.crack_id.item(e), (1.0 if arc_p >= arc_far else -1.0)
            else:
                if new_crack is None:
                    new_crack, topo.next_crack = topo.next_crack, topo.next_crack + 1
                crack, arc_p = new_crack, 0.0
            arc_x = arc_p + sign * length
            topo.pair_cracks(topo.add_crack_edge(p, x, crack, arc_p, arc_x),
                             topo.add_crack_edge(x, p, crack, arc_x, arc_p))
        self.separate(p, fan_p)
        for (x, _, _, _), fan_x in zip(cuts, fans_x):
            if fan_x is not None:
                self.separate(x, fan_x)

    def separate(self, v: int, fan: list) -> None:
        """Give every run of v's fan between boundary edges but one its own copy of v; the run with
        the lowest triangle index keeps v."""
        runs = _runs(self.topo, fan)
        keep = min(runs, key=lambda run: min(t for t, _ in run))
        for run in runs:
            if run is keep:
                continue
            copy = self.copy_node(v)
            for t, c in run:
                self.rename(t, c, copy)
        self.topo.node_tri[v] = keep[0][0]


def _ray_angle(fan: Fan, r: tuple) -> float:
    """Angle of ray r counter-clockwise from the fan's first edge, in [0, 2 pi) [rad]."""
    ex, ey = fan.first
    return math.atan2(ex * r[1] - ey * r[0], ex * r[0] + ey * r[1]) % (2.0 * math.pi)


def _clearance(fan: Fan, r: tuple) -> float:
    """Angle between ray r and the nearer boundary edge of an open fan, negative outside it [rad]."""
    psi = _ray_angle(fan, r)
    return min(psi, fan.wedges[-1].start + fan.wedges[-1].angle - psi)


def _above(topo: Topology, pieces: list) -> bool:
    return min(_quality(*tri) for tri in pieces) >= topo.quality_floor


def _runs(topo: Topology, fan: list) -> list:
    """Split a fan (walked before the cut) into the runs joined through edges that are still not
    boundary edges."""
    cut_after = [topo.tri_adj.item(t, (c + 2) % 3) < 0 for t, c in fan]
    s = cut_after.index(True) + 1  # start after a boundary edge (a closed fan has one once cut)
    runs, run = [], []
    for entry, cut in zip(fan[s:] + fan[:s], cut_after[s:] + cut_after[:s]):
        run.append(entry)
        if cut:
            runs.append(run)
            run = []
    return runs


# -- validation (O(M), vectorised; for tests and runs) --------------------------------------------

def validate(model: Model, quality_floor: float | None = None) -> None:
    """Raise :class:`RebuildError` naming the first invariant ``model`` breaks, or return None.

    Checks: a valid mesh (:func:`~warp_paper.mesh.check_mesh`: positive rest areas, no duplicate
    triangles, each edge in at most two consistently oriented triangles, no unused nodes, one fan
    per node); no triangle below ``quality_floor`` (default: the topology's floor; none for a model
    that has no topology); no T-junction; crack edges that are boundary edges paired 1:1 with
    coincident, reversed partners of equal arc length; and a topology that agrees with the arrays.
    """
    topo = model.topology
    if topo is not None:
        _check_fresh(topo, model)
    pos, tri = model.node_rest_position, model.tri_nodes
    try:
        check_mesh(pos, tri)
    except MeshError as e:
        raise RebuildError(f"mesh: {e}") from e
    floor = quality_floor if quality_floor is not None else (None if topo is None else topo.quality_floor)
    if floor is not None:
        quality = tri_quality(pos, tri)
        bad = np.flatnonzero(quality < floor * (1.0 - 1e-9))
        if bad.size:
            raise RebuildError(f"quality: triangle {bad[0]} {tri[bad[0]].tolist()} has quality "
                               f"{quality[bad[0]]:.4g}, below the floor {floor:.4g}")
    boundary = boundary_half_edges(tri)
    check_t_junctions(pos, *boundary)
    check_crack_edges(model, *boundary)
    if topo is not None:
        topo.check()
