"""Noise kernels (kernels/texture/noise.py, docs/method.md section 8): the OpenCL kernel against the NumPy reference,
the turbulence identity, determinism, and the fallback when OpenCL is missing."""

import sys
import warnings

import numpy as np
import pytest

from warp_paper.errors import OpenCLUnavailable
from warp_paper.kernels.texture import noise
from warp_paper.kernels.texture.noise import NoiseSpec, TornMaskSpec

PRECISIONS = [np.float32, np.float64]


def _opencl(dtype):
    try:
        return noise.noise_backend("opencl", dtype)
    except OpenCLUnavailable as e:
        pytest.skip(f"no OpenCL device for {np.dtype(dtype).name}: {e}")


@pytest.fixture(params=PRECISIONS, ids=["float32", "float64"])
def opencl(request):
    return _opencl(request.param)


def _random_spec(rng, kind):
    return NoiseSpec(kind, tuple(rng.uniform(0.2, 8.0, 2)), float(rng.uniform(0.5, 2.0)),
                     int(rng.integers(1, 8)), int(rng.integers(0, 2 ** 31)))


@pytest.mark.parametrize("kind", noise.NOISE_KINDS)
def test_opencl_matches_numpy(opencl, kind, rng):
    points = rng.uniform(-40.0, 40.0, (20000, 2))
    spec = _random_spec(rng, kind)
    # The reference rounds frequency * x in the kernel's precision, then works in float64.
    expected = noise.eval_noise_numpy(points, spec, coord_dtype=opencl.dtype)
    np.testing.assert_allclose(opencl.eval_noise(points, spec), expected, rtol=0, atol=1e-5)


def _mask_spec(rng, kind="turbulence"):
    seed = int(rng.integers(0, 2 ** 31))
    profile = NoiseSpec(kind, float(rng.uniform(2, 20)), 0.004, int(rng.integers(1, 7)), seed)
    fibre = NoiseSpec("turbulence", (80.0, 20.0), 0.001, int(rng.integers(1, 5)), seed)
    return TornMaskSpec(profile, fibre, rows=int(rng.integers(8, 30)), texel=1e-3, fringe=1.5e-3)


@pytest.mark.parametrize("kind", noise.NOISE_KINDS)
def test_torn_mask_opencl_matches_numpy(opencl, kind, rng):
    spec = _mask_spec(rng, kind)
    s = rng.uniform(-2.0, 2.0, 3000)
    row = rng.uniform(0.0, 256.0, 3000)
    expected = noise.eval_torn_mask_numpy(s, row, spec, coord_dtype=opencl.dtype)
    np.testing.assert_allclose(opencl.eval_torn_mask(s, row, spec), expected, rtol=0, atol=1e-5)


@pytest.mark.parametrize("backend", ["numpy", "opencl"])
def test_turbulence_is_the_sum_of_its_octaves(backend, rng):
    impl = noise.noise_backend("numpy") if backend == "numpy" else _opencl(np.float64)
    points = rng.uniform(-10.0, 10.0, (5000, 2))
    f, n, seed = 1.7, 5, 11
    total = impl.eval_noise(points, NoiseSpec("turbulence", f, 1.0, n, seed))
    octaves = [np.abs(impl.eval_noise(points, NoiseSpec("perlin", f * 2 ** i, 1.0, 1, seed))) / 2 ** i
               for i in range(n)]
    np.testing.assert_allclose(total, np.sum(octaves, axis=0), rtol=1e-12, atol=1e-12)


def test_perlin_vanishes_on_the_lattice_and_stays_in_range(rng):
    lattice = rng.integers(-300, 300, (1000, 2)).astype(np.float64)
    spec = NoiseSpec("perlin", 1.0, 1.0, 1, 5)
    np.testing.assert_array_equal(noise.eval_noise_numpy(lattice, spec), 0.0)
    v = noise.eval_noise_numpy(rng.uniform(-50, 50, (200000, 2)), spec)
    assert np.abs(v).max() <= 1.0
    assert np.abs(v).max() > 0.9  # the sqrt(2) scale does reach the bound's neighbourhood


