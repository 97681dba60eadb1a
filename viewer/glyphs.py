"""Overlay glyphs as plain arrays: unit templates and per-instance rows for instanced drawing.

A template is (T * 3, 2) float32 triangle vertices, x along the glyph's axis and y across it. An
instance row is (center x, y [m], unit axis x, y, length, width, r, g, b, a): the renderer maps
template x to ``length`` and y to ``width`` along and across the axis, in world metres or pixels.
"""

from __future__ import annotations

import numpy as np

from warp_paper.viewer.snapshot import SceneSnapshot, sym2_max_eig

__all__ = ["DOUBLE_ARROW", "ARROW", "SQUARE", "DIAMOND", "INSTANCE_FLOATS", "VERTEX_FLOATS", "separation_glyphs",
           "fixed_node_markers", "load_arrows", "crack_tip_markers", "drag_markers", "world_vertices"]

INSTANCE_FLOATS = 10
VERTEX_FLOATS = 6  # a world_vertices row: x, y [m], r, g, b, a


def _triangles(*tris) -> np.ndarray:
    return np.asarray(tris, dtype=np.float32).reshape(-1, 2)


# Shaft of width 1, heads 3 wide; x in [-1, 1] (double) or [0, 1] (single).
DOUBLE_ARROW = _triangles(
    [(-0.7, -0.5), (0.7, -0.5), (0.7, 0.5)], [(-0.7, -0.5), (0.7, 0.5), (-0.7, 0.5)],
    [(0.7, -1.5), (1.0, 0.0), (0.7, 1.5)], [(-0.7, 1.5), (-1.0, 0.0), (-0.7, -1.5)])
ARROW = _triangles(
    [(0.0, -0.5), (0.7, -0.5), (0.7, 0.5)], [(0.0, -0.5), (0.7, 0.5), (0.0, 0.5)],
    [(0.7, -1.5), (1.0, 0.0), (0.7, 1.5)])
SQUARE = _triangles([(-1, -1), (1, -1), (1, 1)], [(-1, -1), (1, 1), (-1, 1)])
DIAMOND = _triangles([(1, 0), (0, 1), (-1, 0)], [(-1, 0), (0, -1), (1, 0)])

LOW_COLOR = np.array([0.15, 0.40, 0.90, 0.9])    # separation well below the toughness
HIGH_COLOR = np.array([0.90, 0.10, 0.05, 0.95])  # at or above it: the node fractures
FIXED_COLOR = (0.15, 0.15, 0.18, 1.0)
LOAD_COLOR = (0.05, 0.60, 0.20, 1.0)
TIP_COLOR = (0.95, 0.10, 0.45, 1.0)
DRAG_COLOR = (1.0, 0.55, 0.0, 1.0)


def _rows(center, axis, length, width, color) -> np.ndarray:
    k = len(center)
    out = np.empty((k, INSTANCE_FLOATS), dtype=np.float32)
    out[:, 0:2] = center
    out[:, 2:4] = axis
    out[:, 4] = length
    out[:, 5] = width
    out[:, 6:10] = color
    return out


def world_vertices(rows: np.ndarray, template: np.ndarray) -> np.ndarray:
    """(K * T, VERTEX_FLOATS) float32 triangle vertices of K world-unit instance rows placed as
    the instanced glyph shader places them (center + x length axis + y width across). Drawn as
    one plain vertex array: a software rasteriser runs its whole pipeline once per instance, so
    thousands of instances cost far more than the same triangles in one array."""
    k, n = len(rows), len(template)
    out = np.empty((k, n, VERTEX_FLOATS), np.float32)
    cx, cy, ax, ay, length, width = (rows[:, i:i + 1] for i in range(6))  # (K, 1) columns
    along = template[None, :, 0] * length  # (K, T): offsets along the axis and across it [m]
    across = template[None, :, 1] * width
    # In float32 (the GPU's precision) and in place: float64 temporaries of (K, T, 2) cost this
    # function 6x its time (11.6 against 1.9 ms for 8800 double arrows).
    np.multiply(along, ax, out=out[..., 0])
    out[..., 0] -= across * ay
    out[..., 0] += cx
    np.multiply(along, ay, out=out[..., 1])
    out[..., 1] += across * ax
    out[..., 1] += cy
    out[..., 2:6] = rows[:, None, 6:10]
    return out.reshape(-1, VERTEX_FLOATS)


def separation_glyphs(snap: SceneSnapshot) -> np.ndarray:
    """DOUBLE_ARROW instances (world units), one per node with a positive separation eigenvalue v:
    along the crack normal n (the paper's Fig. 6), ``snap.edge_length`` long at v = tau_i, growing
    with v up to twice that, coloured from blue (v = 0) to red (v >= tau_i)."""
    edge_length = snap.edge_length
    value, normal = sym2_max_eig(snap.node_separation)
    ratio = value / snap.node_toughness
    show = ratio > 1e-3
    ratio = np.minimum(ratio[show], 2.0)
    mix = np.minimum(ratio, 1.0)[:, None]
    color = (1.0 - mix) * LOW_COLOR + mix * HIGH_COLOR
    return _rows(snap.node_position[show], normal[show], 0.5 * edge_length * ratio, 0.08 * edge_length, color)


def fixed_node_markers(snap: SceneSnapshot, size_px: float = 3.5) -> np.ndarray:
    """SQUARE instances (pixels) on the fixed nodes."""
    pos = snap.node_position[snap.node_fixed]
    return _rows(pos, (1.0, 0.0), size_px, size_px, FIXED_COLOR)


def load_arrows(snap: SceneSnapshot, length_px: float = 28.0) -> np.ndarray:
    """ARROW instances (pixels) along the applied load of each loaded node."""
    force = np.linalg.norm(snap.node_load, axis=1)
    loaded = force > 0
    axis = snap.node_load[loaded] / force[loaded, None]
    return _rows(snap.node_position[loaded], axis, length_px, 3.0, LOAD_COLOR)


def crack_tip_markers(snap: SceneSnapshot, size_px: float = 6.0) -> np.ndarray:
    """DIAMOND instances (pixels) on the crack tips."""
    return _rows(snap.node_position[snap.crack_tips], (1.0, 0.0), size_px, size_px, TIP_COLOR)


def drag_markers(snap: SceneSnapshot, pixel_size: float) -> tuple[np.ndarray, np.ndarray]:
    """(ARROW, SQUARE) instances (pixels): the spring from the dragged node to the cursor target
    and a handle at the target; empty when nothing is dragged. pixel_size: metres per pixel."""
    empty = np.zeros((0, INSTANCE_FLOATS), np.float32)
    if snap.drag is None or snap.drag[0] >= snap.node_count:
        return empty, empty
    node, target = snap.drag
    start = snap.node_position[node]
    delta = np.asarray(target) - start
    length = float(np.linalg.norm(delta))
    handle = _rows([target], (1.0, 0.0), 4.0, 4.0, DRAG_COLOR)
    if length <= pixel_size:
        return empty, handle
    return _rows([start], delta / length, length / pixel_size, 2.5, DRAG_COLOR), handle
