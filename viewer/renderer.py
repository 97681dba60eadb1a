"""The moderngl renderer: a :class:`SceneSnapshot` (and its torn edges) -> an RGBA framebuffer.

Passes, in order, into an offscreen target cleared to the background:

1. sheet: opaque paper, with procedural grain or the stress map, and the wireframe mixed in
   (shaders.WIRE_UV_VERTEX: its edges are the triangles' own, drawn in the same pass);
2. torn edges (docs/method.md section 8, :mod:`warp_paper.texture.atlas`), as coverage c of paper
   over background, the colour being paper * c + background * (1 - c): the inner-half strips
   scale the paper's coverage by the mask k (dst = dst * k + background * (1 - k)), the
   outer-half strips add it (dst += (paper - background) * k), so the two halves of a closed
   crack sum to full paper and an open crack shows its torn fibres with the background between
   them;
3. overlays, alpha-blended: separation glyphs, nodes and crack tips, the legend.

(Tracking the colour itself, not a premultiplied coverage with the background blended under it
at the end, spares a full-frame pass, which on a software rasteriser is a good part of a frame.)

The same code serves the window (the target is copied to the screen) and headless rendering
(the target is read back). The window draws at up to 60 frames per second while snapshots come
at most 20 times a second, so the renderer keeps GPU copies of the last snapshot's arrays and of
what it derives from them: positions, the stress texture and the glyph rows are rewritten only
when the snapshot object changes (the stress and glyphs only while shown), the torn strips only
when the TornEdges object changes, and topology only when the snapshot's ``tri_nodes`` array
object changes. What depends on the camera, the frame size or the options is set every frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import moderngl
import numpy as np

from warp_paper.viewer import glyphs, shaders
from warp_paper.viewer.camera import Camera
from warp_paper.viewer.gpu import Stream, texture_from_array
from warp_paper.viewer.grain import paper_grain
from warp_paper.viewer.legend import legend_image, max_principal_stress, stress_range, stress_rgb
from warp_paper.viewer.snapshot import SceneSnapshot
from warp_paper.viewer.torn import TornEdges

__all__ = ["RenderOptions", "Renderer", "BACKGROUND", "PAPER"]

BACKGROUND = (0.13, 0.15, 0.19)  # dark slate, far from any paper or stress colour
PAPER = (0.96, 0.94, 0.88)
WIRE_COLOR = (0.20, 0.22, 0.30, 0.55)
TRI_VALUE_WIDTH = 1024  # columns of the per-triangle colour texture
GRAIN_OCTAVES = 5       # turbulence octaves of the paper grain
GRAIN_MIP_FROM = 0.5    # grain mipmap level from which the sheet samples two levels (trilinear)
MIN_GLYPH_PIXELS = 1.0
"""A separation glyph whose whole length is under a pixel at the current zoom would land as a
scattered pixel or none, while a software rasteriser sets up each of its triangles all the same:
at 2e4 triangles in the default view, 93% of the paper scene's glyphs. They show again as the
camera zooms in."""


@dataclass
class RenderOptions:
    """What to draw. Overlays: wireframe, stress (colour map with legend), glyphs (separation
    tensor), nodes (fixed and loaded nodes, crack tips); a dragged node's spring is always drawn.
    grain: paper grain on the sheet; torn: torn-edge textures. grain_tile: world size of one grain
    tile [m]; grain_strength: its relative brightness variation."""

    wireframe: bool = False
    stress: bool = False
    glyphs: bool = False
    nodes: bool = False
    grain: bool = True
    torn: bool = True
    grain_tile: float = 0.1
    grain_strength: float = 0.07
    paper: tuple = PAPER
    background: tuple = BACKGROUND


class Renderer:
    """Draws snapshots into ``self.target`` (an RGBA8 framebuffer of width x height pixels).

    A snapshot's arrays must not change once it has been drawn (SceneSnapshot's contract): what
    the renderer derived from it is kept until another snapshot object is drawn.
    """

    def __init__(self, ctx: moderngl.Context, width: int, height: int):
        self.ctx = ctx
        self.target = None
        self.resize(width, height)
        p = self._programs = _build_programs(ctx)
        self._sheet = _SheetBuffers(ctx, p)
        self._torn = _TornBuffers(ctx, p["torn"])
        # One batch per kind of row (the drag's spring and handle have their own), so each keeps
        # its rows on the GPU until its snapshot (or, for the drag, the pixel size) changes.
        self._glyphs = {name: _GlyphBatch(ctx, p["glyph"], tpl) for name, tpl in
                        (("fixed", glyphs.SQUARE), ("load", glyphs.ARROW), ("tips", glyphs.DIAMOND),
                         ("spring", glyphs.ARROW), ("handle", glyphs.SQUARE))}
        self._separation = _WorldGlyphs(ctx, p["world_glyph"], glyphs.DOUBLE_ARROW)
        self._panel = _Panel(ctx, p["panel"])
        self._grain = texture_from_array(ctx, np.round(paper_grain(256, GRAIN_OCTAVES) * 255).astype(np.uint8),
                                         repeat=True)
        self._grain.build_mipmaps()  # grain finer than a pixel must average out, not alias
        self._snap: Optional[SceneSnapshot] = None
        self._stale: set = set()  # what is still to be derived from self._snap when next shown
        self._drag_pixel_size: Optional[float] = None

    @property
    def size(self) -> tuple[int, int]:
        return self.target.size

    @property
    def glyphs_drawn(self) -> int:
        """The separation glyphs the last frame drew (0 without the glyph overlay)."""
        return self._separation.drawn

    @property
    def torn_mask_texture(self):
        """The torn-edge mask as the GPU holds it (None before torn edges were drawn)."""
        return self._torn.mask

    def resize(self, width: int, height: int) -> None:
        if self.target is not None and self.target.size == (width, height):
            return
        if self.target is not None:
            self.target.release()
        self.target = self.ctx.simple_framebuffer((max(1, width), max(1, height)), components=4)

    def render(self, snap: SceneSnapshot, camera: Camera, options: RenderOptions = RenderOptions(),
               torn: Optional[TornEdges] = None) -> None:
        """Draw one frame; ``camera`` must have the target's size."""
        ctx = self.ctx
        if snap is not self._snap:
            self._snap = snap
            self._sheet.set_snapshot(snap)
            self._stale = {"stress", "separation", "nodes", "drag"}
        self.target.use()
        ctx.viewport = (0, 0) + self.size
        self.target.clear(*options.background, 1.0)
        view = camera.matrix().tobytes()
        ctx.disable(moderngl.BLEND)
        self._draw_sheet(camera, view, options)
        if options.torn and torn is not None:
            self._torn.draw(torn, view, options.paper, options.background)
        ctx.enable(moderngl.BLEND)
        ctx.blend_equation = moderngl.FUNC_ADD
        ctx.blend_func = moderngl.SRC_ALPHA, moderngl.ONE_MINUS_SRC_ALPHA
        self._draw_overlays(camera, view, options)
        ctx.disable(moderngl.BLEND)

    def read(self) -> np.ndarray:
        """(H, W, 3) uint8 RGB of the target, row 0 at the top."""
        w, h = self.size
        data = self.target.read(components=3, alignment=1)
        return np.frombuffer(data, np.uint8).reshape(h, w, 3)[::-1].copy()

    def _fresh(self, part: str) -> bool:
        """True once per snapshot: ``part`` has to be derived from it now."""
        if part not in self._stale:
            return False
        self._stale.discard(part)
        return True

    def _draw_sheet(self, camera: Camera, view: bytes, options: RenderOptions) -> None:
        prog = self._programs[("stress" if options.stress else "sheet") + ("_wire" if options.wireframe else "")]
        prog["u_view"].write(view)
        if options.wireframe:
            prog["u_pixels_per_world"].value = 1.0 / camera.pixel_size()
        prog["u_grain_tile"].value = options.grain_tile
        prog["u_grain_strength"].value = options.grain_strength if options.grain else 0.0
        self._grain_level(prog, camera.pixel_size() / options.grain_tile)
        self._grain.use(0)
        if options.stress:
            if self._fresh("stress") or tuple(options.paper) != self._sheet.stress_paper:
                self._sheet.upload_stress(self._snap, options.paper)
            self._sheet.tri_color.use(1)
        else:
            prog["u_paper"].value = tuple(options.paper)
        self._sheet.draw(options.stress, options.wireframe)

    def _grain_level(self, prog, tiles_per_pixel: float) -> None:
        """The level automatic mipmapping picks at rest scale (log2 of grain texels per pixel).
        Below GRAIN_MIP_FROM a texel covers most of a pixel and nothing aliases: the grain is
        sampled from its full-size level alone, four texels a pixel instead of eight."""
        level = float(np.log2(max(tiles_per_pixel * self._grain.width, 1e-12)))
        prog["u_grain_lod"].value = level
        wanted = (moderngl.LINEAR_MIPMAP_LINEAR if level >= GRAIN_MIP_FROM else moderngl.LINEAR, moderngl.LINEAR)
        if self._grain.filter != wanted:
            self._grain.filter = wanted

    def _draw_overlays(self, camera: Camera, view: bytes, options: RenderOptions) -> None:
        prog = self._programs["glyph"]
        prog["u_view"].write(view)
        prog["u_viewport"].value = tuple(float(x) for x in self.size)
        snap, batch = self._snap, self._glyphs
        if options.glyphs:
            if self._fresh("separation"):
                rows = glyphs.separation_glyphs(snap)
                self._separation.set_rows(rows, 2.0 * rows[:, 4])  # a double arrow spans its length each way
            self._separation.draw(view, MIN_GLYPH_PIXELS * camera.pixel_size())
        else:
            self._separation.drawn = 0
        if options.nodes:
            if self._fresh("nodes"):
                batch["fixed"].upload(glyphs.fixed_node_markers(snap))
                batch["load"].upload(glyphs.load_arrows(snap))
                batch["tips"].upload(glyphs.crack_tip_markers(snap))
            for name in ("fixed", "load", "tips"):
                batch[name].draw(pixels=True)
        # Always: it is the feedback of a mouse drag. The spring's length is in pixels.
        pixel_size = camera.pixel_size()
        if self._fresh("drag") or pixel_size != self._drag_pixel_size:
            spring, handle = glyphs.drag_markers(snap, pixel_size)
            batch["spring"].upload(spring)
            batch["handle"].upload(handle)
            self._drag_pixel_size = pixel_size
        batch["spring"].draw(pixels=True)
        batch["handle"].draw(pixels=True)
        if options.stress:
            # The legend keeps its size relative to the frame: 1 at the window's default 720 rows.
            scale = round(float(np.clip(self.size[1] / 720.0, 0.6, 2.0)), 1)
            image = legend_image(self._sheet.value_range, scale)
            margin = int(12 * scale)
            self._panel.draw(image, self.size[0] - image.shape[1] - margin, margin, self.size)

    def release(self) -> None:
        """Free every GPU object (the context itself belongs to the caller)."""
        for obj in (self.target, self._grain):
            obj.release()
        for part in (self._sheet, self._torn, self._panel, self._separation, *self._glyphs.values()):
            part.release()
        for prog in self._programs.values():
            prog.release()


