"""The incremental adjacency the mesh rebuild keeps between fracture events (docs/method.md section 7).

Built once from a Model (vectorised, O(M log M)), then updated in place: a fracture event touches
a handful of triangles, so every query and update here costs O(1) or O(valence), never O(mesh).
Buffers keep spare capacity (the capacity doubles), so appends are amortised O(1), and the Model a
rebuild returns holds views of their first rows.

A **half-edge** u -> w is the edge of the triangle that lists u then w counter-clockwise; its key
is ``(u << 32) | w``. Boundary edges come in **twins** where the sheet is cut: the two sides of a
crack (partners in :class:`~warp_paper.model.CrackEdges`) and the two sides of a slit made by
:func:`~warp_paper.mesh.polygon_mesh` share their material points, so a node inserted on one side
is inserted on the other as well (no T-junction across the cut).

The module ends with the vectorised invariant checks that :func:`warp_paper.fracture.rebuild.validate` runs.
"""

from __future__ import annotations

import numpy as np

from ..errors import RebuildError
from ..geometry import signed_areas
from ..model import CrackEdges, Model

__all__ = ["Topology", "half_edge", "tri_quality", "boundary_half_edges", "check_t_junctions",
           "check_crack_edges"]

NO_TRI = -1


def half_edge(u: int, w: int) -> int:
    """Key of the directed edge u -> w (node indices below 2**32)."""
    return (u << 32) | w


def tri_quality(node_position: np.ndarray, tri_nodes: np.ndarray) -> np.ndarray:
    """(M,) float64 shape quality 4 sqrt(3) area / (sum of squared edge lengths): 1 for an
    equilateral triangle, 0.866 for the grid's right isosceles one, -> 0 for a sliver."""
    p = node_position[tri_nodes]
    sq = ((p[:, [1, 2, 0]] - p) ** 2).sum(axis=(1, 2))
    return 4.0 * np.sqrt(3.0) * signed_areas(node_position, tri_nodes) / sq


def _with_capacity(rows: np.ndarray, dtype, fill) -> np.ndarray:
    """A buffer holding ``rows`` with as many spare rows again (at least 16)."""
    rows = np.asarray(rows, dtype=dtype)
    buf = np.full((max(16, 2 * rows.shape[0]),) + rows.shape[1:], fill, dtype)
    buf[: rows.shape[0]] = rows
    return buf


def _doubled(buf: np.ndarray, fill) -> np.ndarray:
    """A copy of ``buf`` with twice the rows, the new ones set to ``fill`` (amortised O(1) appends)."""
    new = np.full((2 * buf.shape[0],) + buf.shape[1:], fill, buf.dtype)
    new[: buf.shape[0]] = buf
    return new


