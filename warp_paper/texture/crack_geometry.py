"""Torn-edge strips along crack sides: polylines with a shared arc length and mitred quad strips
(docs/method.md section 8, the paper's 3.4.2 and Fig. 10).

Sides. A crack edge runs counter-clockwise around its triangle, so its paper lies on its left.
An edge whose material arc length grows along it belongs to side +1, its partner (same material
points, reversed) to side -1. Each side is drawn as polylines ordered by increasing arc length s,
so both sides carry the same s at the same material point and share the noise texture.

Strips. Each side gets a strip that straddles its drawn edge: offset o in [-inner, +outer] [m]
along the outward normal (o > 0 lies in the crack gap, o < 0 over the side's own paper). The inner
half lets the mask take paper away where the torn boundary dips into the sheet, the outer half
adds paper where it juts into the gap. Texture coordinates are (s, o); o is the exact
perpendicular distance to the drawn segment everywhere in its quad, s is constant across each
joint so the torn boundary stays continuous through corners.

Joints. Neighbouring quads meet on the corner's bisector (miter), which leaves neither gap nor
overlap. On the convex side of a corner sharper than the miter limit the quads end square and a
bevel triangle fills the wedge. On the concave side of a sharp corner between short segments the
strip narrows (at the corner and at the segments' far ends) until its quads stay on their sides of
the bisector, so they never fold over each other. Not resolved: a polyline that comes back within
a strip width of itself across several segments.

Compose order (:class:`StripMesh`): triangles of the inner halves come first. A renderer draws
them with dst *= mask (erase the paper the tear took away), then the outer halves with
dst += mask (add the paper the tear left), in coverage; see :mod:`warp_paper.texture.atlas`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..geometry import orient_ccw
from ..model import CrackEdges

__all__ = ["CrackPolylines", "StripMesh", "crack_polylines", "strip_mesh", "crack_strips"]

# A concave joint's miter point may reach at most this fraction of either adjacent segment, so the
# joints at both ends of a segment never cross.
_CONCAVE_REACH = 0.5


@dataclass(frozen=True)
class CrackPolylines:
    """Every side of every crack as a polyline of increasing material arc length (CSR layout).

    point_position: (P, 2) float64, drawn position of each point [m].
    point_s: (P,) float64, material arc length along the crack [m], shared by both sides.
    point_node: (P,) int32, the node each point draws.
    polyline_start: (L + 1,) int64, polyline l owns points polyline_start[l]:polyline_start[l + 1].
    polyline_side: (L,) int8, +1 or -1 (see the module docstring).
    polyline_crack: (L,) int32, the crack each polyline belongs to.
    edge_order: (P - L,) int64, the crack edge drawn by each segment, in polyline order.
    """

    point_position: np.ndarray
    point_s: np.ndarray
    point_node: np.ndarray
    polyline_start: np.ndarray
    polyline_side: np.ndarray
    polyline_crack: np.ndarray
    edge_order: np.ndarray

    @property
    def polyline_count(self) -> int:
        return int(self.polyline_side.shape[0])

    def at(self, node_position: np.ndarray) -> "CrackPolylines":
        """The same polylines drawn at new node positions (N, 2) [m]: between fracture events
        only positions change, so a viewer chains once per event and calls this every frame."""
        return replace(self, point_position=np.asarray(node_position, dtype=np.float64)[self.point_node])

    def point_polyline(self) -> np.ndarray:
        """(P,) int64, the polyline each point belongs to."""
        return np.repeat(np.arange(self.polyline_count), np.diff(self.polyline_start))


@dataclass(frozen=True)
class StripMesh:
    """Triangles of all torn-edge strips, ready to upload.

    vertex_position: (V, 2) float64 [m]. vertex_uv: (V, 2) float64, (s, o): material arc length
    and signed offset from the drawn edge, positive out of the paper [m]. vertex_side: (V,) int8,
    +1 / -1. vertex_crack: (V,) int32. tri_vertices: (T, 3) int32, counter-clockwise.
    erase_tri_count: the first this many triangles cover the paper (o <= 0) and are composed
    first (dst *= mask); the rest lie in the gap (dst += mask).
    """

    vertex_position: np.ndarray
    vertex_uv: np.ndarray
    vertex_side: np.ndarray
    vertex_crack: np.ndarray
    tri_vertices: np.ndarray
    erase_tri_count: int

    @property
    def tri_count(self) -> int:
        return int(self.tri_vertices.shape[0])


def crack_polylines(crack_edges: CrackEdges, node_position: np.ndarray) -> CrackPolylines:
    """Chain the paired crack edges into one polyline per connected run of each crack side.

    crack_edges: the model's :class:`CrackEdges`. node_position: (N, 2) positions to draw [m].
    Raises ValueError naming the field on malformed input (bad shapes, node indices out of range,
    edges of zero arc length, a side branching or closing on itself).
    """
    node_position = _check_inputs(crack_edges, node_position)
    nodes, arc, crack = crack_edges.nodes, crack_edges.arc, crack_edges.crack
    side = np.where(arc[:, 1] > arc[:, 0], 1, -1).astype(np.int8)
    lo = np.where(side > 0, nodes[:, 0], nodes[:, 1]).astype(np.int64)
    hi = np.where(side > 0, nodes[:, 1], nodes[:, 0]).astype(np.int64)
    pred = _predecessors(lo, hi, crack, side)
    root = _chain_roots(pred)
    order = np.lexsort((arc.min(axis=1), root))
    first = np.ones(order.size, dtype=bool)
    first[1:] = root[order[1:]] != root[order[:-1]]
    edge_start = np.flatnonzero(first)
    polyline_edges = np.diff(np.append(edge_start, order.size))
    # Polyline l's points: the low node of each of its edges, then the high node of its last edge.
    polyline_start = np.concatenate([[0], np.cumsum(polyline_edges + 1)]).astype(np.int64)
    line_of_edge = np.repeat(np.arange(edge_start.size), polyline_edges)
    point_of_edge = np.arange(order.size) + line_of_edge
    last_edge = order[edge_start + polyline_edges - 1]
    point_node = np.empty(polyline_start[-1], dtype=np.int64)
    point_s = np.empty(polyline_start[-1])
    point_node[point_of_edge] = lo[order]
    point_s[point_of_edge] = arc.min(axis=1)[order]
    point_node[polyline_start[1:] - 1] = hi[last_edge]
    point_s[polyline_start[1:] - 1] = arc.max(axis=1)[last_edge]
    head = order[edge_start]
    return CrackPolylines(
        point_position=node_position[point_node],
        point_s=point_s,
        point_node=point_node.astype(np.int32),
        polyline_start=polyline_start,
        polyline_side=side[head],
        polyline_crack=crack[head].astype(np.int32),
        edge_order=order.astype(np.int64),
    )


def _check_inputs(crack_edges: CrackEdges, node_position) -> np.ndarray:
    pos = np.asarray(node_position, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != 2 or not np.isfinite(pos).all():
        raise ValueError(f"node_position must be a finite (N, 2) array, got shape {pos.shape}")
    k = crack_edges.count
    shapes = {"nodes": (k, 2), "partner": (k,), "crack": (k,), "arc": (k, 2)}
    for name, shape in shapes.items():
        if getattr(crack_edges, name).shape != shape:
            raise ValueError(f"crack_edges.{name} must have shape {shape}, got {getattr(crack_edges, name).shape}")
    if k and (crack_edges.nodes.min() < 0 or crack_edges.nodes.max() >= pos.shape[0]):
        raise ValueError(f"crack_edges.nodes index out of range [0, {pos.shape[0]}): "
                         f"min {crack_edges.nodes.min()}, max {crack_edges.nodes.max()}")
    if k and crack_edges.crack.min() < 0:
        raise ValueError(f"crack_edges.crack must be non-negative, got {crack_edges.crack.min()}")
    arc = crack_edges.arc
    bad = np.flatnonzero(~np.isfinite(arc).all(axis=1) | (arc[:, 0] == arc[:, 1]))
    if bad.size:
        raise ValueError(f"crack_edges.arc of edge {int(bad[0])} must be finite with distinct ends, "
                         f"got {arc[bad[0]].tolist()}")
    return pos


def _predecessors(lo, hi, crack, side) -> np.ndarray:
    """(K,) int64, the edge before each edge on its crack side (low node = this high node), or -1."""
    group = (crack.astype(np.int64) * 2 + (side > 0)) << 32
    key_lo, key_hi = group | lo, group | hi
    order = np.argsort(key_lo, kind="stable")
    sorted_lo = key_lo[order]
    dup = np.flatnonzero(sorted_lo[1:] == sorted_lo[:-1])
    if dup.size:
        raise ValueError(f"crack_edges: crack {int(crack[order[dup[0]]])} branches at node "
                         f"{int(lo[order[dup[0]]])} (two edges of one side leave it)")
    pos = np.minimum(np.searchsorted(sorted_lo, key_hi), order.size - 1)
    hit = sorted_lo[pos] == key_hi
    pred = np.full(lo.size, -1, dtype=np.int64)
    pred[order[pos[hit]]] = np.flatnonzero(hit)
    return pred


def _chain_roots(pred: np.ndarray) -> np.ndarray:
    """(K,) int64, the first edge of each edge's chain, by pointer jumping (log K passes)."""
    root = np.where(pred < 0, np.arange(pred.size), pred)
    for _ in range(max(1, int(np.ceil(np.log2(max(pred.size, 2))))) + 1):
        root = root[root]
    if pred.size and (pred[root] >= 0).any():
        raise ValueError("crack_edges: a crack side closes on itself (its arc length cannot grow around a loop)")
    return root


