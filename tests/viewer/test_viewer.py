"""The viewer: snapshot arithmetic and camera (no GL), and the renderer on an EGL context
(Mesa llvmpipe on a CPU-only machine) against a stored reference image and pixel properties.

GL tests skip, with the reason, where no EGL OpenGL 3.3 context can be made. Set
WARP_PAPER_UPDATE_REFERENCES=1 to rewrite the reference image after an intended change.
"""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from warp_paper.errors import InputError
from warp_paper.mesh import cut_along_edges, grid_mesh
from warp_paper.model import FractureEvent, Model
from warp_paper.viewer.camera import Camera
from warp_paper.viewer.snapshot import SceneSnapshot, crack_tip_nodes, sym2_max_eig, unique_edges

DATA = Path(__file__).parent / "data"
REFERENCE = DATA / "viewer_reference.png"
SIZE = (200, 150)
LARGE = (480, 360)
PIXEL_TOLERANCE = 12        # per channel, out of 255: llvmpipe versions differ at edges
MAX_DIFFERING_FRACTION = 0.01


# -- scenes ------------------------------------------------------------------------------------

def snapshot_of(model: Model, position=None, **fields) -> SceneSnapshot:
    """A snapshot of a model at rest (or at ``position``) with toughness 1 N, overriding any field."""
    return SceneSnapshot.of_model(model, position, **{"node_toughness": np.ones(model.node_count), **fields})


def grid_model(n=7, size=0.2) -> Model:
    return Model.from_mesh(grid_mesh(size, size, n, n))


CRACK_Y = 0.1  # the middle row of a 9 x 9 grid on 0.2 m


def torn_model() -> Model:
    """A 9 x 9 sheet (0.2 m) torn by the rebuild from its left edge along y = 0.1 to x = 0.125."""
    from warp_paper.fracture.rebuild import rebuild

    model = grid_model(9)
    for col in range(0, 5):
        model, _ = rebuild(model, [FractureEvent(4 * 9 + col, (0.0, 1.0))])
    return model


def opened(model: Model, gap: float) -> np.ndarray:
    """Positions with the crack opened into a wedge: the upper side's nodes lifted by ``gap`` at
    the left edge, by nothing at the tip."""
    rest = model.node_rest_position
    upper = np.zeros(model.node_count, bool)
    centroid_y = rest[model.tri_nodes].mean(axis=1)[:, 1]
    upper[model.tri_nodes[centroid_y > CRACK_Y].ravel()] = True
    upper[model.tri_nodes[centroid_y < CRACK_Y].ravel()] = False  # nodes shared at the tip stay
    tip_x = rest[crack_tip_nodes(model.crack_edges), 0].max()
    lift = gap * np.clip(1.0 - rest[:, 0] / tip_x, 0.0, 1.0) * upper
    return rest + np.stack([np.zeros_like(lift), lift], axis=1)


def hand_torn_edges(position: np.ndarray, sides, half_width: float):
    """TornEdges built by hand: for each (node polyline, outward unit normal) side, a strip from
    half_width inside its paper to half_width out into the gap, on an analytic sinusoidal mask
    (side k owns the mask rows [k / S, (k + 1) / S))."""
    from warp_paper.viewer.torn import TornEdges

    verts, texcoord, inner, outer = [], [], [], []
    for k, (nodes, normal) in enumerate(sides):
        p = position[nodes]
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
        u = arc / arc[-1]
        base, count = len(verts), len(nodes)
        for o in (-1.0, 0.0, 1.0):  # inner edge, drawn edge, outer edge
            verts.extend(p + o * half_width * np.asarray(normal))
            v = (k + 0.5 + 0.5 * 0.95 * o) / len(sides)  # 0.95: never filter into the next side
            texcoord.extend(np.stack([u, np.full_like(u, v)], axis=1))
        for i in range(count - 1):
            a, b = base + i, base + i + 1
            inner += [(a, b, b + count), (a, b + count, a + count)]
            outer += [(a + count, b + count, b + 2 * count), (a + count, b + 2 * count, a + 2 * count)]
    rows, cols = 16, 64
    t = (np.arange(rows) + 0.5) / rows  # across one side: 0 inner .. 1 outer
    boundary = 0.5 + 0.3 * np.sin(np.arange(cols) / 4.0)
    keep = np.clip((boundary[None, :] - t[:, None]) / 0.1 + 0.5, 0.0, 1.0).astype(np.float32)
    return TornEdges(np.asarray(verts, np.float32), np.asarray(texcoord, np.float32),
                     np.asarray(inner + outer, np.int32), len(inner), np.concatenate([keep] * len(sides)), 1)


