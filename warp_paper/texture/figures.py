"""Figures of the torn-edge texture, rasterised with NumPy and written with Pillow (docs/method.md section 8).

- :func:`figure_noise`: one torn edge with perlin, white and turbulence n = 1, 3, 5 noise (the
  paper's Figs. 11-12), plus the default look (turbulence at the screen's octave count, fibres).
- :func:`figure_prescribed_cut`: one prescribed cut (not a simulated tear: :func:`straight_tear`)
  rendered from a coarse and a fine mesh side by side, with the roughness of both rendered torn
  edges measured (:func:`tear_roughness`): the texture does not depend on the mesh.

Each figure writes only its own files (:func:`noise_files`, :data:`PRESCRIBED_CUT_FILES`), each
through a temporary file and a rename, so a directory may hold several figures.

The rasteriser samples pixel centres with a top-left rule, so triangles that share an edge cover
each of its pixels exactly once, and interpolates texture coordinates affinely as a GPU does. It
composes paper coverage as :mod:`warp_paper.texture.atlas` prescribes: paper triangles, then inner strip
halves (c *= mask), then outer halves (c = min(1, c + mask)).
"""

from __future__ import annotations

from dataclasses import dataclass
from io import BytesIO
from pathlib import Path

import numpy as np

from ..files import atomic_write_bytes
from ..geometry import unique_edges
from ..mesh import cut_along_edges, grid_mesh
from ..mesh.topology import boundary_half_edges
from ..model import CrackEdges, Model
from .atlas import TornEdgeAtlas, TornEdgeStyle
from .crack_geometry import CrackPolylines, StripMesh, crack_polylines, crack_strips

__all__ = ["straight_tear", "Frame", "Rendering", "render_tear", "tear_roughness", "figure_noise", "noise_files",
           "figure_prescribed_cut", "PRESCRIBED_CUT_FILES"]

PAPER_RGB = np.array([246, 241, 228], dtype=np.float64)
BACKGROUND_RGB = np.array([38, 42, 50], dtype=np.float64)


def straight_tear(nodes: int, start, end, size=(1.0, 1.0), opening: float = 0.05,
                  warp: float = 0.0) -> tuple:
    """A paper-grid sheet (``nodes`` x ``nodes`` on ``size`` [m]) cut along the mesh edges on the
    segment start -> end, both sides recorded as paired :class:`CrackEdges` of crack 0.

    The segment must run along grid edges (a grid line, or the diagonal of a square sheet) and
    start on the outline; arc length is the distance from ``start``. Drawn positions: the sides
    move apart by ``opening`` [m] along the crack normal (tapering to nothing at an ``end`` inside
    the sheet, the crack tip), then the sheet bends by warp * sin(pi x / W) sin(pi y / H) [m] along
    the crack normal, a smooth field that curves the crack. Returns (Model, node_position).
    """
    width, height = size
    mesh = grid_mesh(width, height, nodes, nodes)
    start, end = np.asarray(start, dtype=np.float64), np.asarray(end, dtype=np.float64)
    if not _on_outline(start, size):
        raise ValueError(f"tear start {start.tolist()} must lie on the sheet's outline")
    length = np.linalg.norm(end - start)
    d = (end - start) / length
    normal = np.array([-d[1], d[0]])
    cut = _edges_on_segment(mesh.node_position, mesh.tri_nodes, start, end)
    pos, tri = cut_along_edges(mesh.node_position, mesh.tri_nodes, cut)
    model = Model(pos, tri, crack_edges=_crack_edges_on_segment(pos, tri, start, d, end))
    along = (pos - start) @ d
    taper = np.ones(pos.shape[0]) if _on_outline(end, size) else np.clip(1.0 - along / length, 0.0, 1.0)
    side = _node_side(pos, tri, start, normal)
    bend = warp * np.sin(np.pi * pos[:, 0] / width) * np.sin(np.pi * pos[:, 1] / height)
    drawn = pos + (0.5 * opening * side * taper + bend)[:, None] * normal
    return model, drawn


def _on_outline(p: np.ndarray, size) -> bool:
    return bool(np.isclose(p[0], 0) or np.isclose(p[0], size[0]) or np.isclose(p[1], 0) or np.isclose(p[1], size[1]))