def strip_mesh(polylines: CrackPolylines, inner_width: float, outer_width: float,
               miter_limit: float = 4.0) -> StripMesh:
    """Quad strips along the polylines (module docstring): inner_width into the paper and
    outer_width into the gap [m], mitred joints, bevels where the miter would exceed
    ``miter_limit`` times the width (4, as SVG's default: corners sharper than 29 degrees)."""
    for name, v in (("inner_width", inner_width), ("outer_width", outer_width)):
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"strip {name} must be positive, got {v!r}")
    if not (np.isfinite(miter_limit) and miter_limit >= 1):
        raise ValueError(f"strip miter_limit must be >= 1, got {miter_limit!r}")
    frame = _point_frames(polylines)
    halves = [_half_joints(frame, -inner_width, miter_limit), _half_joints(frame, outer_width, miter_limit)]
    return _assemble(polylines, frame, halves)


def crack_strips(crack_edges: CrackEdges, node_position: np.ndarray, half_width: float,
                 miter_limit: float = 4.0) -> StripMesh:
    """The strips of a model's cracks drawn at ``node_position``: ``half_width`` [m] on both
    sides of every drawn edge (the texture's :attr:`TornEdgeStyle.half_width`)."""
    return strip_mesh(crack_polylines(crack_edges, node_position), half_width, half_width, miter_limit)


