"""CPU launches cut into ranges on host threads (kernels/parallel.py): the ranges cover the launch,
a GPU launch is never cut, and every cut kernel gives the one launch's result: the same bits where
each element writes its own outputs, the float64 NumPy reference's K u and the one launch's sums
to rounding where the ranges accumulate, on one core as on several."""

import numpy as np
import pytest
import reference as ref
import warp as wp
from helpers import analysis, device_mesh

from warp_paper.fem.assembly import apply_stiffness, stiffness_values
from warp_paper.fem.pattern import StiffnessPattern
from warp_paper.kernels import parallel
from warp_paper.model import Material

MATERIAL = Material(E=2.5e3, A=0.3, t=0.1, nu=0.27)


@pytest.fixture
def cut(monkeypatch):
    """Every CPU launch of 8 elements or more cut into ranges (the tests' meshes are small)."""
    monkeypatch.setattr(parallel, "SPLIT_FROM", 8)


@pytest.fixture(params=["threads", "one core"])
def cores(request, monkeypatch):
    """The ranges on the pool's threads, or one after another (a machine with one core)."""
    if request.param == "one core":
        monkeypatch.setattr(parallel, "executor", lambda: None)
    return request.param


def test_ranges_cover_the_launch_and_a_gpu_launch_is_never_cut(device):
    dev = wp.get_device(device)
    for dim in (0, 1, parallel.SPLIT_FROM - 1, parallel.SPLIT_FROM, 10**6 + 3):
        parts = parallel.ranges(dev, dim)
        cut = dev.is_cpu and dim >= parallel.SPLIT_FROM
        assert len(parts) == (parallel.PARTS if cut else 1)
        assert parts[0][0] == 0 and sum(count for _, count in parts) == dim
        assert all(a + n == b for (a, n), (b, _) in zip(parts[:-1], parts[1:]))


def _mesh(rng):
    mesh = ref.random_mesh(rng, "grid", 9)
    u = rng.normal(size=mesh.node_position.shape) * 1e-2
    return mesh, u


@pytest.mark.parametrize("element", ["truss", "cst"])
def test_cut_stiffness_values_and_product_match_one_launch_and_numpy(element, rng, cut, cores, monkeypatch):
    mesh, u = _mesh(rng)
    pos, tri = mesh.node_position, mesh.tri_nodes
    pattern = StiffnessPattern.build(tri, ~(pos[:, 1] <= 1e-9))
    dm = device_mesh("cpu")
    assert len(parallel.ranges(dm.device, len(tri))) == parallel.PARTS
    values = stiffness_values(dm, pos, tri, MATERIAL, element, pattern)
    product = apply_stiffness(dm, pos, tri, MATERIAL, element, u)
    monkeypatch.setattr(parallel, "SPLIT_FROM", 1 << 30)  # one launch
    whole = device_mesh("cpu")
    np.testing.assert_array_equal(values, stiffness_values(whole, pos, tri, MATERIAL, element, pattern))
    single = apply_stiffness(whole, pos, tri, MATERIAL, element, u)
    np.testing.assert_allclose(product, single, rtol=1e-13, atol=1e-13 * np.abs(single).max())
    K = ref.global_stiffness(pos, tri, MATERIAL.E, MATERIAL.A, MATERIAL.t, MATERIAL.nu, element)
    np.testing.assert_allclose(product.ravel(), K @ u.ravel(), rtol=1e-9, atol=1e-9 * np.abs(single).max())


@pytest.mark.parametrize("deterministic", [False, True])
def test_cut_analysis_matches_one_launch(deterministic, rng, cut, cores, monkeypatch):
    """Stresses (and the gather variant's every field) are the one launch's bits; the scatter
    variant's summed fields agree to rounding; the first inverted triangle is the lowest of all
    ranges' (one in the last range is inverted here)."""
    mesh, u = _mesh(rng)
    pos, tri = mesh.node_position, mesh.tri_nodes
    m = len(tri)
    c = int(tri[-1].max())  # a node of the last triangles alone: what it inverts lies in the last range
    a, b = (int(v) for v in tri[-1] if v != c)
    assert np.flatnonzero((tri == c).any(axis=1)).min() >= parallel.ranges(wp.get_device("cpu"), m)[-1][0]
    u[c] = pos[a] + pos[b] - 2 * pos[c]  # moved to its mirror image through the edge's midpoint
    assert len(parallel.ranges(wp.get_device("cpu"), m)) == parallel.PARTS
    cut_result = analysis("cpu").evaluate(pos, tri, u, MATERIAL, "cst", deterministic)
    cut_result.materialize()
    monkeypatch.setattr(parallel, "SPLIT_FROM", 1 << 30)
    whole = analysis("cpu").evaluate(pos, tri, u, MATERIAL, "cst", deterministic)
    whole.materialize()
    assert whole.first_inverted >= 0 and cut_result.first_inverted == whole.first_inverted
    for key in whole.FIELDS:
        got, expected = np.asarray(getattr(cut_result, key)), np.asarray(getattr(whole, key))
        if deterministic or key.startswith("tri_"):
            assert got.tobytes() == expected.tobytes(), key
        else:
            scale = np.abs(expected).max() or 1.0
            np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12 * scale, err_msg=key)