def _edges_on_segment(pos, tri, start, end) -> np.ndarray:
    """(K, 2) undirected mesh edges lying on the segment start -> end."""
    e = unique_edges(tri)
    on = _on_segment(pos[e[:, 0]], start, end) & _on_segment(pos[e[:, 1]], start, end)
    if not on.any():
        raise ValueError(f"no mesh edge lies on the segment {start.tolist()} -> {end.tolist()}")
    return e[on]


def _on_segment(p, start, end, tol=1e-9) -> np.ndarray:
    d = end - start
    length = np.linalg.norm(d)
    along = (p - start) @ d / length
    across = np.abs((p - start) @ np.array([-d[1], d[0]])) / length
    return (across < tol * length) & (along > -tol * length) & (along < length * (1 + tol))


def _crack_edges_on_segment(pos, tri, start, d, end) -> CrackEdges:
    """Boundary edges on the segment, as CCW-ordered node pairs with partners and arc length."""
    u, w = boundary_half_edges(tri)
    on = _on_segment(pos[u], start, end) & _on_segment(pos[w], start, end)
    nodes = np.stack([u[on], w[on]], axis=1).astype(np.int32)
    arc = (pos[nodes] - start) @ d
    # Partners: the same two material points, reversed.
    key = {(round(x0, 12), round(x1, 12)): i for i, (x0, x1) in enumerate(arc.tolist())}
    partner = np.array([key[(round(x1, 12), round(x0, 12))] for x0, x1 in arc.tolist()], dtype=np.int32)
    return CrackEdges(nodes, partner, np.zeros(len(nodes), np.int32), arc)


def _node_side(pos, tri, start, normal) -> np.ndarray:
    """(N,) +1 / -1: the side of the cut line each node's triangles lie on."""
    centroid_w = (pos[tri].mean(axis=1) - start) @ normal
    acc = np.zeros(pos.shape[0])
    np.add.at(acc, tri.reshape(-1), np.repeat(centroid_w, 3))
    return np.where(acc >= 0, 1.0, -1.0)


@dataclass(frozen=True)
class Frame:
    """World -> pixel map: column = (x - x0) / pixel, row = (y1 - y) / pixel (pixel [m])."""

    x0: float
    y1: float
    pixel: float
    shape: tuple

    @classmethod
    def around(cls, points: np.ndarray, pixel: float, margin: float) -> "Frame":
        lo, hi = points.min(axis=0) - margin, points.max(axis=0) + margin
        cols, rows = (int(np.ceil(v)) for v in (hi - lo) / pixel)
        return cls(float(lo[0]), float(hi[1]), pixel, (rows, cols))

    def to_pixel(self, xy: np.ndarray) -> np.ndarray:
        return np.stack([(xy[..., 0] - self.x0) / self.pixel, (self.y1 - xy[..., 1]) / self.pixel], axis=-1)


@dataclass(frozen=True)
class Rendering:
    """coverage: (H, W) float64 paper coverage in [0, 1]. frame: its world -> pixel map.
    atlas, strips, polylines: what was drawn."""

    coverage: np.ndarray
    frame: Frame
    atlas: TornEdgeAtlas
    strips: StripMesh
    polylines: CrackPolylines

    def rgb(self) -> np.ndarray:
        """(H, W, 3) uint8 picture: paper on the background colour."""
        c = self.coverage[..., None]
        return np.round(BACKGROUND_RGB + c * (PAPER_RGB - BACKGROUND_RGB)).astype(np.uint8)


def render_tear(model: Model, node_position: np.ndarray, style: TornEdgeStyle, frame: Frame | None = None,
                backend=None) -> Rendering:
    """Rasterise the sheet with its torn-edge strips. frame: defaults to one pixel per texel over
    the sheet's bounding box plus a margin. backend: noise backend (default: OpenCL or NumPy)."""
    node_position = np.asarray(node_position, dtype=np.float64)
    if frame is None:
        frame = Frame.around(node_position, style.texel_world_size, 4 * style.half_width)
    atlas = TornEdgeAtlas(style, backend)
    atlas.update(model.crack_edges)
    strips = crack_strips(model.crack_edges, node_position, style.half_width)
    coverage = np.zeros(frame.shape)
    paper = frame.to_pixel(node_position)[model.tri_nodes]
    for tri in paper:
        hit, _ = _raster_triangle(tri, frame.shape)
        coverage[hit] = 1.0
    texcoord = atlas.texcoord(strips)
    corners = frame.to_pixel(strips.vertex_position)
    for i, t in enumerate(strips.tri_vertices):
        hit, bary = _raster_triangle(corners[t], frame.shape)
        if bary.size == 0:
            continue
        m = atlas.sample(bary @ texcoord[t])
        if i < strips.erase_tri_count:
            coverage[hit] *= m
        else:
            coverage[hit] = np.minimum(1.0, coverage[hit] + m)
    return Rendering(coverage, frame, atlas, strips, crack_polylines(model.crack_edges, node_position))