def _build_programs(ctx) -> dict:
    s = shaders
    programs = {
        "sheet": ctx.program(vertex_shader=s.WORLD_UV_VERTEX, fragment_shader=s.SHEET_FRAGMENT),
        "stress": ctx.program(vertex_shader=s.WORLD_UV_VERTEX, fragment_shader=s.STRESS_FRAGMENT),
        "sheet_wire": ctx.program(vertex_shader=s.WIRE_UV_VERTEX, fragment_shader=s.with_wire(s.SHEET_FRAGMENT)),
        "stress_wire": ctx.program(vertex_shader=s.WIRE_UV_VERTEX, fragment_shader=s.with_wire(s.STRESS_FRAGMENT)),
        "torn": ctx.program(vertex_shader=s.WORLD_UV_VERTEX, fragment_shader=s.TORN_FRAGMENT),
        "glyph": ctx.program(vertex_shader=s.GLYPH_VERTEX, fragment_shader=s.COLOR_FRAGMENT),
        "world_glyph": ctx.program(vertex_shader=s.WORLD_COLOR_VERTEX, fragment_shader=s.COLOR_FRAGMENT),
        "panel": ctx.program(vertex_shader=s.PANEL_VERTEX, fragment_shader=s.PANEL_FRAGMENT),
    }
    for name in ("sheet", "stress", "sheet_wire", "stress_wire"):
        programs[name]["u_grain"].value = 0
    for name in ("stress", "stress_wire"):
        programs[name]["u_tri_color"].value = 1
    for name in ("sheet_wire", "stress_wire"):
        programs[name]["u_wire_color"].value = WIRE_COLOR
    return programs