def test_buffers_with_room_are_reused_while_they_fit(device):
    """DeviceBuffers.room: a view of the asked count, the same memory while a growing count fits
    the quarter kept spare, a larger buffer past it (and for another dtype)."""
    buffers = device_mesh(device).buffers
    first = buffers.room("work", 1000, wp.float64)
    assert first.shape == (1000,) and first.dtype == wp.float64
    grown = buffers.room("work", 1200, wp.float64)
    assert grown.shape == (1200,) and grown.ptr == first.ptr  # within the 1250 kept
    beyond = buffers.room("work", 1300, wp.float64)
    assert beyond.shape == (1300,) and beyond.ptr != first.ptr
    assert buffers.room("work", 10, wp.int32).dtype == wp.int32


def test_cut_wrappers_make_their_own_buffers_when_given_none(rng, cut, cores, monkeypatch):
    """The kernel wrappers called without scratch buffers (as bench/bench_kernels.py does): the
    cut K u and scatter analysis make their own and give the one launch's result."""
    from warp_paper.kernels.fem import stiffness
    from warp_paper.kernels.fracture import fused

    mesh, u = _mesh(rng)
    dm = device_mesh("cpu")
    n, m = mesh.node_count, mesh.tri_count
    x = wp.array(mesh.node_position, dtype=dm.vec2, device="cpu")
    ud = wp.array(u, dtype=dm.vec2, device="cpu")
    tri = wp.array(mesh.tri_nodes, dtype=wp.int32, device="cpu")
    params = dm.params(MATERIAL, "cst")

    def run():
        out = wp.zeros(n, dtype=dm.vec2, device="cpu")
        stiffness.apply_stiffness(x, tri, params, ud, out)
        tri_out = [wp.zeros(m, dtype=dm.mat22, device="cpu") for _ in range(3)]
        sums = (wp.zeros(n, dtype=dm.vec2, device="cpu"), wp.zeros(n, dtype=dm.vec2, device="cpu"),
                wp.zeros(n, dtype=dm.mat22, device="cpu"), wp.zeros(n, dtype=dm.mat22, device="cpu"))
        first = wp.full(1, m, dtype=wp.int32, device="cpu")
        fused.eval_tri_analysis(x, tri, ud, params, *tri_out, first, node_sums=sums)
        return [out.numpy().copy()] + [a.numpy().copy() for a in (*tri_out, *sums, first)]

    assert len(parallel.ranges(wp.get_device("cpu"), m)) == parallel.PARTS
    got = run()
    monkeypatch.setattr(parallel, "SPLIT_FROM", 1 << 30)
    expected = run()
    for a, b in zip(got, expected):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * (np.abs(b).max() or 1.0))


def test_host_rows_cover_the_rows_once_on_the_hosts_cores(rng, monkeypatch):
    """host_rows cuts a large pass into ranges that tile its rows (as many as the pool's threads
    and the caller), runs a small one whole, and an elementwise pass gives NumPy's bits."""
    seen = []
    parallel.host_rows(lambda a, b: seen.append((a, b)), 100)
    assert seen == [(0, 100)]
    seen.clear()
    rows = parallel.HOST_SPLIT_FROM + int(rng.integers(1, 1000))
    parallel.host_rows(lambda a, b: seen.append((a, b)), rows)
    pool, workers = parallel.host_executor()
    assert len(seen) == (workers + 1 if pool is not None else 1)
    covered = np.zeros(rows, dtype=np.int64)
    for a, b in seen:
        covered[a:b] += 1
    assert (covered == 1).all()
    x, u = rng.normal(size=(rows, 2)), rng.normal(size=(rows, 2))
    out = np.empty_like(x)
    parallel.host_rows(lambda a, b: np.add(x[a:b], u[a:b], out=out[a:b]), rows)
    np.testing.assert_array_equal(out, x + u)
    monkeypatch.setattr(parallel, "HOST_SPLIT_FROM", 8)
    monkeypatch.setattr(parallel, "host_executor", lambda: (None, 0))  # one core: the pass runs whole
    seen.clear()
    parallel.host_rows(lambda a, b: seen.append((a, b)), 50)
    assert seen == [(0, 50)]


def test_host_rows_raises_a_ranges_error_after_every_range_has_ended(monkeypatch):
    """A pass that raises in one range: the error reaches the caller, and only once every other
    range has run to its end (none still writes the caller's arrays)."""
    import threading
    import time
    from concurrent.futures import ThreadPoolExecutor

    workers = 3
    pool = ThreadPoolExecutor(max_workers=workers)  # the ranges' threads whatever this machine's cores
    monkeypatch.setattr(parallel, "HOST_SPLIT_FROM", 8)
    monkeypatch.setattr(parallel, "host_executor", lambda: (pool, workers))
    done, lock = [], threading.Lock()

    def pass_(a, b):
        if a == 0:
            raise RuntimeError("first range")
        time.sleep(0.05)
        with lock:
            done.append((a, b))

    with pytest.raises(RuntimeError, match="first range"):
        parallel.host_rows(pass_, 100)
    assert len(done) == workers  # every range past the first ended before the error came up
    pool.shutdown()