def _raster_triangle(v: np.ndarray, shape: tuple):
    """Pixel centres covered by the triangle v (3, 2) in pixel coordinates, with their barycentric
    weights: (index tuple, (n, 3)). A centre on an edge counts for one side only (top-left rule)."""
    rows, cols = shape
    area = _edge(v[0], v[1], v[2])
    if area == 0:
        return (np.zeros(0, int), np.zeros(0, int)), np.zeros((0, 3))
    order = np.array([0, 1, 2]) if area > 0 else np.array([0, 2, 1])
    v, area = v[order], abs(area)
    c0, c1 = max(int(np.floor(v[:, 0].min())), 0), min(int(np.ceil(v[:, 0].max())), cols)
    r0, r1 = max(int(np.floor(v[:, 1].min())), 0), min(int(np.ceil(v[:, 1].max())), rows)
    if c0 >= c1 or r0 >= r1:
        return (np.zeros(0, int), np.zeros(0, int)), np.zeros((0, 3))
    px, py = np.meshgrid(np.arange(c0, c1) + 0.5, np.arange(r0, r1) + 0.5)
    p = np.stack([px.ravel(), py.ravel()], axis=1)
    w = np.stack([_edge_canonical(v[(k + 1) % 3], v[(k + 2) % 3], p) for k in range(3)], axis=1)
    # An edge owns the centres on it when it runs "down" (or left along a row): exactly one of two
    # triangles sharing it sees it that way.
    d = np.array([v[(k + 2) % 3] - v[(k + 1) % 3] for k in range(3)])
    owns = (d[:, 1] > 0) | ((d[:, 1] == 0) & (d[:, 0] < 0))
    inside = ((w > 0) | ((w == 0) & owns)).all(axis=1)
    idx = np.flatnonzero(inside)
    bary = np.empty((idx.size, 3))
    bary[:, order] = w[idx] / area
    return (r0 + idx // (c1 - c0), c0 + idx % (c1 - c0)), bary


def _edge(a, b, p):
    """Twice the signed area of (a, b, p): positive when p lies left of a -> b."""
    return (b[0] - a[0]) * (p[..., 1] - a[1]) - (b[1] - a[1]) * (p[..., 0] - a[0])


def _edge_canonical(a, b, p):
    """_edge evaluated from the lexicographically smaller end, so that the two triangles sharing
    an edge get exactly opposite values (rounding would otherwise let a pixel slip between)."""
    return _edge(a, b, p) if tuple(a) <= tuple(b) else -_edge(b, a, p)


def tear_roughness(rendering: Rendering, low_frequency: float) -> dict:
    """Roughness of the rendered torn edges, measured on the picture.

    Along each crack side, every pixel of drawn length, the torn boundary's offset from the drawn
    edge is the paper coverage integrated across the strip minus its inner width (a straight
    boundary at offset beta gives beta). Samples near polyline ends or closer than two strip
    widths to another side are left out. Returns rms [m] (of beta over all samples), slope (of
    log power vs log wavenumber of beta, Welch spectrum, between ``low_frequency`` [1/m] and a
    wavelength of 8 pixels) and samples.
    """
    from scipy.signal import welch

    beta_runs = _boundary_offsets(rendering)
    if not beta_runs:
        raise ValueError("no crack side is long and open enough to measure")
    beta = np.concatenate(beta_runs)
    px = rendering.frame.pixel
    nperseg = min(256, min(len(b) for b in beta_runs))
    spectra = [welch(b, fs=1.0 / px, nperseg=nperseg, detrend="constant", window="hann") for b in beta_runs]
    k = spectra[0][0]
    power = np.mean([p for _, p in spectra], axis=0)
    band = (k >= low_frequency) & (k <= 1.0 / (8.0 * px))
    slope = np.polyfit(np.log(k[band]), np.log(power[band]), 1)[0]
    return {"rms": float(np.sqrt(np.mean(beta ** 2))), "slope": float(slope), "samples": int(beta.size)}


def _boundary_offsets(rendering: Rendering) -> list:
    """Per crack side, the measured boundary offsets beta [m] along its longest measurable run."""
    pl, frame = rendering.polylines, rendering.frame
    w = rendering.atlas.style.half_width
    px = frame.pixel
    offsets = np.arange(-w, w + 1e-12, 0.5 * px)
    runs = []
    for pl_index in range(pl.polyline_count):
        a, b = pl.polyline_start[pl_index], pl.polyline_start[pl_index + 1]
        pts = pl.point_position[a:b]
        seg = np.diff(pts, axis=0)
        seg_len = np.linalg.norm(seg, axis=1)
        cum = np.concatenate([[0.0], np.cumsum(seg_len)])
        along = np.arange(w, cum[-1] - w, px)
        k = np.clip(np.searchsorted(cum, along, side="right") - 1, 0, seg.shape[0] - 1)
        tangent = seg[k] / seg_len[k, None]
        point = pts[k] + tangent * (along - cum[k])[:, None]
        normal = pl.polyline_side[pl_index] * np.stack([tangent[:, 1], -tangent[:, 0]], axis=1)
        far = _distance_to_other_sides(point, pl, pl_index) > 2.0 * w + px
        q = point[:, None, :] + offsets[None, :, None] * normal[:, None, :]
        c = _sample_bilinear(rendering.coverage, frame.to_pixel(q) - 0.5)
        beta = np.trapezoid(c, offsets, axis=1) - w
        run = _longest_run(far)
        if run.stop - run.start >= 64:
            runs.append(beta[run])
    return runs


def _distance_to_other_sides(point: np.ndarray, pl: CrackPolylines, own: int) -> np.ndarray:
    """(S,) distance from each point to the nearest segment of any other polyline [m]."""
    best = np.full(point.shape[0], np.inf)
    for pl_index in range(pl.polyline_count):
        if pl_index == own:
            continue
        p = pl.point_position[pl.polyline_start[pl_index]:pl.polyline_start[pl_index + 1]]
        a, b = p[:-1], p[1:]
        ab = b - a
        t = np.clip(np.einsum("sij,ij->si", point[:, None, :] - a[None], ab) / np.einsum("ij,ij->i", ab, ab), 0, 1)
        nearest = a[None] + t[..., None] * ab[None]
        best = np.minimum(best, np.linalg.norm(point[:, None, :] - nearest, axis=2).min(axis=1))
    return best


def _longest_run(flag: np.ndarray) -> slice:
    """The longest run of True in ``flag``."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], flag.astype(np.int8), [0]])))
    if edges.size == 0:
        return slice(0, 0)
    starts, stops = edges[::2], edges[1::2]
    i = int(np.argmax(stops - starts))
    return slice(int(starts[i]), int(stops[i]))


def _sample_bilinear(image: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Bilinear lookup at (..., 2) (column, row) positions of pixel centres, clamped; 0 outside."""
    h, w = image.shape
    x, y = xy[..., 0], xy[..., 1]
    x0, y0 = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
    fx, fy = x - x0, y - y0

    def at(r, c):
        ok = (r >= 0) & (r < h) & (c >= 0) & (c < w)
        return np.where(ok, image[np.clip(r, 0, h - 1), np.clip(c, 0, w - 1)], 0.0)

    top = at(y0, x0) * (1 - fx) + at(y0, x0 + 1) * fx
    bottom = at(y0 + 1, x0) * (1 - fx) + at(y0 + 1, x0 + 1) * fx
    return top * (1 - fy) + bottom * fy


# Noise comparison (the paper's Figs. 11-12): one torn edge across a 1 m x 0.24 m strip.
_NOISE_PIXEL = 1.0 / 800.0
_NOISE_PANELS = (
    ("perlin", dict(noise="perlin", fibre_amplitude=0.0)),
    ("white", dict(noise="white", frequency=1.0 / (2 * _NOISE_PIXEL), fibre_amplitude=0.0)),
    ("turbulence n=1", dict(noise="turbulence", octaves=1, fibre_amplitude=0.0)),
    ("turbulence n=3", dict(noise="turbulence", octaves=3, fibre_amplitude=0.0)),
    ("turbulence n=5", dict(noise="turbulence", octaves=5, fibre_amplitude=0.0)),
    ("turbulence, auto n, fibres", dict(noise="turbulence")),
)


def noise_files() -> list:
    """The names :func:`figure_noise` writes: noise_<panel>.png per panel, then noise.png."""
    return [f"noise_{_slug(label)}.png" for label, _ in _NOISE_PANELS] + ["noise.png"]


def _save_png(image, path: Path) -> Path:
    """Write a Pillow image as PNG through a temporary file and a rename; returns ``path``."""
    buf = BytesIO()
    image.save(buf, format="PNG")
    atomic_write_bytes(path, buf.getvalue())
    return path


def figure_noise(out_dir, seed: int = 0) -> list:
    """Render the noise comparison; writes :func:`noise_files` under ``out_dir``: one image per
    panel and noise.png (all stacked, labelled). Returns the written paths."""
    from PIL import Image, ImageDraw

    out = Path(out_dir)
    model, drawn = straight_tear(9, (0.0, 0.12), (1.0, 0.12), size=(1.0, 0.24), opening=0.04)
    base = dict(texel_world_size=_NOISE_PIXEL, frequency=6.0, amplitude=0.015, seed=seed)
    frame = Frame(0.0, 0.12 + 0.06, _NOISE_PIXEL, (int(0.12 / _NOISE_PIXEL), int(1.0 / _NOISE_PIXEL)))
    paths, panels = [], []
    for label, extra in _NOISE_PANELS:
        rgb = render_tear(model, drawn, TornEdgeStyle(**{**base, **extra}), frame).rgb()
        image = Image.fromarray(rgb)
        paths.append(_save_png(image, out / f"noise_{_slug(label)}.png"))
        panels.append((label, image))
    sheet = Image.new("RGB", (frame.shape[1], len(panels) * (frame.shape[0] + 18)), tuple(BACKGROUND_RGB.astype(int)))
    draw = ImageDraw.Draw(sheet)
    for i, (label, image) in enumerate(panels):
        y = i * (frame.shape[0] + 18)
        draw.text((6, y + 3), label, fill=(230, 230, 230))
        sheet.paste(image, (0, y + 18))
    return paths + [_save_png(sheet, out / "noise.png")]


def _slug(label: str) -> str:
    return "".join(ch if ch.isalnum() else "_" for ch in label).strip("_").replace("__", "_")


PRESCRIBED_CUT_FILES = ("prescribed_cut.png",)
"""What :func:`figure_prescribed_cut` writes (``warp-paper figure prescribed-cut`` adds its
metrics, prescribed_cut.json)."""


def figure_prescribed_cut(out_dir, coarse: tuple, fine: tuple, style: TornEdgeStyle | None = None) -> dict:
    """Render one prescribed cut (no simulation) from a coarse and a fine mesh side by side
    (prescribed_cut.png) and measure both torn edges with :func:`tear_roughness`.

    coarse, fine: (Model, node_position) of the cut (:func:`straight_tear`). style: defaults to
    one texel per 1/500 of the sheet's extent. Returns {"coarse": {...}, "fine": {...},
    "rms_rel_diff", "slope_rel_diff", "image"}: relative differences taken against the fine mesh.
    """
    from PIL import Image, ImageDraw

    out = Path(out_dir)
    pts = np.concatenate([coarse[1], fine[1]])
    if style is None:
        extent = float(np.ptp(pts, axis=0).max())
        style = TornEdgeStyle(texel_world_size=extent / 500, frequency=4.0 / extent,
                              amplitude=0.015 * extent, fibre_amplitude=0.004 * extent,
                              fibre_frequency=(40.0 / extent, 10.0 / extent))
    frame = Frame.around(pts, style.texel_world_size, 4 * style.half_width)
    result, images = {}, []
    for name, (model, drawn) in (("coarse", coarse), ("fine", fine)):
        rendering = render_tear(model, drawn, style, frame)
        result[name] = {**tear_roughness(rendering, style.frequency), "triangles": model.tri_count}
        image = Image.fromarray(rendering.rgb())
        ImageDraw.Draw(image).text((6, 4), f"prescribed cut, {name} mesh: {model.tri_count} triangles",
                                   fill=(230, 230, 230))
        images.append(image)
    sheet = Image.new("RGB", (2 * frame.shape[1] + 8, frame.shape[0]), tuple(BACKGROUND_RGB.astype(int)))
    sheet.paste(images[0], (0, 0))
    sheet.paste(images[1], (frame.shape[1] + 8, 0))
    path = _save_png(sheet, out / PRESCRIBED_CUT_FILES[0])
    for key in ("rms", "slope"):
        result[f"{key}_rel_diff"] = abs(result["coarse"][key] - result["fine"][key]) / abs(result["fine"][key])
    result["image"] = str(path)
    return result
