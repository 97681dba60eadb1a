"""Edge tractions: uniform force per length on parts of the outline, and their consistent nodal
loads on any mesh of that outline (docs/method.md section 21).

A traction is a list of segments in rest coordinates, each with its traction vector [N/m]. Its
nodal loads on a mesh are the integrals of the traction against the linear shape functions along
the mesh's boundary edges that lie on a segment, so a coarse mesh and a mesh refined from it carry
the same load: a traction that jumps at a point is represented exactly by both, however the point
falls between their nodes.
"""

from __future__ import annotations

import numpy as np

from ..mesh.topology import boundary_half_edges

__all__ = ["traction_loads", "clip_to_region"]


def traction_loads(node_position: np.ndarray, tri_nodes: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """(N, 2) consistent nodal loads [N] of ``segments`` (S, 6): rows (x0, y0, x1, y1, tx, ty), a
    segment and its traction [N/m], on the mesh's boundary edges collinear with and overlapping it."""
    load = np.zeros((node_position.shape[0], 2))
    if len(segments) == 0:
        return load
    u, w = boundary_half_edges(tri_nodes)
    p, q = node_position[u], node_position[w]
    extent = float(np.ptp(node_position, axis=0).max()) or 1.0
    for x0, y0, x1, y1, tx, ty in np.asarray(segments, dtype=np.float64):
        c, d = np.array([x0, y0]), np.array([x1, y1])
        length = float(np.linalg.norm(d - c))
        if length == 0.0:
            continue
        e = (d - c) / length
        off_p = np.abs((p - c) @ [-e[1], e[0]])
        off_q = np.abs((q - c) @ [-e[1], e[0]])
        on = (off_p < 1e-9 * extent) & (off_q < 1e-9 * extent)
        sp, sq = ((p[on] - c) @ e) / length, ((q[on] - c) @ e) / length  # positions along the segment
        lo, hi = np.maximum(np.minimum(sp, sq), 0.0), np.minimum(np.maximum(sp, sq), 1.0)
        keep = hi > lo
        if not keep.any():
            continue
        sp, sq, lo, hi = sp[keep], sq[keep], lo[keep], hi[keep]
        # The overlap in the edge's own parameter s (0 at u, 1 at w), and the integrals of
        # (1 - s) and s over it, times the edge's length.
        a, b = (lo - sp) / (sq - sp), (hi - sp) / (sq - sp)
        a, b = np.minimum(a, b), np.maximum(a, b)
        edge_length = np.abs(sq - sp) * length
        to_w = 0.5 * (b * b - a * a) * edge_length
        to_u = (b - a) * edge_length - to_w
        nodes_u, nodes_w = u[on][keep], w[on][keep]
        for k, t in ((0, tx), (1, ty)):
            np.add.at(load[:, k], nodes_u, to_u * t)
            np.add.at(load[:, k], nodes_w, to_w * t)
    return load


def clip_to_region(p: np.ndarray, q: np.ndarray, keep: np.ndarray, box=None, circle=None):
    """(lo, hi): the part s in [lo, hi] of each segment p + s (q - p) inside ``box`` (x0, y0, x1,
    y1) and ``circle`` (cx, cy, r), for the segments ``keep`` (else empty: lo = 1, hi = 0)."""
    lo, hi = np.where(keep, 0.0, 1.0), np.where(keep, 1.0, 0.0)
    d = q - p
    if box is not None:
        x0, y0, x1, y1 = box
        tol = 1e-9 * max(1.0, abs(x1 - x0), abs(y1 - y0))
        for k, (a, b) in enumerate(((x0, x1), (y0, y1))):
            with np.errstate(divide="ignore", invalid="ignore"):
                s0, s1 = (a - p[:, k]) / d[:, k], (b - p[:, k]) / d[:, k]
            parallel = np.abs(d[:, k]) <= tol
            inside = (p[:, k] >= a - tol) & (p[:, k] <= b + tol)  # an edge along the box's side is in it
            lo = np.where(parallel, np.where(inside, lo, 1.0), np.maximum(lo, np.minimum(s0, s1)))
            hi = np.where(parallel, np.where(inside, hi, 0.0), np.minimum(hi, np.maximum(s0, s1)))
    if circle is not None:
        cx, cy, r = circle
        f = p - [cx, cy]
        A, B, C = np.sum(d * d, axis=1), 2.0 * np.sum(f * d, axis=1), np.sum(f * f, axis=1) - r * r * (1 + 1e-9)
        disc = B * B - 4 * A * C
        root = np.sqrt(np.maximum(disc, 0.0))
        with np.errstate(divide="ignore", invalid="ignore"):
            s0, s1 = (-B - root) / (2 * A), (-B + root) / (2 * A)
        lo = np.where(disc >= 0, np.maximum(lo, s0), 1.0)
        hi = np.where(disc >= 0, np.minimum(hi, s1), 0.0)
    return lo, hi