def _tri_adjacency(tri_nodes: np.ndarray) -> np.ndarray:
    """(M, 3) int32: the triangle across edge k = (tri[k], tri[k+1]) of each triangle, -1 on a boundary."""
    m = tri_nodes.shape[0]
    u, w, key = _directed_keys(tri_nodes)
    order = np.argsort(key, kind="stable")
    sorted_key = key[order]
    if m and (sorted_key[1:] == sorted_key[:-1]).any():
        raise RebuildError("tri_nodes: an edge is used twice in the same direction (non-manifold or "
                           "inconsistently oriented mesh)")
    twin = (w << 32) | u
    pos = np.minimum(np.searchsorted(sorted_key, twin), key.size - 1)
    hit = sorted_key[pos] == twin
    adj = np.where(hit, order[pos] // 3, NO_TRI)
    return adj.reshape(m, 3).astype(np.int32)


class Topology:
    """Adjacency of a Model's mesh, updated in place by :func:`warp_paper.fracture.rebuild.rebuild`.

    Row counts: node_count, tri_count, crack_count (the buffers hold spare rows beyond them).
    node_rest: (cap, 2) float64 rest positions [m]. node_tri: (cap,) int32, one triangle of each
    node (where fan walks start; -1 for a node in no triangle).
    tri_nodes: (cap, 3) int32 counter-clockwise triangles. tri_adj: (cap, 3) int32, the triangle
    across edge k = (tri[k], tri[k+1]), -1 where that edge is on a boundary (cracks included).
    crack_nodes (cap, 2) int32, crack_partner (cap,) int32, crack_id (cap,) int32, crack_arc
    (cap, 2) float64 [m]: the rows of :class:`~warp_paper.model.CrackEdges`.
    crack_of: half-edge key -> crack edge row. slit_twin: half-edge key -> key of the coincident
    boundary edge across a pre-existing slit (both directions stored).
    next_crack: the id the next new crack gets. quality_floor: the lowest :func:`tri_quality` a
    rebuild may create (see :data:`warp_paper.fracture.rebuild.QUALITY_FLOOR`).
    """

    def __init__(self):
        self.node_count = self.tri_count = self.crack_count = 0
        self.crack_of: dict[int, int] = {}
        self.slit_twin: dict[int, int] = {}
        self.next_crack = 0
        self.quality_floor = 0.0
        self._views = None

    # -- construction -------------------------------------------------------------------------

    @classmethod
    def build(cls, model: Model, quality_floor: float) -> "Topology":
        """Adjacency of ``model`` (its arrays are copied into the buffers; the model is not changed).

        quality_floor: the quality no rebuild may go below, capped by the mesh's worst triangle.
        """
        topo = cls()
        tri = np.ascontiguousarray(model.tri_nodes, dtype=np.int32)
        topo.node_count, topo.tri_count = model.node_count, tri.shape[0]
        topo.node_rest = _with_capacity(model.node_rest_position, np.float64, 0.0)
        topo.tri_nodes = _with_capacity(tri, np.int32, NO_TRI)
        topo.tri_adj = _with_capacity(_tri_adjacency(tri), np.int32, NO_TRI)
        node_tri = np.full(topo.node_count, NO_TRI, np.int32)
        node_tri[tri.reshape(-1)] = np.repeat(np.arange(tri.shape[0], dtype=np.int32), 3)
        topo.node_tri = _with_capacity(node_tri, np.int32, NO_TRI)
        topo._ingest_cracks(model.crack_edges)
        topo._find_slit_twins()
        worst = tri_quality(model.node_rest_position, tri).min() if tri.shape[0] else quality_floor
        topo.quality_floor = float(min(quality_floor, worst))
        return topo

    def _ingest_cracks(self, crack: CrackEdges) -> None:
        k = crack.count
        self.crack_count = k
        self.crack_nodes = _with_capacity(crack.nodes.reshape(k, 2), np.int32, NO_TRI)
        self.crack_partner = _with_capacity(crack.partner, np.int32, NO_TRI)
        self.crack_id = _with_capacity(crack.crack, np.int32, NO_TRI)
        self.crack_arc = _with_capacity(crack.arc.reshape(k, 2), np.float64, 0.0)
        self.crack_of = {half_edge(u, w): e for e, (u, w) in enumerate(crack.nodes.tolist())}
        self.next_crack = int(crack.crack.max()) + 1 if k else 0

    def _find_slit_twins(self) -> None:
        """Pair the non-crack boundary edges whose end points coincide reversed (slit sides)."""
        t, k = np.nonzero(self.tri_adj[: self.tri_count] < 0)
        tri = self.tri_nodes
        ends = {}
        for u, w in zip(tri[t, k].tolist(), tri[t, (k + 1) % 3].tolist()):
            if half_edge(u, w) not in self.crack_of:
                ends[tuple(self.node_rest[u].tolist() + self.node_rest[w].tolist())] = half_edge(u, w)
        for (xu, yu, xw, yw), key in ends.items():
            twin = ends.get((xw, yw, xu, yu))
            if twin is not None:
                self.slit_twin[key] = twin

    def copy(self) -> "Topology":
        """An independent copy (buffers and lookups copied)."""
        new = Topology()
        for name, value in vars(self).items():
            setattr(new, name, value.copy() if isinstance(value, (np.ndarray, dict)) else value)
        new._views = None
        return new

    # -- the Model's view ---------------------------------------------------------------------

    def views(self) -> tuple[np.ndarray, np.ndarray, CrackEdges]:
        """Exact-size views of the buffers: (node_rest_position, tri_nodes, crack_edges). The topology
        remembers them: only a model holding these very arrays is described by it."""
        n, m, k = self.node_count, self.tri_count, self.crack_count
        crack = CrackEdges(self.crack_nodes[:k], self.crack_partner[:k], self.crack_id[:k], self.crack_arc[:k])
        self._views = (self.node_rest[:n], self.tri_nodes[:m], crack)
        return self._views

    def describes(self, model: Model) -> bool:
        """Whether ``model`` holds the arrays of this topology's latest :meth:`views`."""
        return self._views is not None and all(
            a is b for a, b in zip((model.node_rest_position, model.tri_nodes, model.crack_edges), self._views))

    # -- queries ------------------------------------------------------------------------------

    def position(self, v: int) -> list:
        """[x, y] rest position of node v [m]."""
        return self.node_rest[v].tolist()

    def row(self, t: int) -> list:
        """[n0, n1, n2] nodes of triangle t."""
        return self.tri_nodes[t].tolist()

    def fan(self, v: int) -> tuple[list, bool]:
        """v's triangles counter-clockwise as (triangle, corner of v) pairs, and whether they close
        around v. An open fan starts where edge (v, next) is a boundary and ends where (prev, v) is.
        Only triangles joined to ``node_tri[v]`` through non-boundary edges are reached."""
        adj, tri = self.tri_adj, self.tri_nodes
        start = t = self.node_tri.item(v)
        c = tri[t].tolist().index(v)
        cw = [(t, c)]
        while True:  # clockwise, across edge (v, next)
            t = adj.item(t, c)
            if t == start:
                return [cw[0]] + cw[:0:-1], True
            if t < 0:
                break
            c = tri[t].tolist().index(v)
            cw.append((t, c))
        t, c = cw[0]
        ccw = []
        while True:  # counter-clockwise from the start, across edge (prev, v)
            t = adj.item(t, (c + 2) % 3)
            if t < 0:
                return cw[::-1] + ccw, False
            c = tri[t].tolist().index(v)
            ccw.append((t, c))

    def edge_owner(self, u: int, w: int) -> tuple[int, int]:
        """(triangle, edge index) of the half-edge u -> w, found around u."""
        for t, c in self.fan(u)[0]:
            if self.tri_nodes.item(t, (c + 1) % 3) == w:
                return t, c
        raise RebuildError(f"topology: no triangle has the edge {u} -> {w}")

    def boundary_twin(self, u: int, w: int):
        """(w', u') of the boundary edge across a crack or slit from the boundary edge u -> w, or None."""
        e = self.crack_of.get(half_edge(u, w))
        if e is not None:
            return tuple(self.crack_nodes[self.crack_partner.item(e)].tolist())
        twin = self.slit_twin.get(half_edge(u, w))
        return None if twin is None else (twin >> 32, twin & 0xFFFFFFFF)

    # -- updates ------------------------------------------------------------------------------

    def add_node(self, x: float, y: float) -> int:
        """Append a node at rest position (x, y); returns its index."""
        v = self.node_count
        if v == self.node_rest.shape[0]:
            self.node_rest, self.node_tri = _doubled(self.node_rest, 0.0), _doubled(self.node_tri, NO_TRI)
        self.node_rest[v] = (x, y)
        self.node_count = v + 1
        return v

    def _add_tri(self, nodes) -> int:
        t = self.tri_count
        if t == self.tri_nodes.shape[0]:
            self.tri_nodes, self.tri_adj = _doubled(self.tri_nodes, NO_TRI), _doubled(self.tri_adj, NO_TRI)
        self.tri_nodes[t] = nodes
        self.tri_count = t + 1
        return t

    def split_edge(self, t: int, k: int, q: int) -> int:
        """Split triangle t = (u, w, c), edge k = u -> w, at node q: t becomes (u, q, c) and the new
        triangle (q, w, c) is returned. Edge u -> q keeps t's old neighbour and q -> w has none: the
        caller links them (:meth:`link`) when the triangle across is split too."""
        row = self.row(t)
        w, c = row[(k + 1) % 3], row[(k + 2) % 3]
        t2 = self._add_tri((q, w, c))
        outer = self.tri_adj.item(t, (k + 1) % 3)  # across w -> c, which moves to t2
        self.tri_nodes[t, (k + 1) % 3] = q
        self.tri_adj[t, (k + 1) % 3] = t2
        self.tri_adj[t2] = (NO_TRI, outer, t)
        if outer >= 0:
            self.tri_adj[outer, self.tri_adj[outer].tolist().index(t)] = t2
        self.node_tri[w] = t2
        self.node_tri[q] = t
        return t2

    def link(self, t: int, k: int, s: int, j: int) -> None:
        """Make edge k of t and edge j of s neighbours."""
        self.tri_adj[t, k] = s
        self.tri_adj[s, j] = t

    def sever(self, t: int, k: int) -> None:
        """Make edge k of t and its twin boundary edges (the first step of cutting along it)."""
        s = self.tri_adj.item(t, k)
        self.tri_adj[t, k] = NO_TRI
        self.tri_adj[s, self.tri_adj[s].tolist().index(t)] = NO_TRI

    def rename(self, t: int, c: int, v2: int) -> None:
        """Give corner c of triangle t the node v2 (a copy of its node), carrying the crack and slit
        records of its two edges along."""
        row = self.tri_nodes[t].tolist()
        v, nxt, prv = row[c], row[(c + 1) % 3], row[(c + 2) % 3]
        self.tri_nodes[t, c] = v2
        self.node_tri[v2] = t
        self._rekey(half_edge(v, nxt), v2, nxt)
        self._rekey(half_edge(prv, v), prv, v2)

    def _rekey(self, old: int, u: int, w: int) -> None:
        new = half_edge(u, w)
        e = self.crack_of.pop(old, None)
        if e is not None:
            self.crack_of[new] = e
            self.crack_nodes[e] = (u, w)
        twin = self.slit_twin.pop(old, None)
        if twin is not None:
            self.slit_twin[new] = twin
            self.slit_twin[twin] = new

    def add_crack_edge(self, u: int, w: int, crack: int, arc_u: float, arc_w: float) -> int:
        """Append the crack edge u -> w (partner unset); returns its row."""
        e = self.crack_count
        if e == self.crack_nodes.shape[0]:
            self.crack_nodes = _doubled(self.crack_nodes, NO_TRI)
            self.crack_partner = _doubled(self.crack_partner, NO_TRI)
            self.crack_id, self.crack_arc = _doubled(self.crack_id, NO_TRI), _doubled(self.crack_arc, 0.0)
        self.crack_nodes[e] = (u, w)
        self.crack_id[e] = crack
        self.crack_arc[e] = (arc_u, arc_w)
        self.crack_of[half_edge(u, w)] = e
        self.crack_count = e + 1
        return e

    def pair_cracks(self, e: int, f: int) -> None:
        self.crack_partner[e] = f
        self.crack_partner[f] = e

    def split_crack_edge(self, e: int, q: int, arc_q: float) -> int:
        """Crack edge e = u -> w becomes u -> q; the returned new edge is q -> w (arc length arc_q at q)."""
        u, w = self.crack_nodes[e].tolist()
        arc_u, arc_w = self.crack_arc[e].tolist()
        del self.crack_of[half_edge(u, w)]
        self.crack_nodes[e] = (u, q)
        self.crack_arc[e] = (arc_u, arc_q)
        self.crack_of[half_edge(u, q)] = e
        return self.add_crack_edge(q, w, self.crack_id.item(e), arc_q, arc_w)

    def split_twins(self, u: int, w: int, q: int, u2: int, w2: int, q2: int, t: float) -> None:
        """Boundary edge u -> w and its twin w2 -> u2 were split at q (fraction t from u) and q2:
        re-pair the halves, u -> q with q2 -> u2 and q -> w with w2 -> q2."""
        e = self.crack_of.get(half_edge(u, w))
        if e is not None:
            f = self.crack_partner.item(e)
            arc_u, arc_w = self.crack_arc[e].tolist()
            arc_q = (1.0 - t) * arc_u + t * arc_w  # one value for both sides, so they match exactly
            e2 = self.split_crack_edge(e, q, arc_q)
            f2 = self.split_crack_edge(f, q2, arc_q)
            self.pair_cracks(e, f2)
            self.pair_cracks(e2, f)
            return
        for key in (half_edge(u, w), half_edge(w2, u2)):
            del self.slit_twin[key]
        for a, b in ((half_edge(u, q), half_edge(q2, u2)), (half_edge(q, w), half_edge(w2, q2))):
            self.slit_twin[a] = b
            self.slit_twin[b] = a

    # -- self-check ---------------------------------------------------------------------------

    def check(self) -> None:
        """Raise :class:`RebuildError` where the incremental records disagree with the arrays
        (O(M); :func:`warp_paper.fracture.rebuild.validate` runs it)."""
        n, m, k = self.node_count, self.tri_count, self.crack_count
        tri = self.tri_nodes[:m]
        bad = np.flatnonzero((_tri_adjacency(tri) != self.tri_adj[:m]).any(axis=1))
        if bad.size:
            raise RebuildError(f"topology: tri_adj of triangle {bad[0]} disagrees with tri_nodes")
        node_tri = self.node_tri[:n]
        owns = (node_tri >= 0) & (tri[np.clip(node_tri, 0, m - 1)] == np.arange(n)[:, None]).any(axis=1)
        if not owns.all():
            raise RebuildError(f"topology: node_tri of node {np.flatnonzero(~owns)[0]} is not one of its triangles")
        crack_rows = {half_edge(u, w): e for e, (u, w) in enumerate(self.crack_nodes[:k].tolist())}
        if crack_rows != self.crack_of:
            raise RebuildError("topology: crack_of disagrees with the crack edges")
        if k and self.next_crack <= self.crack_id[:k].max():
            raise RebuildError(f"topology: next_crack {self.next_crack} is already in use")
        for key, twin in self.slit_twin.items():
            u, w, u2, w2 = key >> 32, key & 0xFFFFFFFF, twin >> 32, twin & 0xFFFFFFFF
            t, c = self.edge_owner(u, w)
            if (self.slit_twin.get(twin) != key or self.tri_adj.item(t, c) >= 0
                    or self.node_rest[[u, w]].tolist() != self.node_rest[[w2, u2]].tolist()):
                raise RebuildError(f"topology: slit edges {u} -> {w} and {u2} -> {w2} are not boundary twins")


# -- invariants of a rebuilt mesh (O(M), vectorised; run by warp_paper.fracture.rebuild.validate) ----------

def _directed_keys(tri: np.ndarray) -> tuple:
    u = tri.reshape(-1).astype(np.int64)
    w = tri[:, [1, 2, 0]].reshape(-1).astype(np.int64)
    return u, w, (u << 32) | w


def boundary_half_edges(tri: np.ndarray) -> tuple:
    """(u, w) int64 arrays of the half-edges u -> w whose twin w -> u is in no triangle."""
    u, w, key = _directed_keys(tri)
    if key.size == 0:
        return u, w
    key = np.sort(key)
    twin = (w << 32) | u
    at = np.minimum(np.searchsorted(key, twin), key.size - 1)
    edge = key[at] != twin  # a sorted search: a hash set over every half-edge costs several times more
    return u[edge], w[edge]


def check_t_junctions(pos: np.ndarray, u: np.ndarray, w: np.ndarray) -> None:
    """Raise :class:`RebuildError` where a node sits inside an edge it is not an end of (a
    T-junction). In a mesh that does not overlap itself only boundary nodes and boundary edges can
    meet that way, so only the boundary half-edges u -> w are searched. Candidates come from a grid
    of cells as large as the longest boundary edge: a node on an edge lies within one cell of the
    edge's midpoint."""
    d = pos[w] - pos[u]
    length2 = (d ** 2).sum(axis=1)
    cell = float(np.sqrt(length2.max()))
    origin = pos.min(axis=0) - cell  # keeps every neighbouring cell index non-negative
    edge_cell = _cell_key(np.floor((0.5 * (pos[u] + pos[w]) - origin) / cell).astype(np.int64))
    order = np.argsort(edge_cell)
    sorted_cell = edge_cell[order]
    nodes = np.unique(np.concatenate([u, w]))
    node_cell = np.floor((pos[nodes] - origin) / cell).astype(np.int64)
    for offset in ((i, j) for i in (-1, 0, 1) for j in (-1, 0, 1)):
        key = _cell_key(node_cell + offset)
        lo, hi = np.searchsorted(sorted_cell, key, "left"), np.searchsorted(sorted_cell, key, "right")
        count = hi - lo
        n = np.repeat(nodes, count)
        e = order[np.repeat(lo, count) + np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)]
        rel = pos[n] - pos[u[e]]
        s = (rel * d[e]).sum(axis=1) / length2[e]
        dist2 = (rel[:, 0] * d[e, 1] - rel[:, 1] * d[e, 0]) ** 2 / length2[e]
        hit = (n != u[e]) & (n != w[e]) & (s > 1e-6) & (s < 1.0 - 1e-6) & (dist2 <= 1e-18 * length2[e])
        if hit.any():
            i = int(np.flatnonzero(hit)[0])
            raise RebuildError(f"T-junction: node {n[i]} lies inside boundary edge ({u[e[i]]}, {w[e[i]]})")