@dataclass(frozen=True)
class _Frames:
    """Per point: incoming and outgoing unit direction and outward normal, adjacent lengths."""

    position: np.ndarray   # (P, 2)
    d_in: np.ndarray       # (P, 2)
    d_out: np.ndarray      # (P, 2)
    n_in: np.ndarray       # (P, 2)
    n_out: np.ndarray      # (P, 2)
    length_in: np.ndarray   # (P,) drawn length of the incoming segment [m]
    length_out: np.ndarray  # (P,) drawn length of the outgoing segment [m]
    first: np.ndarray       # (P,) bool, the polyline starts here
    last: np.ndarray        # (P,) bool, the polyline ends here
    segment_point: np.ndarray  # (S,) first point of each segment


def _point_frames(pl: CrackPolylines) -> _Frames:
    p = pl.point_position
    line = pl.point_polyline()
    first = np.zeros(p.shape[0], dtype=bool)
    first[pl.polyline_start[:-1]] = True
    last = np.zeros(p.shape[0], dtype=bool)
    last[pl.polyline_start[1:] - 1] = True
    seg_point = np.flatnonzero(~last)
    d = p[seg_point + 1] - p[seg_point]
    length = np.linalg.norm(d, axis=1)
    d = d / np.maximum(length, np.finfo(float).tiny)[:, None]
    # Outward normal: right of the direction of travel for side +1 (its paper is on the left).
    side = pl.polyline_side[line[seg_point]].astype(np.float64)
    n = side[:, None] * np.stack([d[:, 1], -d[:, 0]], axis=1)
    seg_of_point = np.arange(p.shape[0]) - line  # outgoing segment of a non-last point
    out = np.where(last, seg_of_point - 1, seg_of_point)
    inc = np.where(first, seg_of_point, seg_of_point - 1)
    return _Frames(p, d[inc], d[out], n[inc], n[out], length[inc], length[out], first, last, seg_point)


@dataclass(frozen=True)
class _HalfJoints:
    """One half of the strip at every point: the end vertex of the incoming quad, the start vertex
    of the outgoing one (equal unless bevelled), their offset o [m], and the bevel flag."""

    end: np.ndarray         # (P, 2)
    start: np.ndarray       # (P, 2)
    o: np.ndarray           # (P,)
    bevel: np.ndarray       # (P,) bool


def _half_joints(f: _Frames, offset: float, miter_limit: float) -> _HalfJoints:
    """Joint vertices of the half at signed ``offset`` (o < 0 inner, o > 0 outer)."""
    c = np.einsum("ij,ij->i", f.n_in, f.n_out)
    sin = np.abs(f.d_in[:, 0] * f.d_out[:, 1] - f.d_in[:, 1] * f.d_out[:, 0])
    q = np.sign(offset)
    convex = q * np.einsum("ij,ij->i", f.n_in, f.d_out) < 0
    folded = 1.0 + c <= 0.0  # the polyline doubles back: no bisector
    # Miter length / width = 1 / cos(theta / 2) = sqrt(2 / (1 + cos theta)).
    bevel = convex & (2.0 > miter_limit ** 2 * (1.0 + c))
    width = np.minimum(abs(offset), _concave_width_limit(f, c, sin, convex))
    o = q * np.where(folded, 0.0, width)
    # Miter point: P + o (n_in + n_out) / (1 + cos theta) lies at distance o from both segment lines.
    miter = f.position + (o / np.where(folded | bevel, 1.0, 1.0 + c))[:, None] * (f.n_in + f.n_out)
    miter = np.where(folded[:, None], f.position, miter)
    end = np.where(bevel[:, None], f.position + o[:, None] * f.n_in, miter)
    start = np.where(bevel[:, None], f.position + o[:, None] * f.n_out, miter)
    return _HalfJoints(end, start, o, bevel)


