"""Torn-edge mask atlas (warp_paper/texture/atlas.py, docs/method.md section 8): matching halves, octave choice,
incremental updates, and the torn edge's independence of the mesh."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from warp_paper.errors import OpenCLUnavailable
from warp_paper.kernels.texture import noise
from warp_paper.model import CrackEdges
from warp_paper.texture.atlas import TornEdgeAtlas, TornEdgeStyle, octaves_for
from warp_paper.texture.crack_geometry import StripMesh, crack_strips
from warp_paper.texture.figures import figure_noise, figure_prescribed_cut, straight_tear


@pytest.fixture(scope="module")
def opencl():
    try:
        return noise.noise_backend("opencl")
    except OpenCLUnavailable as e:
        pytest.skip(f"no OpenCL device: {e}")


STYLE = TornEdgeStyle(texel_world_size=2e-3, frequency=6.0, amplitude=0.01, fibre_amplitude=0.003,
                      fibre_frequency=(60.0, 15.0), seed=3)


def _probe(crack, side, s, o) -> StripMesh:
    """A vertex-only 'strip' that asks the atlas for (s, o) on one side of a crack."""
    n = s.size
    return StripMesh(np.zeros((n, 2)), np.stack([s, o], axis=1), np.full(n, side, np.int8),
                     np.full(n, crack, np.int32), np.zeros((0, 3), np.int32), 0)


def _chain(crack: int, s: np.ndarray) -> CrackEdges:
    """Paired crack edges along arc lengths s (no mesh needed by the atlas)."""
    k = s.size - 1
    plus = np.stack([s[:-1], s[1:]], axis=1)
    nodes = np.arange(2 * k * 2, dtype=np.int32).reshape(2 * k, 2)
    return CrackEdges(nodes, np.concatenate([np.arange(k, 2 * k), np.arange(k)]).astype(np.int32),
                      np.full(2 * k, crack, np.int32), np.concatenate([plus, plus[:, ::-1]]))


def _merge(*parts: CrackEdges) -> CrackEdges:
    return CrackEdges(*(np.concatenate([getattr(p, f) for p in parts]) for f in ("nodes", "partner", "crack", "arc")))


def test_octaves_for_keeps_octaves_down_to_two_texels():
    # Octave i has wavelength 1 / (f 2^i): at f = 10 /m and 1 mm texels, 0.1 m down to 3.1 mm.
    assert octaves_for(1e-3, 10.0) == 6
    assert octaves_for(1e-3, 1.0 / 2e-3) == 1  # the base wavelength is already two texels
    assert octaves_for(1e-3, 1e4) == 1
    assert octaves_for(1e-9, 1.0, max_octaves=12) == 12


@given(st.floats(1e-5, 1e-1), st.floats(0.1, 1e3))
def test_octave_choice_is_nyquist_limited(texel, frequency):
    n = octaves_for(texel, frequency, max_octaves=40)
    finest = 1.0 / (frequency * 2 ** (n - 1))
    if n > 1:
        assert finest >= 2 * texel * (1 - 1e-9)
    assert finest / 2 < 2 * texel * (1 + 1e-9)  # one more octave would alias


def test_style_octaves_follow_the_texel_unless_given():
    fine, coarse = (TornEdgeStyle(texel_world_size=t, frequency=10.0) for t in (2.5e-4, 4e-3))
    assert fine.mask_spec.profile.octaves == octaves_for(2.5e-4, 10.0) == 8
    assert coarse.mask_spec.profile.octaves == octaves_for(4e-3, 10.0) == 4
    assert TornEdgeStyle(texel_world_size=2.5e-4, octaves=3).mask_spec.profile.octaves == 3


@pytest.mark.parametrize("kind", noise.NOISE_KINDS)
def test_halves_are_complementary_at_every_material_point(kind, opencl, rng):
    style = TornEdgeStyle(texel_world_size=2e-3, noise=kind, frequency=6.0, amplitude=0.01, seed=9)
    atlas = TornEdgeAtlas(style, opencl)
    atlas.update(_merge(_chain(0, np.linspace(-0.3, 0.4, 15)), _chain(5, np.linspace(0.0, 0.9, 30))))
    for crack, (lo, hi) in ((0, (-0.3, 0.4)), (5, (0.0, 0.9))):
        s = rng.uniform(lo, hi, 4000)
        o = rng.uniform(-style.half_width, style.half_width, 4000)
        plus = atlas.sample(atlas.texcoord(_probe(crack, 1, s, o)))
        minus = atlas.sample(atlas.texcoord(_probe(crack, -1, s, -o)))
        np.testing.assert_allclose(plus + minus, 1.0, atol=1e-6)
        assert plus.min() == 0.0 and plus.max() == 1.0
    # Texel by texel: side -'s band is side +'s complement, mirrored across the edge.
    rows = atlas.band_rows
    for k, (lo, hi) in enumerate(atlas.valid):
        band = atlas.mask[k * 2 * rows:(k + 1) * 2 * rows, lo:hi]
        np.testing.assert_allclose(band[:rows] + band[rows:][::-1], 1.0, atol=1e-6)


@pytest.mark.parametrize("kind", noise.NOISE_KINDS)
def test_strip_edges_are_fully_paper_or_fully_background(kind, opencl):
    style = TornEdgeStyle(texel_world_size=1e-3, noise=kind, frequency=8.0, amplitude=0.006, fibre_amplitude=0.002)
    atlas = TornEdgeAtlas(style, opencl)
    atlas.update(_chain(2, np.linspace(0.0, 0.8, 9)))
    lo, hi = atlas.valid[0]
    plus = atlas.mask[1:1 + style.rows, lo:hi]
    assert (plus[0] == 1.0).all() and (plus[-1] == 0.0).all()  # deep in the paper / far in the gap


def test_numpy_and_opencl_atlases_agree(opencl):
    edges = _merge(_chain(0, np.linspace(0.0, 1.0, 20)), _chain(1, np.linspace(-0.5, 0.2, 9)))
    a, b = TornEdgeAtlas(STYLE, noise.NumpyNoise()), TornEdgeAtlas(STYLE, opencl)
    a.update(edges)
    b.update(edges)
    np.testing.assert_array_equal(a.origin, b.origin)
    np.testing.assert_allclose(a.mask, b.mask, rtol=0, atol=1e-5)


def test_fixed_seed_gives_the_same_atlas(opencl):
    edges = _chain(0, np.linspace(0.0, 1.0, 20))
    first, again = TornEdgeAtlas(STYLE, opencl), TornEdgeAtlas(STYLE, opencl)
    other = TornEdgeAtlas(TornEdgeStyle(**{**_style_args(STYLE), "seed": 4}), opencl)
    for atlas in (first, again, other):
        atlas.update(edges)
    np.testing.assert_array_equal(first.mask, again.mask)
    assert np.abs(first.mask - other.mask).max() == 1.0


def _style_args(style):
    names = ("texel_world_size", "noise", "frequency", "amplitude", "octaves", "fibre_amplitude",
             "fibre_frequency", "fibre_octaves", "fringe_texels", "seed")
    return {n: getattr(style, n) for n in names}


def test_growth_recomputes_only_the_new_columns(opencl, rng):
    """Cracks growing one edge per event, at both ends (arc lengths signed from the start node,
    as the rebuild makes them), end with the atlas a fresh one builds, and each event rewrites
    only the columns its new edges cover."""
    h, t = 0.03, STYLE.texel_world_size
    grown = TornEdgeAtlas(STYLE, opencl)
    s0 = np.array([0.0, h])
    s1 = np.array([0.2, 0.2 + h])
    replaced = 0
    for step in range(40):
        shape, origin = grown.mask.shape, grown.origin.copy()
        rects = grown.update(_merge(_chain(0, s0), _chain(1, s1)))
        if step > 0 and grown.mask.shape == shape:
            assert all(r.row1 - r.row0 == grown.slot_rows for r in rects)
            if (grown.origin == origin).all():
                # One new edge per crack: its columns plus the padding column.
                assert sum(r.col1 - r.col0 for r in rects) <= 2 * (np.ceil(h / t) + 2)
            else:
                replaced += 1  # a crack outgrew its place and was re-centred
        s0 = np.append(s0, s0[-1] + h) if step % 3 else np.insert(s0, 0, s0[0] - h)
        s1 = np.append(s1, s1[-1] + h)
    assert replaced <= 2
    final = _merge(_chain(0, s0), _chain(1, s1))
    grown.update(final)
    fresh = TornEdgeAtlas(STYLE, opencl)
    fresh.update(final)
    for crack, s_range in ((0, (s0[0], s0[-1])), (1, (s1[0], s1[-1]))):
        g, f = grown.slot_of_crack[crack], fresh.slot_of_crack[crack]
        # Texel for texel at the same arc length, wherever each atlas placed the crack.
        lo, hi = fresh.valid[f] + fresh.origin[f]
        np.testing.assert_array_equal(_texels(grown, g, lo, hi), _texels(fresh, f, lo, hi))
        s = rng.uniform(*s_range, 3000)
        o = rng.uniform(-STYLE.half_width, STYLE.half_width, 3000)
        for side in (1, -1):
            probe = _probe(crack, side, s, o)
            np.testing.assert_allclose(grown.sample(grown.texcoord(probe)), fresh.sample(fresh.texcoord(probe)),
                                       atol=1e-9)


def _texels(atlas, slot, lo, hi):
    """Slot's texels of absolute columns [lo, hi) (column index plus origin)."""
    rows = slice(slot * atlas.slot_rows, (slot + 1) * atlas.slot_rows)
    return atlas.mask[rows, lo - atlas.origin[slot]:hi - atlas.origin[slot]]