def draw(renderer, snap, camera=None, torn=None, **options) -> np.ndarray:
    """(H, W, 3) int16 image of a snapshot."""
    from warp_paper.viewer.gpu import make_current
    from warp_paper.viewer.renderer import RenderOptions

    camera = camera or fit_camera()
    make_current(renderer.ctx)  # whatever context a test made or released before
    renderer.render(snap, camera, RenderOptions(**options), torn)
    return renderer.read().astype(np.int16)


def pixel(camera, world) -> tuple:
    """(row, column) of a world point."""
    px, py = camera.to_pixel(world)
    return int(py), int(px)


def side_nodes(pos: np.ndarray, tri: np.ndarray, x: float, ys, left: bool) -> np.ndarray:
    """The nodes at (x, y) for each y that belong to a triangle on the left (right) of x."""
    centroid_x = pos[tri].mean(axis=1)[:, 0]
    side = np.unique(tri[(centroid_x < x) if left else (centroid_x > x)])
    return np.array([side[np.argmin(np.hypot(pos[side, 0] - x, pos[side, 1] - y))] for y in ys])


def reference_scene():
    """A 7 x 7 sheet cut open from its top edge half way down the middle (cut_along_edges), its
    right half sheared open into a wedge, hand-built torn strips along both crack sides, fixed
    bottom nodes, loaded top corners, the crack tip and one separation glyph."""
    mesh = grid_mesh(0.2, 0.2, 7, 7)
    h, col, tip = 0.2 / 6, 3, 3 * 7 + 3
    cut = np.array([[row * 7 + col, (row + 1) * 7 + col] for row in (3, 4, 5)])
    pos, tri = cut_along_edges(mesh.node_position, mesh.tri_nodes, cut)
    ys = [3 * h, 4 * h, 5 * h, 6 * h]
    left, right = side_nodes(pos, tri, 0.1, ys, True), side_nodes(pos, tri, 0.1, ys, False)
    on_right = np.zeros(len(pos), bool)
    on_right[np.unique(tri[pos[tri].mean(axis=1)[:, 0] > 0.1])] = True
    on_right[left] = False
    shift = 0.02 * np.clip(pos[:, 1] - 0.1, 0.0, None) / 0.1 * on_right
    position = pos + np.stack([shift, np.zeros_like(shift)], axis=1)
    n = len(pos)
    separation = np.zeros((n, 2, 2))
    separation[tip] = [[1.5, 0.0], [0.0, 0.2]]  # v = 1.5 tau along x: a red glyph
    load = np.zeros((n, 2))
    load[[6 * 7, 6 * 7 + 6]] = [[-1.0, 1.0], [1.0, 1.0]]
    snap = snapshot_of(Model(pos, tri), position, node_separation=separation, node_fixed=pos[:, 1] < 1e-9,
                       node_load=load, crack_tips=np.array([tip], np.int32))
    torn = hand_torn_edges(position, [(left, (1.0, 0.0)), (right, (-1.0, 0.0))], 0.008)
    return snap, torn


def plain_scene():
    """A 7 x 7 sheet at rest with one fixed node, one loaded node, one crack tip and one glyph
    at interior nodes, tension in the left half and compression in the right half."""
    model = grid_model(7)
    n, m = model.node_count, model.tri_count
    centroid_x = model.node_rest_position[model.tri_nodes].mean(axis=1)[:, 0]
    stress = np.zeros((m, 2, 2))
    stress[centroid_x < 0.1] = [[2e6, 0.0], [0.0, 0.0]]
    stress[centroid_x > 0.1] = [[-2e6, 0.0], [0.0, -2.5e6]]
    separation = np.zeros((n, 2, 2))
    separation[3 * 7 + 3] = [[1.0, 0.0], [0.0, 0.0]]
    fixed = np.zeros(n, bool)
    fixed[2 * 7 + 1] = True
    load = np.zeros((n, 2))
    load[4 * 7 + 5] = [1.0, 0.0]
    return snapshot_of(model, tri_stress=stress, node_separation=separation, node_fixed=fixed, node_load=load,
                       crack_tips=np.array([5 * 7 + 1], np.int32))