def test_white_noise_is_constant_per_cell_and_uniform(rng):
    spec = NoiseSpec("white", 1.0, 1.0, 1, 3)
    cells = rng.integers(-100, 100, (5000, 2)).astype(np.float64)
    a = noise.eval_noise_numpy(cells + 0.1, spec)
    b = noise.eval_noise_numpy(cells + rng.uniform(0.0, 1.0, cells.shape), spec)
    np.testing.assert_array_equal(a, b)
    v = noise.eval_noise_numpy(rng.uniform(0, 256, (50000, 2)), spec)
    assert v.min() >= -1.0 and v.max() < 1.0
    assert abs(v.mean()) < 0.02


def test_permutation_table_is_a_doubled_permutation():
    table = noise.permutation_table(1234)
    assert table.shape == (512,) and table.dtype == np.int32
    np.testing.assert_array_equal(np.sort(table[:256]), np.arange(256))
    np.testing.assert_array_equal(table[:256], table[256:])


@pytest.mark.parametrize("backend", ["numpy", "opencl"])
def test_fixed_seed_is_deterministic(backend, rng):
    make = (lambda: noise.NumpyNoise()) if backend == "numpy" else (lambda: noise.OpenCLNoise(np.float32))
    if backend == "opencl":
        _opencl(np.float32)
    points = rng.uniform(-20, 20, (4000, 2))
    spec = NoiseSpec("turbulence", 2.0, 1.0, 4, 77)
    first = make().eval_noise(points, spec)
    np.testing.assert_array_equal(make().eval_noise(points, spec), first)
    other = make().eval_noise(points, NoiseSpec("turbulence", 2.0, 1.0, 4, 78))
    assert np.abs(other - first).max() > 0.1

def test_permutation_table_is_pinned():
    # SplitMix64 + Fisher-Yates in Python integers: the textures of a seed never change with the
    # NumPy version or the platform.
    assert noise.permutation_table(0)[:8].tolist() == [99, 179, 124, 78, 196, 203, 221, 113]


def test_program_is_built_once_per_context_and_precision(monkeypatch):
    import pyopencl

    _opencl(np.float32)
    built = []
    real_program = pyopencl.Program
    monkeypatch.setattr(pyopencl, "Program", lambda *a, **k: built.append(a) or real_program(*a, **k))
    a, b = noise.OpenCLNoise(np.float32), noise.OpenCLNoise(np.float32)
    assert built == [] and a.context is b.context
    assert (a.context.int_ptr, False) in noise.PROGRAMS


def test_without_pyopencl_the_numpy_fallback_warns_once(monkeypatch):
    monkeypatch.setitem(sys.modules, "pyopencl", None)
    noise.forget_backends()
    try:
        with pytest.raises(OpenCLUnavailable, match="pyopencl is not installed"):
            noise.noise_backend("opencl")
        with pytest.warns(RuntimeWarning, match="falls back to NumPy"):
            first = noise.noise_backend()
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            second = noise.noise_backend()
        assert isinstance(first, noise.NumpyNoise) and isinstance(second, noise.NumpyNoise)
    finally:
        noise.forget_backends()


@pytest.mark.parametrize("bad, match", [
    (dict(kind="simplex"), "kind"),
    (dict(frequency=0.0), "frequency"),
    (dict(frequency=(1.0, -2.0)), "frequency"),
    (dict(octaves=0), "octaves"),
    (dict(seed=1.5), "seed"),
])
def test_bad_noise_spec_is_rejected(bad, match):
    with pytest.raises(ValueError, match=match):
        NoiseSpec(**bad)


def test_bad_points_are_rejected():
    with pytest.raises(ValueError, match="shape"):
        noise.eval_noise_numpy(np.zeros((4, 3)), NoiseSpec())
    with pytest.raises(ValueError, match="non-finite"):
        noise.eval_noise_numpy(np.array([[0.0, np.nan]]), NoiseSpec())