def test_a_crack_longer_than_the_atlas_widens_it(opencl):
    atlas = TornEdgeAtlas(STYLE, opencl, width=64)
    atlas.update(_chain(0, np.linspace(0.0, 0.1, 3)))
    rects = atlas.update(_chain(0, np.linspace(0.0, 0.5, 11)))
    assert atlas.width == 256 and rects[0].col1 == 256 and rects[0].row1 == atlas.mask.shape[0]
    with pytest.raises(ValueError, match="max_width"):
        TornEdgeAtlas(STYLE, opencl, width=64, max_width=128).update(_chain(0, np.linspace(0.0, 0.5, 11)))


def test_texcoord_needs_an_updated_crack(opencl):
    atlas = TornEdgeAtlas(STYLE, opencl)
    atlas.update(_chain(0, np.linspace(0.0, 0.2, 3)))
    with pytest.raises(ValueError, match="crack 7 is not in the atlas"):
        atlas.texcoord(_probe(7, 1, np.zeros(2), np.zeros(2)))


def test_strip_texcoords_land_inside_their_band(opencl):
    model, drawn = straight_tear(8, (0.0, 0.0), (1.0, 1.0), opening=0.05)
    atlas = TornEdgeAtlas(STYLE, opencl)
    atlas.update(model.crack_edges)
    strips = crack_strips(model.crack_edges, drawn, STYLE.half_width)
    tc = atlas.texcoord(strips)
    # Rows relative to the vertex's band: strip edges fall on the guard rows' inner borders, so
    # bilinear filtering never reads the other band.
    row = tc[:, 1] * atlas.mask.shape[0] - np.where(strips.vertex_side > 0, 0, atlas.band_rows)
    expected = 1 + (strips.vertex_uv[:, 1] + STYLE.half_width) / STYLE.texel_world_size
    np.testing.assert_allclose(row, expected, atol=1e-3)
    assert row.min() == pytest.approx(1, abs=1e-3) and row.max() == pytest.approx(1 + STYLE.rows, abs=1e-3)
    col = tc[:, 0] * atlas.width
    assert (col >= atlas.valid[0, 0]).all() and (col <= atlas.valid[0, 1]).all()