def fit_camera(size=SIZE):
    """The 0.2 m sheet with a 10 % margin."""
    return Camera.fit(np.array([[0.0, 0.0], [0.2, 0.2]]), *size, margin=0.1)


def background_rgb():
    """The background colour as 8-bit RGB."""
    from warp_paper.viewer.renderer import BACKGROUND

    return np.round(np.array(BACKGROUND) * 255).astype(np.int16)


def torn_builder(cam):
    """Torn edges at the camera's pixel size, on the NumPy noise (deterministic, no OpenCL build)."""
    from warp_paper.kernels.texture.noise import NumpyNoise
    from warp_paper.viewer.torn import TornEdgeBuilder

    return TornEdgeBuilder(cam.pixel_size(), backend=NumpyNoise())


# -- no GL ---------------------------------------------------------------------------------------

def test_sym2_max_eig_matches_eigh(rng):
    a = rng.normal(size=(200, 2, 2))
    t = a + a.transpose(0, 2, 1)
    value, vector = sym2_max_eig(t)
    w, v = np.linalg.eigh(t)
    np.testing.assert_allclose(value, w[:, 1], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(np.abs(np.einsum("ki,ki->k", vector, v[:, :, 1])), 1.0, rtol=1e-10)


def test_stress_colours_sample_the_colour_map_as_a_linear_texture():
    """legend.stress_rgb is what the GL colour-map texture gave: the map's ends at -range and
    +range (and beyond), its middle at 0, a linear blend between texel centres, paper for NO_DATA."""
    from warp_paper.viewer.legend import NO_DATA, colormap, stress_rgb

    table = colormap()[:, :3] / 255.0
    paper = (0.96, 0.94, 0.88)
    value = np.array([-3e6, -1e6, 0.0, 1e6, 5e6, NO_DATA])
    rgb = stress_rgb(value, 1e6, paper)
    np.testing.assert_allclose(rgb[[0, 1]], table[[0, 0]], atol=1e-6)
    np.testing.assert_allclose(rgb[[3, 4]], table[[-1, -1]], atol=1e-6)
    np.testing.assert_allclose(rgb[2], 0.5 * (table[127] + table[128]), atol=1e-6)
    np.testing.assert_allclose(rgb[5], paper, atol=1e-6)
    centre_of_texel_10 = (10.5 / 256 - 0.5) / 0.5 * 1e6
    np.testing.assert_allclose(stress_rgb(np.array([centre_of_texel_10]), 1e6, paper)[0], table[10], atol=1e-6)


def test_world_glyph_vertices_place_the_template_as_the_instanced_shader_does():
    from warp_paper.viewer.glyphs import ARROW, INSTANCE_FLOATS, world_vertices

    row = np.zeros((1, INSTANCE_FLOATS), np.float32)
    row[0, :6] = [0.1, 0.2, 0.0, 1.0, 0.03, 0.002]  # centre, axis +y, length, width
    row[0, 6:] = [0.9, 0.1, 0.0, 0.5]
    out = world_vertices(row, ARROW)
    expected = np.array([0.1, 0.2]) + ARROW[:, :1] * 0.03 * [0.0, 1.0] + ARROW[:, 1:] * 0.002 * [-1.0, 0.0]
    np.testing.assert_allclose(out[:, :2], expected, rtol=1e-6)
    np.testing.assert_allclose(out[:, 2:], np.tile(row[0, 6:], (len(ARROW), 1)))


def test_unique_edges_of_a_grid():
    model = grid_model(5)
    # A one-diagonal n x n grid has 2 n (n - 1) axis edges and (n - 1)^2 diagonals.
    assert unique_edges(model.tri_nodes).shape == (2 * 5 * 4 + 16, 2)


def test_crack_tips_of_a_rebuilt_crack():
    model = torn_model()
    tips = crack_tip_nodes(model.crack_edges)
    np.testing.assert_allclose(model.node_rest_position[tips], [[0.125, CRACK_Y]])


def test_camera_round_trip_and_zoom_anchor():
    cam = Camera.fit(np.array([[0.0, 0.0], [0.2, 0.1]]), 300, 200, margin=0.1)
    w = np.array([0.05, 0.07])
    np.testing.assert_allclose(cam.to_world(*cam.to_pixel(w)), w, rtol=1e-12)
    px = cam.to_pixel(w)
    cam.zoom(2.5, *px)
    np.testing.assert_allclose(cam.to_world(*px), w, rtol=1e-12)
    clip = cam.matrix().T @ np.array([*cam.to_world(0.0, 0.0), 1.0])
    np.testing.assert_allclose(clip[:2], [-1.0, 1.0], atol=1e-6)  # top-left pixel corner


def small_simulator(*overrides):
    from helpers import make_scenario

    return make_scenario("paper-fig1b", "mesh.grid=8", *overrides).simulator()


def test_snapshot_copies_the_state_and_pads_a_rebuilt_mesh():
    from warp_paper.viewer.snapshot import SnapshotTaker

    sim = small_simulator("material.tau=0.05")
    taker = SnapshotTaker(sim)
    record = next((r for r in (sim.step() for _ in range(10)) if r.events), None)
    assert record is not None, "a tough-less sheet fractures within 10 steps"
    snap = taker.take(record)
    assert snap.tri_count == sim.model.tri_count > record.tri_count
    assert np.isnan(snap.tri_stress[record.tri_count:]).all(), "appended triangles have no stress yet"
    np.testing.assert_array_equal(snap.tri_stress[:record.tri_count], record.state.tri_stress)
    assert (snap.node_separation[record.node_count:] == 0).all()
    assert snap.crack_edges.count == sim.model.crack_edges.count > 0 and snap.crack_tips.size
    snap.node_position[:] = 0.0
    assert np.abs(sim.state.node_position).max() > 0, "a snapshot owns its arrays"
    again = taker.take(record)
    assert again.tri_nodes is snap.tri_nodes, "one topology, one shared tri_nodes array"


def test_session_halts_when_the_simulation_cannot_go_on(monkeypatch):
    from warp_paper.errors import SimulationError
    from warp_paper.viewer.session import SimSession

    sim = small_simulator("material.tau=1e9")
    session = SimSession(sim, steps_per_frame=3)
    session.advance()
    assert session.snapshot.step == 3 and not session.halted

    def fail():
        raise SimulationError("triangle 7 inverted")

    monkeypatch.setattr(sim, "step", fail)
    session.advance()
    assert session.halted and "triangle 7 inverted" in session.message
    monkeypatch.undo()
    assert session.reset().step == 0 and not session.halted


def test_the_core_never_imports_moderngl_or_glfw():
    code = ("import sys, warp_paper, warp_paper.app.cli, warp_paper.simulation, warp_paper.app.runner, "
            "warp_paper.app.viewer_launch, warp_paper.viewer.snapshot, warp_paper.viewer.session, "
            "warp_paper.viewer.worker, warp_paper.viewer.sim_process, warp_paper.viewer.transport; "
            "print(sorted({'moderngl', 'glfw'} & set(sys.modules)))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_view_needs_a_display_or_headless(monkeypatch):
    from warp_paper.app.cli import build_parser
    from warp_paper.app.viewer_launch import launch

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(InputError, match="no display"):
        launch(build_parser().parse_args(["view"]))
    with pytest.raises(InputError, match="--out"):
        launch(build_parser().parse_args(["view", "--headless"]))
    with pytest.raises(InputError, match="--frames"):
        launch(build_parser().parse_args(["view", "--headless", "--frames", "0", "--out", "x"]))


# -- GL ------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def renderer(gl):
    from warp_paper.viewer.gpu import make_current
    from warp_paper.viewer.renderer import Renderer

    make_current(gl)
    r = Renderer(gl, *SIZE)
    yield r
    make_current(gl)
    r.release()


@pytest.fixture(scope="module")
def large_renderer(gl):
    """Room for the legend beside the sheet."""
    from warp_paper.viewer.gpu import make_current
    from warp_paper.viewer.renderer import Renderer

    make_current(gl)
    r = Renderer(gl, *LARGE)
    yield r
    make_current(gl)
    r.release()


@pytest.mark.gl
def test_render_matches_reference_image(renderer):
    from PIL import Image

    snap, torn = reference_scene()
    image = draw(renderer, snap, torn=torn, wireframe=True, glyphs=True, nodes=True)
    if os.environ.get("WARP_PAPER_UPDATE_REFERENCES") == "1":
        DATA.mkdir(exist_ok=True)
        Image.fromarray(image.astype(np.uint8)).save(REFERENCE)
    assert REFERENCE.is_file(), f"{REFERENCE} is missing; run with WARP_PAPER_UPDATE_REFERENCES=1 to write it"
    reference = np.asarray(Image.open(REFERENCE).convert("RGB")).astype(np.int16)
    assert reference.shape == image.shape
    differing = (np.abs(image - reference).max(axis=2) > PIXEL_TOLERANCE).mean()
    assert differing <= MAX_DIFFERING_FRACTION, f"{differing:.2%} of the pixels differ from the reference"


@pytest.mark.gl
@pytest.mark.parametrize("overlay", ["wireframe", "stress", "glyphs", "nodes"])
def test_overlay_changes_the_image_where_it_should(large_renderer, overlay):
    renderer = large_renderer
    snap, cam, h = plain_scene(), fit_camera(LARGE), 0.2 / 6
    base = draw(renderer, snap, cam, grain=False)
    image = draw(renderer, snap, cam, grain=False, **{overlay: True})
    changed = np.abs(image - base).max(axis=2) > 20

    def at(x, y):
        return pixel(cam, (x, y))

    # Inside a triangle away from every other overlay (stress recolours it, so: off the sheet).
    untouched = at(-0.3 * h, 3 * h) if overlay == "stress" else at(1.7 * h, 4.3 * h)
    assert not changed[untouched]
    if overlay == "wireframe":
        assert changed[at(1.5 * h, 3 * h)]  # middle of a horizontal edge
    elif overlay == "stress":
        r, g, b = image[at(0.7 * h, 1.3 * h)]
        assert r > b + 40, "tension is drawn red"
        r, g, b = image[at(5.3 * h, 1.7 * h)]
        assert b > r + 40, "compression is drawn blue"
        assert changed[:40, -60:].any(), "the legend sits in the top-right corner"
        assert not changed[-40:, -60:].any()
    elif overlay == "glyphs":
        assert changed[at(3.35 * h, 3 * h)], "the glyph lies along n = x"
        assert not changed[at(3 * h, 3.35 * h)]
    else:
        assert changed[at(h, 2 * h)], "fixed node marker"
        row, col = pixel(cam, (5 * h, 4 * h))
        r, g, b = image[row, col + 12]
        assert g > r + 50 and g > b + 50, "load arrow along +x is green"
        r, g, b = image[at(h, 5 * h)]
        assert r > g + 80 and b > g + 20, "crack tip marker is magenta"


@pytest.mark.gl
def test_no_overlay_leaves_a_legend_or_a_stressless_triangle_coloured(renderer):
    snap, cam = plain_scene(), fit_camera()
    unknown = snapshot_of(grid_model(7), tri_stress=np.full((72, 2, 2), np.nan))
    base = draw(renderer, unknown, cam, grain=False)
    stressed = draw(renderer, unknown, cam, grain=False, stress=True)
    changed = np.abs(stressed - base).max(axis=2) > 20
    changed[:, -80:] = False  # the legend panel
    assert not changed.any(), "triangles without an analysed stress keep the paper colour"
    assert (np.abs(draw(renderer, snap, cam)[:40, -30:] - background_rgb()) <= 2).all(), "no legend"


@pytest.mark.gl
@pytest.mark.parametrize("torn", [True, False])
def test_an_open_crack_shows_the_background(renderer, torn):
    model, cam = torn_model(), fit_camera()
    gap = 0.05
    snap = snapshot_of(model, opened(model, gap))
    image = draw(renderer, snap, cam, torn=torn_builder(cam).build(snap) if torn else None)
    x = 0.01
    mouth = (x, CRACK_Y + 0.5 * gap * (1.0 - x / 0.125))
    assert (np.abs(image[pixel(cam, mouth)] - background_rgb()) <= 2).all()
    paper = image[pixel(cam, (x, CRACK_Y - 0.02))]
    assert (np.abs(paper - background_rgb()) > 100).any(), "the paper beside the crack is not background"


@pytest.mark.gl
def test_torn_edges_change_the_crack_outline(renderer):
    model, cam = torn_model(), fit_camera()
    snap = snapshot_of(model, opened(model, 0.05))
    torn = torn_builder(cam).build(snap)
    with_torn = draw(renderer, snap, cam, torn=torn, grain=False)
    without = draw(renderer, snap, cam, torn=None, grain=False)
    changed = np.abs(with_torn - without).max(axis=2) > 20
    assert changed.sum() > 50, "the torn boundary moves paper in and out along the crack"
    rows, cols = np.nonzero(changed)
    world_y = np.array([cam.to_world(c, r)[1] for r, c in zip(rows, cols)])
    assert np.all(np.abs(world_y - CRACK_Y) < 0.05 + 0.01), "only pixels near the crack change"


@pytest.mark.gl
def test_a_closed_crack_is_seamless(renderer):
    """Both sides read the same noise and keep complementary coverage, so a crack at rest looks
    like uncut paper (docs/method.md section 8: matching halves)."""
    model, cam = torn_model(), fit_camera()
    snap = snapshot_of(model)
    closed = draw(renderer, snap, cam, torn=torn_builder(cam).build(snap), grain=False)
    uncut = draw(renderer, snapshot_of(grid_model(9)), cam, grain=False)
    assert (np.abs(closed - uncut).max(axis=2) > 6).mean() < 0.002


@pytest.mark.gl
def test_glyphs_under_a_pixel_are_left_out_until_the_camera_zooms_in(renderer):
    """A glyph shorter on screen than renderer.MIN_GLYPH_PIXELS is not drawn; zoomed in on, it is."""
    from warp_paper.viewer.renderer import MIN_GLYPH_PIXELS

    model = grid_model(7)
    separation = np.zeros((model.node_count, 2, 2))
    big, small = 2 * 7 + 2, 4 * 7 + 4
    separation[big] = [[1.0, 0.0], [0.0, 0.0]]
    separation[small] = [[0.01, 0.0], [0.0, 0.0]]
    snap = snapshot_of(model, node_separation=separation)

    def near(changed, camera, node):  # the pixels within two of the node's
        row, col = pixel(camera, model.node_rest_position[node])
        return changed[row - 2:row + 3, col - 2:col + 3].any()

    cam = fit_camera()
    extent = snap.edge_length * 0.01  # 2 x 0.5 edge_length x v / tau
    assert extent < MIN_GLYPH_PIXELS * cam.pixel_size() < snap.edge_length
    with_glyphs = draw(renderer, snap, cam, grain=False, glyphs=True)
    assert renderer.glyphs_drawn == 1
    changed = np.abs(with_glyphs - draw(renderer, snap, cam, grain=False)).max(axis=2) > 20
    assert renderer.glyphs_drawn == 0  # the overlay is off
    assert near(changed, cam, big) and not near(changed, cam, small)
    np.testing.assert_array_equal(draw(renderer, snap, cam, grain=False, glyphs=True), with_glyphs)  # on again
    assert renderer.glyphs_drawn == 1

    zoomed = fit_camera()
    zoomed.zoom(20.0 * MIN_GLYPH_PIXELS * zoomed.pixel_size() / extent,
                *zoomed.to_pixel(model.node_rest_position[small]))
    assert extent >= MIN_GLYPH_PIXELS * zoomed.pixel_size()
    with_glyphs = draw(renderer, snap, zoomed, grain=False, glyphs=True)
    assert renderer.glyphs_drawn == 2
    changed = np.abs(with_glyphs - draw(renderer, snap, zoomed, grain=False)).max(axis=2) > 20
    assert near(changed, zoomed, small)


@pytest.mark.gl
def test_frame_renderers_draw_on_their_own_context_whatever_was_made_or_released_since(gl):
    """A FrameRenderer's frame is the same after another one was made, and after that one was
    released (which leaves no context current)."""
    from warp_paper.viewer.headless import FrameRenderer

    snap = plain_scene()
    first = FrameRenderer(size=SIZE)
    try:
        alone = first.image(snap)
        assert alone.std() > 0
        second = FrameRenderer(size=SIZE)
        np.testing.assert_array_equal(second.image(snap), alone)
        np.testing.assert_array_equal(first.image(snap), alone)
        second.release()
        np.testing.assert_array_equal(first.image(snap), alone)
    finally:
        first.release()


@pytest.mark.gl
def test_view_headless_writes_frames_and_a_video(gl, tmp_path):
    from PIL import Image

    from warp_paper.app.cli import main

    out = tmp_path / "frames"
    assert main(["view", "--headless", "--frames", "3", "--out", str(out), "--grid", "6",
                 "--set", "material.tau=1e9"]) == 0
    frames = sorted(out.glob("frame_*.png"))
    assert [f.name for f in frames] == ["frame_00000.png", "frame_00001.png", "frame_00002.png"]
    assert (out / "run.mp4").is_file() or (out / "run.gif").is_file()
    last = np.asarray(Image.open(frames[-1])).astype(np.int16)
    is_background = (np.abs(last - background_rgb()) <= 2).all(axis=2)
    assert 0.2 < is_background.mean() < 0.9, "the frame shows the sheet on the background"
    assert main(["view", "--headless", "--frames", "1", "--out", str(out)]) == 2, "refuses a full --out"


@pytest.mark.gl
def test_demo_renders_frames_without_a_display(gl, tmp_path, monkeypatch, capsys):
    from warp_paper.app.cli import main

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    out = tmp_path / "demo"
    assert main(["demo", "--frames", "3", "--out", str(out)]) == 0
    assert len(list(out.glob("frame_*.png"))) == 3
    assert str(out) in capsys.readouterr().out
    (out / "notes.txt").write_text("mine")
    assert main(["demo", "--frames", "2", "--out", str(out)]) == 0, "a demo replaces its own output"
    assert len(list(out.glob("frame_*.png"))) == 2 and (out / "notes.txt").read_text() == "mine"


def test_wire_corners_carry_each_corners_distance_to_the_opposite_side():
    """wire_corners against a float64 point-to-line distance on random triangles (and a
    degenerate one, whose altitudes are 0). The reference takes the same float32-rounded corners;
    float32 arithmetic then bounds the error by a few eps of |e1| |e2| / |side| (the cross
    product's rounding, which a thin triangle divides by a long side) plus eps of the altitude."""
    from warp_paper.viewer.renderer import wire_corners

    eps = float(np.finfo(np.float32).eps)
    rng = np.random.default_rng()
    position = rng.uniform(-1.0, 1.0, (60, 2))
    tris = np.array([rng.choice(60, 3, replace=False) for _ in range(200)] + [[0, 0, 1]])
    rows = wire_corners(position, tris).astype(np.float64).reshape(-1, 3, 3)
    corner = position.astype(np.float32).astype(np.float64)[tris]
    np.testing.assert_array_equal(rows[..., :2], corner)
    e1, e2 = corner[:-1, 1] - corner[:-1, 0], corner[:-1, 2] - corner[:-1, 0]
    twice_area = np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    cross_scale = np.hypot(*e1.T) * np.hypot(*e2.T)
    for k, side in enumerate((corner[:-1, 2] - corner[:-1, 1], e2, e1)):  # opposite corner k
        length = np.hypot(*side.T)
        want = twice_area / length
        bound = 4.0 * eps * (cross_scale / length + want)
        assert np.all(np.abs(rows[:-1, k, 2] - want) <= bound), f"corner {k}"
    assert not rows[-1, :, 2].any(), "a degenerate triangle draws no altitude"


def test_world_glyph_vertices_against_a_float64_reference_on_random_rows():
    from warp_paper.viewer.glyphs import DOUBLE_ARROW, INSTANCE_FLOATS, world_vertices

    rng = np.random.default_rng()
    rows = rng.uniform(-0.2, 0.2, (500, INSTANCE_FLOATS)).astype(np.float32)
    angle = rng.uniform(0.0, 2.0 * np.pi, 500)
    rows[:, 2], rows[:, 3] = np.cos(angle), np.sin(angle)
    rows[:, 4:6] = rng.uniform(1e-4, 1e-2, (500, 2))
    r = rows.astype(np.float64)
    axis = r[:, None, 2:4]
    across = np.stack([-axis[..., 1], axis[..., 0]], axis=-1)
    t = DOUBLE_ARROW.astype(np.float64)[None]
    want = r[:, None, 0:2] + t[..., :1] * r[:, None, 4:5] * axis + t[..., 1:] * r[:, None, 5:6] * across
    out = world_vertices(rows, DOUBLE_ARROW).reshape(500, len(DOUBLE_ARROW), -1)
    np.testing.assert_allclose(out[..., :2], want, rtol=0, atol=1e-7)
    np.testing.assert_array_equal(out[..., 2:], np.repeat(rows[:, None, 6:10], len(DOUBLE_ARROW), axis=1))