def wire_corners(node_position: np.ndarray, tri_nodes: np.ndarray) -> np.ndarray:
    """(3 T, 3) float32 rows (x, y, altitude) of every triangle corner in order, the altitude being
    the corner's distance to the opposite side (2 area / that side's length; 0 for a degenerate
    side), for the wireframe's shader (shaders.WIRE_UV_VERTEX)."""
    rows = np.empty((tri_nodes.shape[0], 3, 3), np.float32)
    corner = rows[..., :2]
    np.take(node_position.astype(np.float32, copy=False), tri_nodes, axis=0, out=corner)
    e1, e2 = corner[:, 1] - corner[:, 0], corner[:, 2] - corner[:, 0]
    twice_area = np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    for k, side in enumerate((corner[:, 2] - corner[:, 1], e2, e1)):  # the side opposite corner k
        length = np.sqrt(side[:, 0] * side[:, 0] + side[:, 1] * side[:, 1])
        np.divide(twice_area, length, out=rows[:, k, 2], where=length > 0)
        rows[length <= 0, k, 2] = 0.0
    return rows.reshape(-1, 3)


class _SheetBuffers:
    """The sheet's vertex, index and per-triangle value data on the GPU: one vertex per node
    (indexed drawing) without the wireframe, one per triangle corner with it."""

    def __init__(self, ctx, programs: dict):
        self.ctx = ctx
        self.position, self.rest, self.tris, self.corners, self.corner_rest = (Stream(ctx) for _ in range(5))
        self.vao, self.stress_vao = (
            ctx.vertex_array(programs[name], [(self.position.buffer, "2f", "in_position"),
                                              (self.rest.buffer, "2f", "in_uv")],
                             index_buffer=self.tris.buffer, index_element_size=4) for name in ("sheet", "stress"))
        # With the wireframe: (x, y, altitude) and the rest position of every corner, made when it
        # is first drawn for a snapshot (its topology).
        self.wire_vao, self.stress_wire_vao = (
            ctx.vertex_array(programs[name], [(self.corners.buffer, "2f 1f", "in_position", "in_altitude"),
                                              (self.corner_rest.buffer, "2f", "in_uv")])
            for name in ("sheet_wire", "stress_wire"))
        self._corners_of = None  # the snapshot the corners were made for
        self._corner_rest_of = None  # the topology the corners' rest positions were made for
        self._snap = None
        self.tri_color = None
        self.stress_paper = None  # the paper colour of triangles without a stress, as uploaded
        self.value_range = 1.0
        self._topology = None
        self._tri_count = 0

    def set_snapshot(self, snap: SceneSnapshot) -> None:
        """Upload a new snapshot's positions (and its topology, if that changed too)."""
        self._upload_topology(snap)
        self.position.write(snap.node_position.astype(np.float32, copy=False))
        self._tri_count = snap.tri_count
        self._snap = snap

    def _upload_topology(self, snap: SceneSnapshot) -> None:
        if snap.tri_nodes is self._topology:
            return
        self._topology = snap.tri_nodes
        self.rest.write(snap.node_rest_position.astype(np.float32, copy=False))
        self.tris.write(snap.tri_nodes.astype(np.int32, copy=False))

    def upload_stress(self, snap: SceneSnapshot, paper: tuple) -> None:
        """Write each triangle's colour for its max principal stress (``paper`` where it has
        none) and set value_range, the colour range [Pa]."""
        value = max_principal_stress(snap.tri_stress)
        self.value_range = stress_range(value)
        rows = max(1, -(-value.size // TRI_VALUE_WIDTH))
        padded = np.zeros((rows * TRI_VALUE_WIDTH, 3), np.float32)
        padded[:value.size] = stress_rgb(value, self.value_range, paper)
        if self.tri_color is None or self.tri_color.size != (TRI_VALUE_WIDTH, rows):
            if self.tri_color is not None:
                self.tri_color.release()
            self.tri_color = self.ctx.texture((TRI_VALUE_WIDTH, rows), 3, dtype="f4")
            self.tri_color.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self.tri_color.write(padded.tobytes())
        self.stress_paper = tuple(paper)

    def draw(self, stress: bool = False, wireframe: bool = False) -> None:
        if not self._tri_count:
            return
        if not wireframe:
            (self.stress_vao if stress else self.vao).render(moderngl.TRIANGLES, vertices=3 * self._tri_count)
            return
        snap = self._snap
        if snap is not self._corners_of:
            self.corners.write(wire_corners(snap.node_position, snap.tri_nodes))
            self._corners_of = snap
        if snap.tri_nodes is not self._corner_rest_of:
            self.corner_rest.write(np.take(snap.node_rest_position.astype(np.float32), snap.tri_nodes, axis=0))
            self._corner_rest_of = snap.tri_nodes
        (self.stress_wire_vao if stress else self.wire_vao).render(moderngl.TRIANGLES, vertices=3 * self._tri_count)

    def release(self) -> None:
        for obj in (self.vao, self.stress_vao, self.wire_vao, self.stress_wire_vao, self.position, self.rest,
                    self.tris, self.corners, self.corner_rest, self.tri_color):
            if obj is not None:
                obj.release()


class _TornBuffers:
    """Strip geometry and the mask texture, re-uploaded when the TornEdges object changes (the
    mask only when its version changes too, and then only the rectangles that changed when the
    version held is the one they changed from)."""

    def __init__(self, ctx, prog):
        self.ctx, self.prog = ctx, prog
        self.position, self.texcoord, self.tris = Stream(ctx), Stream(ctx), Stream(ctx)
        self.vao = ctx.vertex_array(prog, [(self.position.buffer, "2f", "in_position"),
                                           (self.texcoord.buffer, "2f", "in_uv")],
                                    index_buffer=self.tris.buffer, index_element_size=4)
        self.mask = None
        self._version = None
        self._torn: Optional[TornEdges] = None

    def _upload(self, torn: TornEdges) -> None:
        if torn.mask_version != self._version:
            self._upload_mask(torn)
            self._version = torn.mask_version
        self.position.write(torn.vertex_position.astype(np.float32, copy=False))
        self.texcoord.write(torn.vertex_texcoord.astype(np.float32, copy=False))
        self.tris.write(torn.tri_vertices.astype(np.int32, copy=False))
        self._torn = torn

    def _upload_mask(self, torn: TornEdges) -> None:
        """Rewrite only the rectangles that changed since the version held, else the whole mask."""
        mask = torn.mask
        if torn.mask_base is not None and torn.mask_base == self._version:
            for row0, row1, col0, col1 in torn.mask_rects:
                block = np.ascontiguousarray(mask[row0:row1, col0:col1], dtype=np.float32)
                self.mask.write(block.tobytes(), viewport=(col0, row0, col1 - col0, row1 - row0))
            return
        if self.mask is not None:
            self.mask.release()
        self.mask = texture_from_array(self.ctx, mask.astype(np.float32, copy=False))

    def draw(self, torn: TornEdges, view: bytes, paper: tuple, background: tuple) -> None:
        """The erase pass, then the add pass (its part of each sign: a blend adds no negative
        colour). The alpha channel stays 1 (src * 0 + dst * 1)."""
        if torn is not self._torn:
            self._upload(torn)
        self.prog["u_view"].write(view)
        self.mask.use(0)
        ctx, erase, total = self.ctx, torn.erase_tri_count, torn.tri_vertices.shape[0]
        ctx.enable(moderngl.BLEND)
        ctx.blend_equation = moderngl.FUNC_ADD
        self.prog["u_erase"].value = True
        self.prog["u_color"].value = tuple(background)
        ctx.blend_func = moderngl.ONE, moderngl.SRC_ALPHA, moderngl.ZERO, moderngl.ONE
        if erase:
            self.vao.render(moderngl.TRIANGLES, vertices=3 * erase)
        self.prog["u_erase"].value = False
        ctx.blend_func = moderngl.ONE, moderngl.ONE, moderngl.ZERO, moderngl.ONE
        gain = np.asarray(paper, np.float64) - np.asarray(background, np.float64)
        for part, equation in ((np.maximum(gain, 0.0), moderngl.FUNC_ADD),
                               (np.maximum(-gain, 0.0), moderngl.FUNC_REVERSE_SUBTRACT)):
            if total > erase and part.any():
                ctx.blend_equation = equation
                self.prog["u_color"].value = tuple(part)
                self.vao.render(moderngl.TRIANGLES, vertices=3 * (total - erase), first=3 * erase)
        ctx.blend_equation = moderngl.FUNC_ADD
        ctx.disable(moderngl.BLEND)

    def release(self) -> None:
        for obj in (self.vao, self.position, self.texcoord, self.tris, self.mask):
            if obj is not None:
                obj.release()


class _GlyphBatch:
    """One glyph template drawn instanced from rows of :data:`glyphs.INSTANCE_FLOATS` floats; the
    rows stay on the GPU until the next :meth:`upload`."""

    def __init__(self, ctx, prog, template: np.ndarray):
        self.prog = prog
        self.template = ctx.buffer(template.astype(np.float32).tobytes())
        self.vertex_count = template.shape[0]
        self.instance_count = 0
        self.instances = Stream(ctx)
        self.vao = ctx.vertex_array(prog, [(self.template, "2f", "in_shape"),
                                           (self.instances.buffer, "2f 2f 2f 4f/i",
                                            "in_center", "in_axis", "in_size", "in_color")])

    def upload(self, rows: np.ndarray) -> None:
        self.instance_count = len(rows)
        if self.instance_count:
            self.instances.write(rows.astype(np.float32, copy=False))

    def draw(self, pixels: bool) -> None:
        if not self.instance_count:
            return
        self.prog["u_pixels"].value = pixels
        self.vao.render(moderngl.TRIANGLES, vertices=self.vertex_count, instances=self.instance_count)

    def release(self) -> None:
        for obj in (self.vao, self.template, self.instances):
            obj.release()


class _WorldGlyphs:
    """Glyphs of one template placed in world units on the host (glyphs.world_vertices) and drawn
    as one array, those of at least a given extent only. The vertices of the glyphs shown are
    rebuilt when the rows change or the extent does (a zoom; a pan keeps it), and keep the rows'
    order: nodes in order lie near each other, which a tiled software rasteriser draws faster than
    glyphs strewn over the frame. ``drawn``: the glyphs the last draw drew."""

    def __init__(self, ctx, prog, template: np.ndarray):
        self.prog, self.template = prog, template
        self.vertices = Stream(ctx)
        self.drawn = 0
        self._rows = np.zeros((0, glyphs.INSTANCE_FLOATS), np.float32)
        self._extents = np.zeros(0)
        self._shown = 0  # the glyphs whose vertices are uploaded
        self._shown_from = None  # the extent they were chosen by, None: stale
        self.vao = ctx.vertex_array(prog, [(self.vertices.buffer, "2f 4f", "in_position", "in_color")])

    def set_rows(self, rows: np.ndarray, extents: np.ndarray) -> None:
        """Instance rows (glyphs.INSTANCE_FLOATS floats, world units) and each glyph's extent [m]."""
        self._rows, self._extents, self._shown_from = rows, np.asarray(extents), None

    def draw(self, view: bytes, min_extent: float = 0.0) -> None:
        """Draw the glyphs of ``min_extent`` [m] or more."""
        if self._shown_from != min_extent:
            shown = self._rows[self._extents >= min_extent]
            self._shown, self._shown_from = len(shown), min_extent
            if self._shown:
                self.vertices.write(glyphs.world_vertices(shown, self.template))
        self.drawn = self._shown
        if self.drawn:
            self.prog["u_view"].write(view)
            self.vao.render(moderngl.TRIANGLES, vertices=self.drawn * len(self.template))

    def release(self) -> None:
        self.vao.release()
        self.vertices.release()


class _Panel:
    """A screen-space RGBA image (the legend), re-uploaded only when the image object changes."""

    def __init__(self, ctx, prog):
        self.ctx, self.prog = ctx, prog
        self.quad = Stream(ctx)
        self.vao = ctx.vertex_array(prog, [(self.quad.buffer, "2f 2f", "in_pixel", "in_uv")])
        self.texture = None
        self._image = None

    def draw(self, image: np.ndarray, x: float, y: float, viewport: tuple) -> None:
        if image is not self._image:
            if self.texture is not None:
                self.texture.release()
            self.texture = texture_from_array(self.ctx, image, linear=False)
            self._image = image
        h, w = image.shape[:2]
        # The image's row 0 is its top and sits at texture t = 0.
        self.quad.write(np.array([[x, y, 0, 0], [x + w, y, 1, 0], [x + w, y + h, 1, 1],
                                  [x, y, 0, 0], [x + w, y + h, 1, 1], [x, y + h, 0, 1]], np.float32))
        self.prog["u_viewport"].value = tuple(float(v) for v in viewport)
        self.texture.use(0)
        self.vao.render(moderngl.TRIANGLES, vertices=6)

    def release(self) -> None:
        for obj in (self.vao, self.quad, self.texture):
            if obj is not None:
                obj.release()