def test_torn_edge_roughness_does_not_depend_on_the_mesh(tmp_path):
    """docs/method.md section 8: the same tear, drawn from an 8 x 8 and a 24 x 24 grid (bent by the same smooth
    field, so the coarse crack is visibly polygonal), rendered at one texel per pixel: the RMS
    deviation of the torn boundary from the drawn crack and the slope of its power spectrum agree
    within 10 %."""
    tear = dict(start=(0.0, 0.0), end=(1.0, 1.0), opening=0.08, warp=0.06)
    result = figure_prescribed_cut(tmp_path, straight_tear(8, **tear), straight_tear(24, **tear))
    print({k: result[k] for k in ("coarse", "fine", "rms_rel_diff", "slope_rel_diff")})
    assert result["coarse"]["triangles"] == 98 and result["fine"]["triangles"] == 1058
    assert result["rms_rel_diff"] <= 0.10 and result["slope_rel_diff"] <= 0.10
    # The measure sees the texture: millimetres of roughness, a red (falling) spectrum.
    assert 1e-3 < result["fine"]["rms"] < 2e-2 and result["fine"]["slope"] < -1.0
    assert (tmp_path / "prescribed_cut.png").exists()


def test_figure_noise_writes_one_panel_per_noise(tmp_path):
    from PIL import Image

    paths = figure_noise(tmp_path)
    assert [p.name for p in paths] == ["noise_perlin.png", "noise_white.png", "noise_turbulence_n_1.png",
                                       "noise_turbulence_n_3.png", "noise_turbulence_n_5.png",
                                       "noise_turbulence_auto_n_fibres.png", "noise.png"]
    panels = [np.asarray(Image.open(p)) for p in paths[:-1]]
    assert all(p.shape == panels[0].shape for p in panels)
    assert min(np.abs(a.astype(int) - b).mean() for i, a in enumerate(panels) for b in panels[i + 1:]) > 0.5


@pytest.mark.parametrize("end", [(1.0, 1.0), (4 / 7, 4 / 7)], ids=["through", "tip"])
def test_a_closed_tear_renders_as_whole_paper(end, opencl):
    """The halves fit: with the crack closed, erasing one side's torn-off paper and adding the
    other side's leaves full coverage at every pixel of the sheet (no seam, no gap)."""
    from warp_paper.texture.figures import Frame, render_tear

    model, drawn = straight_tear(8, (0.0, 0.0), end, opening=0.0)
    frame = Frame(-0.05, 1.05, STYLE.texel_world_size, (550, 550))
    coverage = render_tear(model, drawn, STYLE, frame, opencl).coverage
    centre = np.stack(np.meshgrid(np.arange(550) + 0.5, np.arange(550) + 0.5), axis=-1) * STYLE.texel_world_size
    x, y = centre[..., 0] - 0.05, 1.05 - centre[..., 1]
    inside = (np.minimum(x, y) > 2 * STYLE.half_width) & (np.maximum(x, y) < 1 - 2 * STYLE.half_width)
    np.testing.assert_allclose(coverage[inside], 1.0, atol=1e-6)
