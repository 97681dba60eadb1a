"""Sheet meshes: the paper's grids, equilateral lattices and quality meshes of any outline.

Every generator returns a new, validated :class:`~warp_paper.mesh.core.Mesh` (docs/method.md
section 2); nothing here mutates one. The size estimates (``*_node_count``) let a caller refuse a
mesh before it is made.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from ..errors import MeshError
from ..geometry import directed_edges, orient_ccw, orientation, signed_areas
from .core import MAX_COORDINATE, Mesh

__all__ = [
    "grid_mesh",
    "equilateral_mesh",
    "polygon_mesh",
    "cut_along_edges",
    "grid_node_count",
    "equilateral_node_count",
    "polygon_node_count",
    "polygon_area",
    "check_span",
    "as_polygon",
    "as_slit",
]


def grid_mesh(width: float, height: float, nx: int, ny: int, diagonal: str = "one") -> Mesh:
    """The paper's structured grid: nx x ny nodes on a width x height rectangle at the origin.

    diagonal="one": every square split by the same diagonal (the paper's mesh: 8 x 8 nodes give
    98 triangles); "alternating": the diagonal flips from square to square (a less anisotropic
    truss).
    """
    if nx < 2 or ny < 2:
        raise MeshError(f"grid needs at least 2 x 2 nodes, got {nx} x {ny}")
    if not (width > 0 and height > 0):
        raise MeshError(f"grid width and height must be positive, got {width} x {height}")
    check_span(width, height)
    if diagonal not in ("one", "alternating"):
        raise MeshError(f"diagonal must be 'one' or 'alternating', got {diagonal!r}")
    x, y = np.meshgrid(np.linspace(0, width, nx), np.linspace(0, height, ny))
    pos = np.stack([x.ravel(), y.ravel()], axis=1)
    i, j = np.meshgrid(np.arange(nx - 1), np.arange(ny - 1))
    i, j = i.ravel(), j.ravel()
    n00 = j * nx + i
    n10, n01, n11 = n00 + 1, n00 + nx, n00 + nx + 1
    flip = ((i + j) % 2 == 1) if diagonal == "alternating" else np.zeros_like(i, dtype=bool)
    # Unflipped squares split along (n00, n11); flipped ones along (n10, n01).
    t1 = np.where(flip[:, None], np.stack([n00, n10, n01], 1), np.stack([n00, n10, n11], 1))
    t2 = np.where(flip[:, None], np.stack([n10, n11, n01], 1), np.stack([n00, n11, n01], 1))
    tri = np.stack([t1, t2], axis=1).reshape(-1, 3)
    return Mesh(pos, tri)


def equilateral_mesh(width: float, height: float, edge_length: float, slits: Sequence = ()) -> Mesh:
    """A triangular lattice (near-equilateral triangles) filling a width x height rectangle.

    Odd rows are offset by half a spacing and closed by nodes on the side edges, so the outline is
    exactly the rectangle. slits: (2, 2) segments cut into the sheet; their ends snap to the
    nearest nodes and the segment between must follow a lattice line (0, 60 or 120 degrees).
    """
    if not (width > 0 and height > 0 and edge_length > 0):
        raise MeshError(f"equilateral mesh needs positive sizes, got {width} x {height}, h={edge_length}")
    check_span(width, height)
    _check_edge_length(edge_length, max(width, height))
    for k, s in enumerate(slits):
        _slit_in_rectangle(as_slit(s, k), width, height, k)
    nx = max(1, int(round(width / edge_length)))
    ny = max(1, int(round(height / (edge_length * np.sqrt(3) / 2))))
    rows = []
    for r in range(ny + 1):
        if r % 2 == 0:
            xs = np.linspace(0, width, nx + 1)
        else:
            xs = np.concatenate([[0.0], (np.arange(nx) + 0.5) * width / nx, [width]])
        rows.append(xs)
    pos, start = [], []
    for r, xs in enumerate(rows):
        start.append(len(pos))
        pos.extend((x, r * height / ny) for x in xs)
    tris = []
    for r in range(ny):
        tris.extend(_zip_rows(rows[r], rows[r + 1], start[r], start[r + 1]))
    pos, tri = np.array(pos), np.array(tris)
    if len(slits):
        pos, tri = _cut_lattice_slits(pos, tri, slits, edge_length)
    return Mesh(pos, tri)


def _cut_lattice_slits(pos, tri, slits, h):
    segments = []
    for k, s in enumerate(slits):
        s = as_slit(s, k)
        ends = pos[[np.argmin(np.linalg.norm(pos - p, axis=1)) for p in s]]
        cut = _edges_on_segments(pos, tri, [ends], h)
        covered = np.linalg.norm(pos[cut[:, 0]] - pos[cut[:, 1]], axis=1).sum() if len(cut) else 0.0
        if len(cut) == 0 or abs(covered - np.linalg.norm(ends[1] - ends[0])) > 1e-6 * h:
            raise MeshError(f"slits[{k}] {s.tolist()} does not follow a line of the equilateral lattice "
                            "(0, 60 or 120 degrees); use mesh kind 'polygon' for other angles")
        segments.append(cut)
    return cut_along_edges(pos, tri, np.concatenate(segments))


def check_span(width: float, height: float) -> None:
    for name, value in (("width", width), ("height", height)):
        if value > MAX_COORDINATE:
            raise MeshError(f"{name} {value:g} m is beyond the {MAX_COORDINATE:g} m a sheet may span", name)


def _check_edge_length(edge_length: float, extent: float) -> None:
    """An edge length longer than the sheet meshes nothing sensible (and its square can overflow)."""
    if edge_length > extent:
        raise MeshError(f"edge_length {edge_length:g} m is longer than the sheet ({extent:g} m across)", "edge_length")


def _slit_in_rectangle(slit: np.ndarray, width: float, height: float, k: int) -> None:
    tol = 1e-9 * max(width, height)
    if ((slit < -tol).any() or (slit[:, 0] > width + tol).any() or (slit[:, 1] > height + tol).any()):
        raise MeshError(f"slits[{k}] {slit.tolist()} is not inside the sheet [0, {width:g}] x [0, {height:g}]",
                        f"slits[{k}]")


def grid_node_count(nx: int, ny: int) -> int:
    """Nodes of :func:`grid_mesh` (exact)."""
    return int(nx) * int(ny)


def equilateral_node_count(width: float, height: float, edge_length: float) -> int:
    """Nodes of :func:`equilateral_mesh` before its slits are cut (exact): ny + 1 rows of nx + 1
    nodes, the odd ones with one more."""
    nx = max(1, round(width / edge_length))
    ny = max(1, round(height / (edge_length * np.sqrt(3) / 2)))
    return int((nx + 1) * (ny + 1) + (ny + 1) // 2)


def polygon_node_count(outline, edge_length: float, slit_length: float = 0.0) -> float:
    """An upper estimate of the nodes of :func:`polygon_mesh` on ``outline`` (holes only lower it):
    one node per equilateral triangle of the area bound (:data:`AREA_EDGE_SCALE`; Triangle's quality
    mesh has fewer inside), one per edge length of outline, and two per edge length of slit."""
    poly = np.asarray(outline, dtype=np.float64)
    area = abs(polygon_area(poly))
    perimeter = float(np.linalg.norm(np.roll(poly, -1, axis=0) - poly, axis=1).sum())
    h = float(edge_length)
    with np.errstate(over="ignore", divide="ignore"):  # an absurd h estimates inf, which is refused
        return float(np.float64(area) / np.square(np.float64(h) * AREA_EDGE_SCALE) / (np.sqrt(3) / 4) + perimeter / h
                     + 2.0 * slit_length / h)


def polygon_area(poly: np.ndarray) -> float:
    """Signed area of a closed polygon (positive when counter-clockwise) [m^2]."""
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def _zip_rows(lower: np.ndarray, upper: np.ndarray, lo0: int, up0: int):
    """Triangulate the strip between two sorted rows of nodes sharing both end x-coordinates.

    The row whose next edge has the nearer midpoint advances: a rule that reads the same from
    either end, so a lattice of mirror-symmetric rows is triangulated mirror-symmetrically (where
    both rows end at the same x, comparing the next nodes would tie and favour one row)."""
    i = j = 0
    out = []
    while i < len(lower) - 1 or j < len(upper) - 1:
        advance_lower = j == len(upper) - 1 or (i < len(lower) - 1
                                                 and lower[i] + lower[i + 1] <= upper[j] + upper[j + 1])
        if advance_lower:
            out.append((lo0 + i, lo0 + i + 1, up0 + j))
            i += 1
        else:
            out.append((lo0 + i, up0 + j + 1, up0 + j))
            j += 1
    return out


AREA_EDGE_SCALE = 1.2
"""polygon_mesh bounds each triangle's area by an equilateral triangle of side this times the
edge length: Triangle refines until every triangle is under the bound, which leaves most of them
well under it, so a bound of side h itself gives a mean edge well short of h. With this factor the
mean edge is h (tests/mesh/test_mesh_edge_length.py)."""


def polygon_mesh(outline: Sequence, edge_length: float, holes: Sequence = (), slits: Sequence = (),
                 min_angle: float = 28.0) -> Mesh:
    """A quality mesh (Shewchuk's Triangle) of a polygon with holes and pre-cut slits.

    outline: (K, 2) polygon vertices, either orientation, not self-intersecting.
    holes: polygons cut out of the sheet. slits: (2, 2) segments along which the sheet is cut
    (nodes along a slit are duplicated; a slit ending on the outline opens the boundary there).
    edge_length: target edge length [m], the mean edge of the mesh (see :data:`AREA_EDGE_SCALE`);
    triangles have no angle below ``min_angle`` degrees. Triangle reads its area switch up to an
    exponent's ``e``, so the bound is written in positional notation.
    """
    import triangle as tr

    outline = as_polygon(outline, "outline")
    if not edge_length > 0:
        raise MeshError(f"edge_length must be positive, got {edge_length}", "edge_length")
    _check_edge_length(edge_length, float(np.ptp(outline, axis=0).max()))
    holes = [as_polygon(h, f"holes[{k}]") for k, h in enumerate(holes)]
    slits = [as_slit(s, k) for k, s in enumerate(slits)]
    from .layout import check_layout

    check_layout(outline, holes, slits)
    verts, segs = [], []
    for poly in [outline] + holes:
        poly = _resample(poly, edge_length)
        base = len(verts)
        verts.extend(poly.tolist())
        segs.extend((base + k, base + (k + 1) % len(poly)) for k in range(len(poly)))
    slit_segs = []
    for s in slits:
        pts = _resample(s, edge_length, closed=False)
        base = len(verts)
        verts.extend(pts.tolist())
        segs.extend((base + i, base + i + 1) for i in range(len(pts) - 1))
        slit_segs.append(pts)
    verts, segs = _merge_duplicate_vertices(np.array(verts), np.array(segs), 1e-9 * edge_length)
    data = {"vertices": verts, "segments": segs}
    hole_points = [_interior_point(h) for h in holes]
    if hole_points:
        data["holes"] = np.array(hole_points)
    area = np.sqrt(3) / 4 * (AREA_EDGE_SCALE * edge_length) ** 2
    out = tr.triangulate(data, f"pq{min_angle:g}a{np.format_float_positional(area, trim='-')}")
    pos, tri = out["vertices"], out["triangles"]
    tri = orient_ccw(pos, tri)
    if slit_segs:
        cut = _edges_on_segments(pos, tri, slit_segs, edge_length)
        pos, tri = cut_along_edges(pos, tri, cut)
    return Mesh(pos, tri)


def _merge_duplicate_vertices(verts: np.ndarray, segs: np.ndarray, tol: float):
    """Merge coincident PSLG vertices (a slit ending on the outline), which Triangle cannot take."""
    key = np.round(verts / tol).astype(np.int64)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    segs = inverse.reshape(-1)[segs]
    segs = segs[segs[:, 0] != segs[:, 1]]
    return np.ascontiguousarray(verts[first]), np.ascontiguousarray(segs, dtype=np.int32)


def _points(value, name: str) -> np.ndarray:
    """``value`` as a float64 array of numbers (not strings or booleans), or MeshError naming ``name``."""
    try:
        items = np.asarray(value, dtype=object).reshape(-1)
    except ValueError:  # ragged nesting
        items = None
    if items is None or any(isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.number))
                            for v in items):
        raise MeshError(f"{name} must be a list of points [x, y] given as numbers, got {_short(value)}", name)
    try:
        return np.asarray(value, dtype=np.float64)
    except OverflowError:  # an integer too large for a float
        raise MeshError(f"{name} has a coordinate beyond the +-{MAX_COORDINATE:g} m a sheet may span", name) from None


def _short(value, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def as_polygon(poly, name: str) -> np.ndarray:
    poly = _points(poly, name)
    if poly.ndim != 2 or poly.shape[1] != 2 or len(poly) < 3:
        raise MeshError(f"{name} must be a list of at least 3 points [x, y], got shape {poly.shape}", name)
    if not np.isfinite(poly).all():
        raise MeshError(f"{name} has a non-finite coordinate", name)
    if np.abs(poly).max() > MAX_COORDINATE:
        raise MeshError(f"{name} has a coordinate of {np.abs(poly).max():.3g} m, beyond the "
                        f"+-{MAX_COORDINATE:g} m a sheet may span", name)
    if _self_intersects(poly):
        raise MeshError(f"{name} intersects itself", name)
    if abs(polygon_area(poly)) <= 1e-14 * np.ptp(poly, axis=0).max() ** 2:
        raise MeshError(f"{name} encloses no area", name)
    return poly


def as_slit(slit, k: int) -> np.ndarray:
    """slits[k] as a (2, 2) float64 segment, or MeshError."""
    name = f"slits[{k}]"
    s = _points(slit, name)
    if s.shape != (2, 2) or not np.isfinite(s).all():
        raise MeshError(f"{name} must be two finite points [[x0, y0], [x1, y1]], got {s.tolist()}", name)
    if np.abs(s).max() > MAX_COORDINATE:
        raise MeshError(f"{name} has a coordinate beyond the +-{MAX_COORDINATE:g} m a sheet may span", name)
    if np.allclose(s[0], s[1], rtol=0.0, atol=0.0):
        raise MeshError(f"{name} has zero length", name)
    return s


def _self_intersects(poly: np.ndarray) -> bool:
    """True when two non-adjacent edges of the closed polygon intersect (O(K^2), outlines are small)."""
    k = len(poly)
    a, b = poly, np.roll(poly, -1, axis=0)

    for i in range(k):
        j = np.arange(i + 2, k)
        if i == 0:
            j = j[j != k - 1]
        if j.size == 0:
            continue
        d1 = orientation(a[i], b[i], a[j]) * orientation(a[i], b[i], b[j])
        d2 = orientation(a[j], b[j], a[i]) * orientation(a[j], b[j], b[i])
        if np.any((d1 <= 0) & (d2 <= 0)):
            return True
    return False


def _resample(poly: np.ndarray, h: float, closed: bool = True) -> np.ndarray:
    """Insert points so that no polygon (or polyline) edge is longer than h."""
    out = []
    ends = np.roll(poly, -1, axis=0) if closed else poly[1:]
    for p, q in zip(poly[: len(ends)], ends):
        n = max(1, int(np.ceil(np.linalg.norm(q - p) / h - 1e-9)))
        out.extend(p + (q - p) * (k / n) for k in range(n))
    if not closed:
        out.append(poly[-1])
    return np.array(out)


def _interior_point(poly: np.ndarray) -> np.ndarray:
    """A point strictly inside a simple polygon (for Triangle's hole markers)."""
    import triangle as tr

    seg = np.array([(k, (k + 1) % len(poly)) for k in range(len(poly))])
    t = tr.triangulate({"vertices": poly, "segments": seg}, "p")
    tri = t["triangles"]
    v = t["vertices"]
    area = np.abs(signed_areas(v, tri))
    return v[tri[np.argmax(area)]].mean(axis=0)


def _edges_on_segments(pos, tri, segments, h) -> np.ndarray:
    """Mesh edges lying on the given polylines, as (K, 2) node pairs."""
    a, b = directed_edges(tri)
    mid = 0.5 * (pos[a] + pos[b])
    on = np.zeros(a.size, dtype=bool)
    for pts in segments:
        for p, q in zip(pts[:-1], pts[1:]):
            d = q - p
            L2 = d @ d
            s = ((mid - p) @ d) / L2
            dist = np.abs((mid - p) @ np.array([-d[1], d[0]])) / np.sqrt(L2)
            on |= (s > 0) & (s < 1) & (dist < 1e-9 * max(h, np.sqrt(L2)))
    e = np.stack([a[on], b[on]], 1)
    return np.unique(np.sort(e, axis=1), axis=0)


def cut_along_edges(pos: np.ndarray, tri: np.ndarray, cut_edges: np.ndarray):
    """Open the mesh along the given interior edges: each node gets one copy per fan of triangles
    that stay connected around it through uncut edges (docs/method.md section 7's general rule).

    Returns new (positions, triangles); copies are appended after the existing nodes.
    """
    m = tri.shape[0]
    cut = set(map(tuple, np.sort(np.asarray(cut_edges, dtype=np.int64), axis=1).tolist()))
    edge_tris: dict = {}
    for t in range(m):
        for k in range(3):
            e = tuple(sorted((int(tri[t, k]), int(tri[t, (k + 1) % 3]))))
            edge_tris.setdefault(e, []).append(t)
    node_tris: dict = {}
    for t in range(m):
        for v in tri[t]:
            node_tris.setdefault(int(v), []).append(t)
    # Fans are found on the uncut topology first, then applied, so no lookup sees a renamed node.
    splits = [(v, fan) for v in sorted({v for e in cut for v in e})
              for fan in _fans_around(v, node_tris[v], tri, edge_tris, cut)[1:]]
    new_pos = list(pos)
    tri = tri.copy()
    for v, fan in splits:
        copy = len(new_pos)
        new_pos.append(pos[v])
        for t in fan:
            tri[t][tri[t] == v] = copy
    return np.array(new_pos), tri


def _fans_around(v, tris, tri, edge_tris, cut):
    """Group the triangles around v into fans connected through uncut edges incident to v."""
    remaining = set(tris)
    fans = []
    while remaining:
        stack = [remaining.pop()]
        fan = []
        while stack:
            t = stack.pop()
            fan.append(t)
            for w in tri[t]:
                w = int(w)
                if w == v:
                    continue
                e = tuple(sorted((v, w)))
                if e in cut:
                    continue
                for u in edge_tris[e]:
                    if u in remaining:
                        remaining.remove(u)
                        stack.append(u)
        fans.append(sorted(fan))
    return fans