def _cell_key(cell: np.ndarray) -> np.ndarray:
    return (cell[:, 0] << 31) | cell[:, 1]


def check_crack_edges(model: Model, u: np.ndarray, w: np.ndarray) -> None:
    """Crack edges are boundary half-edges (u -> w) of the mesh, listed once, paired 1:1 with
    partners of the same crack that have the same rest positions and arc lengths, reversed."""
    ce, pos = model.crack_edges, model.node_rest_position
    k = ce.count
    shapes = {"nodes": (k, 2), "partner": (k,), "crack": (k,), "arc": (k, 2)}
    for name, shape in shapes.items():
        if getattr(ce, name).shape != shape:
            raise RebuildError(f"crack_edges.{name} has shape {getattr(ce, name).shape}, expected {shape}")
    if k == 0:
        return
    nodes, partner = ce.nodes.astype(np.int64), ce.partner.astype(np.int64)
    if partner.min() < 0 or partner.max() >= k:
        raise RebuildError(f"crack_edges.partner out of range [0, {k})")
    bad = np.flatnonzero((partner[partner] != np.arange(k)) | (partner == np.arange(k)))
    if bad.size:
        raise RebuildError(f"crack_edges: edge {bad[0]} and its partner {partner[bad[0]]} are not a 1:1 pair")
    key = (nodes[:, 0] << 32) | nodes[:, 1]
    if np.unique(key).size != k:
        raise RebuildError("crack_edges: an edge is listed twice")
    bad = np.flatnonzero(~np.isin(key, (u << 32) | w))
    if bad.size:
        raise RebuildError(f"crack_edges: edge {bad[0]} {nodes[bad[0]].tolist()} is not a boundary edge of a triangle")
    scale = float(np.ptp(pos, axis=0).max())
    checks = (
        ("rest positions", pos[nodes] - pos[nodes[partner][:, ::-1]], 1e-12 * scale),
        ("arc lengths", ce.arc - ce.arc[partner][:, ::-1], 1e-12 * scale),
        ("crack ids", ce.crack - ce.crack[partner], 0),
    )
    for what, diff, tol in checks:
        bad = np.flatnonzero(np.abs(diff.reshape(k, -1)).max(axis=1) > tol)
        if bad.size:
            raise RebuildError(f"crack_edges: edge {bad[0]} and its partner {partner[bad[0]]} differ in {what}")