def _concave_width_limit(f: _Frames, c, sin, convex) -> np.ndarray:
    """(P,) the widest this half may be at each point so that no quad crosses the bisector of a
    concave corner at either end of it (which would fold it onto its neighbour's).

    A quad vertex at width o stays on its side of a concave corner's bisector while it sits at
    least o / tan(alpha / 2) along the segment from that corner (alpha the interior angle), so it
    is held to _CONCAVE_REACH * tan(alpha / 2) times the segment length: at the corner itself
    and at the segment's other end.
    """
    safe_sin = np.where(sin > 0, sin, 1.0)
    with np.errstate(over="ignore"):  # a denormal sine: tan(alpha / 2) is +inf, no limit, as intended
        tan_half = np.where(sin > 0, (1.0 + c) / safe_sin, np.where(c > 0, np.inf, 0.0))
    reach = np.where(convex, np.inf, _CONCAVE_REACH * tan_half)  # per metre of segment
    prev_reach = np.where(f.first, np.inf, np.roll(reach, 1))
    next_reach = np.where(f.last, np.inf, np.roll(reach, -1))
    with np.errstate(invalid="ignore"):  # inf * 0 never occurs: lengths are positive
        return np.minimum.reduce([reach * np.minimum(f.length_in, f.length_out),
                                  prev_reach * f.length_in, next_reach * f.length_out])


def _assemble(pl: CrackPolylines, f: _Frames, halves: list) -> StripMesh:
    """Index the joint vertices (centre, then end/start per half; start shares end unless
    bevelled) and emit two triangles per quad plus the bevel triangles, inner half first."""
    n_pts = f.position.shape[0]
    line = pl.point_polyline()
    slot_pos = [f.position] + [x for h in halves for x in (h.end, h.start)]
    slot_o = [np.zeros(n_pts)] + [h.o for h in halves for _ in range(2)]
    keep = [np.ones(n_pts, bool)] + [x for h in halves for x in (np.ones(n_pts, bool), h.bevel)]
    keep = np.stack(keep, axis=1)                       # (P, 5)
    index = np.cumsum(keep.reshape(-1)).reshape(n_pts, 5) - 1
    for k in (2, 4):                                    # an unbevelled start is its end vertex
        index[:, k] = np.where(keep[:, k], index[:, k], index[:, k - 1])
    flat = keep.reshape(-1)
    point_of_slot = np.repeat(np.arange(n_pts), 5)[flat]
    position = np.stack(slot_pos, axis=1).reshape(-1, 2)[flat]
    uv = np.stack([pl.point_s[point_of_slot], np.stack(slot_o, axis=1).reshape(-1)[flat]], axis=1)
    tris = []
    for h, (k_end, k_start) in zip(halves, ((1, 2), (3, 4))):
        a = f.segment_point
        quads = np.stack([index[a, 0], index[a + 1, 0], index[a + 1, k_end], index[a, k_start]], axis=1)
        wedge = np.flatnonzero(h.bevel)
        wedge_tris = np.stack([index[wedge, 0], index[wedge, k_end], index[wedge, k_start]], axis=1)
        tris.append(np.concatenate([_split_quads(position, quads), wedge_tris]))
    erase_count = tris[0].shape[0]
    tri = orient_ccw(position, np.concatenate(tris))
    return StripMesh(
        vertex_position=position,
        vertex_uv=uv,
        vertex_side=pl.polyline_side[line[point_of_slot]].astype(np.int8),
        vertex_crack=pl.polyline_crack[line[point_of_slot]].astype(np.int32),
        tri_vertices=tri,
        erase_tri_count=int(erase_count),
    )


def _split_quads(position: np.ndarray, quads: np.ndarray) -> np.ndarray:
    """Two triangles per quad (Q, 4), cut along the diagonal that keeps both on the quad's side
    (a quad whose two ends have different widths may be non-convex)."""
    def area(t):
        a, b, c = (position[t[:, k]] for k in range(3))
        return (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])

    a1, a2 = quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]
    b1, b2 = quads[:, [0, 1, 3]], quads[:, [1, 2, 3]]
    use_b = area(a1) * area(a2) <= 0.0
    t1 = np.where(use_b[:, None], b1, a1)
    t2 = np.where(use_b[:, None], b2, a2)
    return np.concatenate([t1, t2])
