"""Where the parts of a polygon sheet may lie, checked before Triangle meshes it.

Triangle meshes whatever it is given: a hole outside the outline leaves vertices in no triangle,
a hole larger than the sheet removes it all, and a hole crossing the outline can make it allocate
without bound. So before meshing:

- every hole lies strictly inside the outline: no vertex outside or on it, no edge crossing or
  touching it;
- holes neither cross, touch nor contain one another (overlapping discs would leave material
  where both were meant to be cut);
- every slit lies inside the outline and outside every hole; its ends may lie on the outline or
  on a hole's edge (a cut that opens the boundary there).

Distances below ``TOLERANCE`` times the outline's extent count as touching.
"""

from __future__ import annotations

import numpy as np

from ..errors import MeshError
from ..geometry import orientation

__all__ = ["check_layout", "TOLERANCE"]

TOLERANCE = 1e-9
"""Relative to the outline's extent: closer than this is on a line."""

_CHUNK = 1024  # rows of the pairwise tests at a time, so large polygons need little memory


def check_layout(outline: np.ndarray, holes: list, slits: list) -> None:
    """Raise :class:`MeshError` naming the first hole or slit that breaks the rules of the module
    docstring. outline, holes: (K, 2) polygons; slits: (2, 2) segments."""
    tol = TOLERANCE * float(np.ptp(outline, axis=0).max())
    for k, hole in enumerate(holes):
        name = f"holes[{k}]"
        if not (_strictly_inside(hole, outline, tol).all() and not _edges_meet(hole, outline)):
            raise MeshError(f"{name} is not inside the outline (a hole must lie within the sheet without "
                            "touching its edge)", name)
    for j, later in enumerate(holes):
        for i, earlier in enumerate(holes[:j]):
            if (_edges_meet(later, earlier) or _strictly_inside(later[:1], earlier, -tol).any()
                    or _strictly_inside(earlier[:1], later, -tol).any()):
                raise MeshError(f"holes[{j}] overlaps holes[{i}]; holes must lie apart (merge them into one "
                                "polygon)", f"holes[{j}]")
    for k, slit in enumerate(slits):
        _check_slit(slit, k, outline, holes, tol)


def _check_slit(slit: np.ndarray, k: int, outline: np.ndarray, holes: list, tol: float) -> None:
    name = f"slits[{k}]"
    points = np.vstack([slit, slit.mean(axis=0, keepdims=True)])
    ends_in = _strictly_inside(slit, outline, -tol).all()
    if not (ends_in and _strictly_inside(points[2:], outline, tol).all() and not _crosses(slit, outline)):
        raise MeshError(f"{name} {slit.tolist()} is not inside the outline (its ends may lie on it)", name)
    for i, hole in enumerate(holes):
        if _strictly_inside(points, hole, tol).any() or _crosses(slit, hole):
            raise MeshError(f"{name} {slit.tolist()} runs into holes[{i}] (its ends may lie on the hole's edge)",
                            name)


def _edges(poly: np.ndarray):
    return poly, np.roll(poly, -1, axis=0)


def _pairwise_meet(a0, a1, b0, b1, proper: bool) -> bool:
    """Whether a segment a0[i]-a1[i] meets a segment b0[j]-b1[j]: crosses it (proper) or, when not
    ``proper``, also touches it."""
    for s in range(0, len(a0), _CHUNK):
        p, q = a0[s:s + _CHUNK, None], a1[s:s + _CHUNK, None]
        d1 = orientation(p, q, b0[None]) * orientation(p, q, b1[None])
        d2 = orientation(b0[None], b1[None], p) * orientation(b0[None], b1[None], q)
        if proper:
            hit = (d1 < 0) & (d2 < 0)
        else:
            hit = (d1 <= 0) & (d2 <= 0) & _boxes_overlap(p, q, b0[None], b1[None])
        if hit.any():
            return True
    return False


def _boxes_overlap(p, q, r, s) -> np.ndarray:
    """Bounding boxes of segments pq and rs overlap (the collinear case of the orientation test)."""
    lo1, hi1 = np.minimum(p, q), np.maximum(p, q)
    lo2, hi2 = np.minimum(r, s), np.maximum(r, s)
    return ((lo1 <= hi2) & (lo2 <= hi1)).all(axis=-1)


def _edges_meet(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether an edge of polygon a crosses or touches an edge of polygon b."""
    return _pairwise_meet(*_edges(a), *_edges(b), proper=False)


def _crosses(segment: np.ndarray, poly: np.ndarray) -> bool:
    """Whether ``segment`` properly crosses an edge of ``poly`` (a touch at an end does not count)."""
    return _pairwise_meet(segment[:1], segment[1:], *_edges(poly), proper=True)


def _strictly_inside(points: np.ndarray, poly: np.ndarray, margin: float) -> np.ndarray:
    """(P,) whether each point lies inside ``poly`` (even-odd rule) at more than ``margin`` from
    its edges; a negative margin also admits points up to -margin outside (on the edge)."""
    a, b = _edges(poly)
    out = np.empty(len(points), dtype=bool)
    for s in range(0, len(points), _CHUNK):
        p = points[s:s + _CHUNK, None]
        straddles = (a[None, :, 1] > p[..., 1]) != (b[None, :, 1] > p[..., 1])
        with np.errstate(divide="ignore", invalid="ignore"):
            x_cross = a[None, :, 0] + (p[..., 1] - a[None, :, 1]) * (b[None, :, 0] - a[None, :, 0]) / (
                b[None, :, 1] - a[None, :, 1])
        inside = (np.count_nonzero(straddles & (p[..., 0] < x_cross), axis=1) % 2) == 1
        distance = _distance_to_edges(p[:, 0], a, b)
        out[s:s + _CHUNK] = (inside & (distance > margin)) | ((margin < 0) & (distance <= -margin))
    return out


def _distance_to_edges(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(P,) distance from each point to the nearest of the segments a[j]-b[j]."""
    d = b - a
    length2 = np.maximum((d * d).sum(axis=1), np.finfo(float).tiny)
    t = np.clip(((points[:, None] - a[None]) * d[None]).sum(axis=2) / length2, 0.0, 1.0)
    nearest = a[None] + t[..., None] * d[None]
    return np.sqrt(((points[:, None] - nearest) ** 2).sum(axis=2)).min(axis=1)
