"""warp-amg: the matrix-free product against the NumPy reference, the V-cycle's symmetry, the
solve against CHOLMOD, the hierarchy kept through rebuilds, failures named."""

from dataclasses import replace

import numpy as np
import pytest
import reference as ref
import warp as wp
from helpers import PAPER_CRITERION, PAPER_PULL_APART, analysis, device_mesh, linear_system, make_scenario

from warp_paper import Material
from warp_paper.errors import InputError, SingularSystemError
from warp_paper.fem.assembly import apply_stiffness
from warp_paper.fem.pattern import StiffnessPattern
from warp_paper.kernels.fem.material import make_material_params
from warp_paper.kernels.solvers import krylov
from warp_paper.kernels.solvers.krylov import Product
from warp_paper.simulation import RunConfig, Simulator
from warp_paper.simulation.config import GPU_SOLVER_FROM, SKSPARSE_FROM
from warp_paper.simulation.simulator import default_solver
from warp_paper.solvers import CholmodSolver, SolverConfig, WarpAMGSolver
from warp_paper.solvers.cholmod_update import available as sksparse_available

MATERIAL = Material(E=3.0e9, A=1.0e-6, t=1.0e-4, nu=0.3, tau=1e30)
KEEP = SolverConfig(amg_resetup_after=10**9)
"""The hierarchy kept through every rebuild (for the tests of what follows a rebuild)."""


def _system(rng, device, n=20, element="truss", kind="grid", rhs=None):
    """A random mesh held at its bottom, and the system of a random reduced right-hand side on it
    (or of ``rhs``)."""
    mesh = ref.random_mesh(rng, kind, n)
    pos = mesh.node_position
    fixed = pos[:, 1] <= pos[:, 1].min() + 1e-9
    pattern = StiffnessPattern.build(mesh.tri_nodes, ~fixed)
    rhs = rng.normal(size=pattern.free_count) if rhs is None else rhs
    return mesh, linear_system(device_mesh(device), pattern, pos, mesh.tri_nodes, MATERIAL, element, rhs=rhs)


def _amg(system, **options):
    """warp-amg on the system's device with the [solver] table's amg_ options ``options``."""
    return WarpAMGSolver(system.mesh.device, SolverConfig(**{f"amg_{k}": v for k, v in options.items()}))


def _cholmod(system):
    return system.pattern.reduce(CholmodSolver(system.mesh.device).solve(system).node_displacement)


def _reduced(system, solver):
    return system.pattern.reduce(solver.solve(system).node_displacement)


@pytest.mark.parametrize("element", ["truss", "cst"])
@pytest.mark.parametrize("kind", ["grid", "equilateral", "polygon"])
def test_matrix_free_product_matches_the_reference(device, element, kind, rng):
    mesh, system = _system(rng, device, n=6, element=element, kind=kind)
    pattern, dm = system.pattern, system.mesh
    pos, tri = mesh.node_position, mesh.tri_nodes
    K = ref.global_stiffness(pos, tri, MATERIAL.E, MATERIAL.A, MATERIAL.t, MATERIAL.nu, element)
    mask = (pattern.dof_free >= 0).astype(np.int32)
    m = mask.astype(bool)
    full = np.where(m[:, None] & m[None, :], K, 0.0) + np.diag((~m).astype(float))  # blockdiag(K_ff, I)
    v, b, w = (rng.normal(size=2 * len(pos)) for _ in range(3))
    dev = lambda a: wp.array(a, dtype=wp.float64, device=device)  # noqa: E731
    offset, corners = dm.corners(tri, len(pos)).arrays()
    args = (wp.array(pos, dtype=krylov.vec2d, device=device), dm.triangles(tri),
            make_material_params(wp.float64, MATERIAL.E, MATERIAL.A, MATERIAL.t, MATERIAL.nu, element),
            offset, corners, wp.array(mask, dtype=wp.int32, device=device))
    Av = full @ v
    expected = {Product.MULTIPLY: Av, Product.RESIDUAL: b - Av, Product.SWEEP: v + w * (b - Av), Product.ADD: b + Av}
    for mode, want in expected.items():
        out = wp.zeros(2 * len(pos), dtype=wp.float64, device=device)
        krylov.fine_apply(*args, dev(v), dev(b), dev(w), mode, out)
        np.testing.assert_allclose(out.numpy(), want, rtol=1e-9, atol=1e-9 * np.abs(want).max())
    diag = wp.zeros(2 * len(pos), dtype=wp.float64, device=device)
    krylov.fine_diagonal(*args, 0.5, diag)
    np.testing.assert_allclose(diag.numpy(), 0.5 / np.diag(full), rtol=1e-9)


def test_csr_dot_and_cg_kernels_match_numpy(device, rng):
    import scipy.sparse as sp

    A = sp.random(300, 200, density=0.05, random_state=np.random.RandomState(1), format="csr")
    v, b, w = rng.normal(size=200), rng.normal(size=300), rng.normal(size=300)
    dev = lambda a: wp.array(a, dtype=wp.float64, device=device)  # noqa: E731
    csr = (wp.array(A.indptr.astype(np.int32), dtype=wp.int32, device=device),
           wp.array(A.indices.astype(np.int32), dtype=wp.int32, device=device), dev(A.data))
    Av = A @ v
    for lanes in (False, True):  # a thread per row, a block of lanes per row
        for mode, want in ((Product.MULTIPLY, Av), (Product.RESIDUAL, b - Av), (Product.ADD, b + Av)):
            out = wp.zeros(300, dtype=wp.float64, device=device)
            krylov.csr_apply(*csr, dev(v), dev(b), dev(w), mode, out, lanes=lanes)
            np.testing.assert_allclose(out.numpy(), want, rtol=1e-12, atol=1e-12)
    S = sp.random(300, 300, density=0.05, random_state=np.random.RandomState(2), format="csr")  # square: mode 2
    sq = (wp.array(S.indptr.astype(np.int32), dtype=wp.int32, device=device),
          wp.array(S.indices.astype(np.int32), dtype=wp.int32, device=device), dev(S.data))
    x = rng.normal(size=300)
    for lanes in (False, True):
        out = wp.zeros(300, dtype=wp.float64, device=device)
        krylov.csr_apply(*sq, dev(x), dev(b), dev(w), Product.SWEEP, out, lanes=lanes)
        np.testing.assert_allclose(out.numpy(), x + w * (b - S @ x), rtol=1e-12, atol=1e-12)
    n = 1000 + krylov.CHUNK // 3  # not a multiple of the chunk
    a, c = rng.normal(size=n), rng.normal(size=n)
    s = wp.zeros(1, dtype=wp.float64, device=device)
    krylov.dot(dev(a), dev(c), s)
    np.testing.assert_allclose(s.numpy()[0], a @ c, rtol=1e-12)
    x, r, p, ap = dev(a), dev(c), dev(a[::-1].copy()), dev(c[::-1].copy())
    rz, pap, rr = dev([2.0]), dev([4.0]), wp.zeros(1, dtype=wp.float64, device=device)
    krylov.cg_step(x, r, p, ap, rz, pap, rr)
    r_want = c - 0.5 * c[::-1]
    np.testing.assert_allclose(x.numpy(), a + 0.5 * a[::-1], rtol=1e-12)
    np.testing.assert_allclose(rr.numpy()[0], r_want @ r_want, rtol=1e-12)


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
@pytest.mark.parametrize("layout", ["sell", "lanes", "csr"])
def test_device_matrix_products_match_numpy(device, layout, dtype, rng):
    import scipy.sparse as sp

    # Row lengths from 0 to ~60 (empty rows, a last slice partly filled): 203 rows, 150 columns.
    lengths = rng.integers(0, 60, size=203)
    lengths[[0, 40, 202]] = 0
    rows = np.repeat(np.arange(203), lengths)
    cols = np.concatenate([rng.choice(150, size=k, replace=False) for k in lengths])
    A = sp.csr_matrix((rng.normal(size=rows.shape[0]), (rows, cols)), shape=(203, 150))
    stored = A.copy()
    stored.data = stored.data.astype(dtype).astype(np.float64)  # the values as the device holds them
    dev = lambda a: wp.array(a, dtype=wp.float64, device=device)  # noqa: E731
    M = krylov.DeviceMatrix(A, device, dtype=dtype, layout=layout)
    assert M.layout == layout and M.nnz == A.nnz and M.stored >= A.nnz
    v, b, w = rng.normal(size=150), rng.normal(size=203), rng.normal(size=203)
    Av = stored @ v
    for mode, want in ((Product.MULTIPLY, Av), (Product.RESIDUAL, b - Av), (Product.ADD, b + Av)):
        out = wp.zeros(203, dtype=wp.float64, device=device)
        M.apply(dev(v), dev(b), dev(w), mode, out)
        np.testing.assert_allclose(out.numpy(), want, rtol=1e-12, atol=1e-12 * np.abs(want).max())
    S = (A[:, :150].T @ A[:, :150]).tocsr()  # square: the Jacobi-sweep mode
    square = krylov.DeviceMatrix(S, device, dtype=dtype, layout=layout)
    S.data = S.data.astype(dtype).astype(np.float64)
    x, b, w = rng.normal(size=150), rng.normal(size=150), rng.normal(size=150)
    out = wp.zeros(150, dtype=wp.float64, device=device)
    square.apply(dev(x), dev(b), dev(w), Product.SWEEP, out)
    want = x + w * (b - S @ x)
    np.testing.assert_allclose(out.numpy(), want, rtol=1e-12, atol=1e-12 * np.abs(want).max())


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_compressed_rows_add_the_product_into_the_output(device, dtype, rng):
    import scipy.sparse as sp

    # 5000 rows, 37 of them nonempty: the restriction of a rebuild's appended DOFs
    rows = rng.choice(5000, size=37, replace=False)
    P = sp.random(37, 60, density=0.3, random_state=np.random.RandomState(4), format="coo")
    A = sp.csr_matrix((P.data, (rows[P.row], P.col)), shape=(5000, 60))
    stored = A.copy()
    stored.data = stored.data.astype(dtype).astype(np.float64)
    M = krylov.DeviceMatrix(A, device, dtype=dtype, layout="rows")
    assert M.rows.shape[0] == len(np.unique(rows[P.row])) and M.nnz == A.nnz
    v, b = rng.normal(size=60), rng.normal(size=5000)
    out = wp.array(b, dtype=wp.float64, device=device)
    M.apply(wp.array(v, dtype=wp.float64, device=device), out, out, Product.ADD, out)
    want = b + stored @ v
    np.testing.assert_allclose(out.numpy(), want, rtol=1e-12, atol=1e-12 * np.abs(want).max())
    other = wp.zeros(5000, dtype=wp.float64, device=device)
    for mode, target in ((Product.MULTIPLY, out), (Product.ADD, other)):
        with pytest.raises(ValueError, match="only adds"):
            M.apply(out, out, out, mode, target)


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_transpose_rows_is_the_compressed_transpose_made_from_the_entries(device, dtype, rng):
    import scipy.sparse as sp

    # 9 appended rows over 4000 coarse DOFs (a rebuild's P_ext), one of them empty (an unsolved DOF)
    P = sp.random(9, 4000, density=0.006, random_state=np.random.RandomState(5), format="csr")
    P = sp.csr_matrix(P.multiply(np.arange(9)[:, None] != 4))
    P.eliminate_zeros()  # row 4 holds no entry, as diags(tail) @ ext leaves the unsolved DOFs' rows
    assert P.indptr[5] == P.indptr[4]
    M = krylov.DeviceMatrix.transpose_rows(P, device, dtype=dtype)
    want = krylov.DeviceMatrix(P.T, device, dtype=dtype, layout="rows")
    assert M.shape == (4000, 9) and M.layout == "rows" and M.nnz == want.nnz == P.nnz
    for name in ("rows", "ptr", "indices", "data"):
        np.testing.assert_array_equal(getattr(M, name).numpy(), getattr(want, name).numpy())
    v, b = rng.normal(size=9), rng.normal(size=4000)
    out = wp.array(b, dtype=wp.float64, device=device)
    M.apply(wp.array(v, dtype=wp.float64, device=device), out, out, Product.ADD, out)
    stored = P.T.tocsr()
    stored.data = stored.data.astype(dtype).astype(np.float64)
    np.testing.assert_allclose(out.numpy(), b + stored @ v, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("lanes", [None, 0, 32, 64])
def test_dense_product_matches_numpy_with_lanes_or_a_thread_per_row(device, lanes, rng):
    # 855 rows: the coarsest level PyAMG leaves at grid 100; 7 rows: fewer than a block's lanes
    for n in (855, 7):
        a, v = rng.normal(size=(n, n)), rng.normal(size=n)
        out = wp.zeros(n, dtype=wp.float64, device=device)
        krylov.dense_apply(wp.array(a, dtype=wp.float64, device=device), wp.array(v, dtype=wp.float64, device=device),
                           out, lanes=lanes)
        want = a @ v
        np.testing.assert_allclose(out.numpy(), want, rtol=1e-12, atol=1e-12 * np.abs(want).max())


def test_sell_layout_places_each_entry_column_major_in_its_slice(rng):
    import scipy.sparse as sp

    A = sp.random(70, 40, density=0.2, random_state=np.random.RandomState(3), format="csr")
    start, indices, data = krylov.sell_layout(A.indptr, A.indices, A.data)
    C = krylov.SLICE
    width = [max(np.diff(A.indptr)[s * C:(s + 1) * C]) for s in range(3)]
    np.testing.assert_array_equal(start, np.concatenate([[0], np.cumsum(np.array(width) * C)]))
    for r in (0, 33, 69):
        s = r // C
        for k in range(A.indptr[r + 1] - A.indptr[r]):
            at = start[s] + k * C + r % C
            assert indices[at] == A.indices[A.indptr[r] + k] and data[at] == A.data[A.indptr[r] + k]
    assert np.count_nonzero(data) == A.nnz and data.sum() == pytest.approx(A.data.sum())
    empty = krylov.sell_layout(np.zeros(1, np.int64), np.zeros(0, np.int32), np.zeros(0))
    assert [a.shape[0] for a in empty] == [1, 0, 0]
    with pytest.raises(ValueError, match="layout must be one of sell, lanes, csr, rows"):
        krylov.DeviceMatrix(A, "cpu", layout="dense")
    assert krylov.DeviceMatrix(A, "cpu").layout == "sell"  # the CPU: always sliced ELL


def test_default_layout_gives_lanes_to_small_levels_of_long_rows_on_a_gpu():
    small, long = krylov.LANES_BELOW_ROWS // 4, krylov.LANES_FROM
    assert krylov.default_layout(small, long * small, gpu=True) == "lanes"
    assert krylov.default_layout(small, (long - 1) * small, gpu=True) == "sell"  # short rows
    assert krylov.default_layout(4 * small, 100 * 4 * small, gpu=True) == "sell"  # enough rows for a thread each
    assert krylov.default_layout(small, long * small, gpu=False) == "sell"


@pytest.mark.parametrize("element", ["truss", "cst"])
@pytest.mark.parametrize("n", [4, 24])
def test_solve_matches_cholmod(device, element, n, rng):
    mesh, system = _system(rng, device, n=n, element=element)
    expected = _cholmod(system)
    solver = _amg(system, rtol=1e-11)
    x = _reduced(system, solver)
    np.testing.assert_allclose(x, expected, rtol=1e-8, atol=1e-8 * np.abs(expected).max())
    assert solver.stats.setups == 1 and solver.stats.last_residual <= 1e-11
    assert (len(solver.stats.level_sizes) > 1) == (n == 24)  # n = 4 is a single (dense) level
    # A second, nearby right-hand side starts from the first solution: fewer iterations.
    first, kept = solver.stats.last_iterations, x.copy()
    solver.solve(replace(system, node_load=system.node_load * 1.001))
    np.testing.assert_array_equal(x, kept)  # a returned solution is the caller's: later solves leave it
    again = solver.stats.last_iterations  # counted in steps of check_every on a GPU
    assert solver.stats.setups == 1 and (again < first or again <= solver.cg.settings.check_every)


def test_full_solve_equals_the_reduced_one_expanded(device, rng):
    """Without prescribed displacements the (N, 2) load goes to the device whole (the load on fixed
    DOFs ignored) and the solution comes back over every DOF: the reduced solve's solution at the
    solved DOFs, exactly 0 at the others."""
    mesh, system = _system(rng, device, n=24)
    pattern = system.pattern
    load = rng.normal(size=(pattern.node_count, 2))  # nonzero on the fixed nodes too
    full_system = replace(system, node_load=load)
    # Any prescribed displacement takes the reduced path; zero ones leave the system the same.
    reduced_system = replace(full_system, prescribed=np.zeros_like(load))
    reduced = pattern.reduce(_amg(system, rtol=1e-11).solve(reduced_system).node_displacement)
    result = _amg(system, rtol=1e-11).solve(full_system)
    full = result.node_displacement
    assert full.shape == (pattern.node_count, 2) and result.device_displacement is not None
    np.testing.assert_array_equal(full.reshape(-1)[~pattern.solved], 0.0)
    np.testing.assert_allclose(full.reshape(-1)[pattern.solved], reduced, rtol=1e-9,
                               atol=1e-9 * np.abs(reduced).max())
    solver = _amg(system)
    only_fixed = np.where(pattern.solved.reshape(-1, 2), 0.0, 1.0)  # loads nothing that is solved
    np.testing.assert_array_equal(solver.solve(replace(system, node_load=only_fixed)).node_displacement, 0.0)
    assert solver.stats.last_iterations == 0
    # That solve took no iteration, so it set no baseline for the re-set-up rule: the next two
    # solves (about 20 iterations, then fewer) keep the first hierarchy.
    for factor in (1.0, 1.001, 1.0):
        solver.solve(replace(system, node_load=load * factor))
    assert solver.stats.setups == 1
    with pytest.raises(ValueError, match="load"):
        solver.solve(replace(system, node_load=load[:-1]))


def test_a_zero_load_keeps_the_warm_start_and_sets_nothing_up(rng):
    mesh, system = _system(rng, "cpu", n=24)
    load = rng.normal(size=(system.pattern.node_count, 2))
    zero = np.zeros_like(load)
    solver, plain = _amg(system), _amg(system)
    np.testing.assert_array_equal(solver.solve(replace(system, node_load=zero)).node_displacement, 0.0)
    assert solver.stats.setups == 0  # nothing to solve: no hierarchy either
    for s in (solver, plain):
        np.random.seed(0)  # PyAMG's spectral radius estimate starts from a random vector
        s.solve(replace(system, node_load=load))
    solver.solve(replace(system, node_load=zero))  # e.g. a drag released on an unloaded sheet
    got, want = (s.solve(replace(system, node_load=load * 1.001)).node_displacement for s in (solver, plain))
    np.testing.assert_array_equal(got, want)  # the same warm start, so the same iterations
    assert solver.stats.last_iterations == plain.stats.last_iterations


def test_cg_graph_is_replayed_until_a_rebuild_and_then_recaptured_without_an_eager_iteration():
    """The GPU's graph path, run on the CPU (Warp captures CPU graphs too): the same results as
    eager iterations, one capture while nothing changes, and after each rebuild a capture
    without an eager iteration once the kernels are loaded."""
    sc = make_scenario("pull-apart", *PAPER_PULL_APART, mesh_grid=16, run_device="cpu")
    runs = {}
    for use_graph in (False, True):
        np.random.seed(0)  # PyAMG's spectral radius estimate starts from a random vector
        sim = Simulator(sc.model, sc.control, replace(sc.run, solver="warp-amg", device="cpu"), KEEP)
        sim.solver.cg.settings.use_graph = use_graph
        runs[use_graph] = (sim, [sim.step() for _ in range(6)])
    (_, eager), (sim, graphed) = runs[False], runs[True]
    assert sum(bool(r.events) for r in graphed) >= 4
    for a, b in zip(eager, graphed):
        np.testing.assert_array_equal(a.state.node_displacement, b.state.node_displacement)
    stats = sim.solver.stats
    assert stats.eager_iterations <= 2  # the first solve, and the first with appended DOFs
    # No rebuild: the same arrays (the corner table sliced anew, the same memory), the same
    # graph, only new values in them.
    system = sim.next_system()
    sim.solver.solve(system)  # the last rebuild's arrays
    held = stats.captures
    for factor in (1.5, -0.5):
        loaded = replace(system, node_load=system.node_load * factor)
        u = sim.solver.solve(loaded).node_displacement
        residual = loaded.rhs - system.pattern.reduce(apply_stiffness(
            sim.mesh, system.node_position, system.tri_nodes, system.material, system.element, u))
        assert np.linalg.norm(residual) <= 1e-8 * np.linalg.norm(loaded.rhs)
    assert stats.captures == held


@pytest.mark.parametrize("sweeps,precision", [(1, "float32"), (3, "float32"), (1, "float64")])
def test_vcycle_is_a_symmetric_positive_preconditioner(rng, sweeps, precision):
    mesh, system = _system(rng, "cpu", n=24)
    solver = _amg(system, sweeps=sweeps, precision=precision)
    solver.solve(system)
    mask = system.pattern.solved.astype(np.int32)
    fine = solver.fine_level(system, mask)
    n = mask.shape[0]

    def M(v):
        z = wp.zeros(n, dtype=wp.float64, device="cpu")
        solver.hierarchy.vcycle(fine, wp.array(v, dtype=wp.float64, device="cpu"), z, None, solver.vectors, sweeps)
        return z.numpy()

    a, b = rng.normal(size=n), rng.normal(size=n)
    np.testing.assert_allclose(M(a) @ b, a @ M(b), rtol=1e-9)
    assert M(a) @ a > 0 and M(b) @ b > 0


def test_more_sweeps_converge_in_fewer_iterations_to_the_same_solution(rng):
    mesh, system = _system(rng, "cpu", n=24)
    expected = _cholmod(system)
    iterations = []
    for sweeps in (1, 2, 3):
        solver = _amg(system, rtol=1e-11, sweeps=sweeps)
        x = _reduced(system, solver)
        np.testing.assert_allclose(x, expected, rtol=1e-8, atol=1e-8 * np.abs(expected).max())
        iterations.append(solver.stats.last_iterations)
    assert iterations[2] < iterations[0], iterations
    with pytest.raises(InputError, match="solver.amg_sweeps"):
        _amg(system, sweeps=0)


def test_each_cg_iteration_preconditions_once_and_none_is_left_unused(rng):
    mesh, system = _system(rng, "cpu", n=24)
    expected = _cholmod(system)
    solver = _amg(system)
    _reduced(system, solver)  # sets the hierarchy up
    calls, vcycle = [], solver.hierarchy.vcycle
    solver.hierarchy.vcycle = lambda *args, **kwargs: calls.append(1) or vcycle(*args, **kwargs)
    x = _reduced(replace(system, node_load=1.3 * system.node_load), solver)
    np.testing.assert_allclose(x, 1.3 * expected, rtol=1e-7, atol=1e-7 * np.abs(expected).max())
    # one V-cycle an iteration: none before the loop, none after the converged one
    assert solver.stats.last_iterations >= 1 and len(calls) == solver.stats.last_iterations


def test_strength_threshold_keeps_weak_connections_out_of_the_aggregates(rng):
    mesh, system = _system(rng, "cpu", n=24)
    expected = _cholmod(system)
    runs = {}
    for theta in (0.0, 0.1):
        solver = _amg(system, rtol=1e-11, theta=theta, max_coarse=50)
        x = _reduced(system, solver)
        np.testing.assert_allclose(x, expected, rtol=1e-8, atol=1e-8 * np.abs(expected).max())
        runs[theta] = (solver.stats.level_sizes, solver.stats.last_iterations)
    # smaller aggregates (a larger first coarse level), and a better preconditioner
    assert runs[0.1][0][1] > runs[0.0][0][1] and runs[0.1][1] < runs[0.0][1], runs
    for bad in (-0.1, 1.0, "0.1", True):
        with pytest.raises(InputError, match="solver.amg_theta"):
            _amg(system, theta=bad)


def test_float32_hierarchy_reaches_the_float64_solution(device, rng):
    mesh, system = _system(rng, device, n=24)
    expected = _cholmod(system)
    iterations = {}
    for precision in ("float64", "float32"):
        solver = _amg(system, rtol=1e-11, precision=precision, max_coarse=50)
        x = _reduced(system, solver)
        np.testing.assert_allclose(x, expected, rtol=1e-8, atol=1e-8 * np.abs(expected).max())
        assert solver.stats.last_residual <= 1e-11 and len(solver.stats.level_sizes) > 2
        assert solver.hierarchy.levels[1].A.data.dtype == (wp.float32 if precision == "float32" else wp.float64)
        iterations[precision] = solver.stats.last_iterations
    # rounding the hierarchy's values to float32 leaves the preconditioner as good
    assert iterations["float32"] <= iterations["float64"] + solver.cg.settings.check_every
    for bad in ("float16", "half", None):
        with pytest.raises(InputError, match="solver.amg_precision"):
            _amg(system, precision=bad)


def test_that_does_not_converge_raises(rng):
    mesh, system = _system(rng, "cpu", n=24)
    with pytest.raises(SingularSystemError, match="did not converge"):
        _amg(system, rtol=1e-14, max_iterations=2).solve(system)


def test_singular_system_is_reported(rng):
    mesh = ref.random_mesh(rng, "grid", 12)
    pattern = StiffnessPattern.build(mesh.tri_nodes, np.ones(mesh.node_count, bool))  # nothing fixed
    system = linear_system(device_mesh(), pattern, mesh.node_position, mesh.tri_nodes, MATERIAL, "truss",
                           rhs=rng.normal(size=pattern.free_count))
    with pytest.raises(SingularSystemError):
        _amg(system, max_iterations=200).solve(system)


@pytest.mark.parametrize("mode", ["paper", "elastic"])
def test_tearing_run_matches_cholmod_and_keeps_its_hierarchy(device, mode):
    sizes = {"mesh_grid": 16} if mode == "paper" else {"run_dt": 0.3}
    sets = PAPER_PULL_APART if mode == "paper" else PAPER_CRITERION
    sc = make_scenario("pull-apart" if mode == "paper" else "edge-notch", *sets, run_device=device, **sizes)
    runs = {}
    for solver in ("cholmod", "warp-amg"):
        sim = Simulator(sc.model, sc.control, replace(sc.run, solver=solver, device=device), KEEP)
        inputs, evaluate = [], sim.analysis.evaluate
        sim.analysis.evaluate = lambda x, *a, **k: inputs.append(type(x)) or evaluate(x, *a, **k)
        runs[solver] = (sim, [sim.step(keep_model=True) for _ in range(8)])
        # warp-amg hands the analysis its device positions and solution; CHOLMOD's are uploaded
        assert set(inputs) == ({wp.array} if solver == "warp-amg" else {np.ndarray}), inputs
    (_, ref_recs), (sim, recs) = runs["cholmod"], runs["warp-amg"]
    assert sum(len(r.events) for r in recs) >= 3
    fresh = analysis("cpu")
    for a, b in zip(ref_recs, recs):
        assert [e.node for e in a.events] == [e.node for e in b.events]
        ua, ub = a.state.node_displacement, b.state.node_displacement
        np.testing.assert_allclose(ub, ua, rtol=1e-6, atol=1e-7 * np.abs(ua).max())
        # The analysis read the solver's device x and u in place: it is that of the host arrays.
        want = fresh.evaluate(b.state.node_position, b.model.tri_nodes, ub, sim.model.material,
                              sim.config.element).node_separation
        np.testing.assert_allclose(b.state.node_separation, want, rtol=1e-12, atol=1e-12 * np.abs(want).max())
    assert len(sim.solver.stats.level_sizes) > 1
    assert sim.solver.stats.setups == 1  # the first hierarchy served every rebuild
    if device.startswith("cuda"):  # graphs on: eager iterations only to load the kernels
        assert sim.solver.stats.eager_iterations <= 2  # the first solve, the first with appended DOFs


def test_the_dof_mask_grows_by_the_appended_dofs_and_follows_a_new_pattern(device):
    sc = make_scenario("pull-apart", *PAPER_PULL_APART, run_device=device, mesh_grid=16)
    sim = Simulator(sc.model, sc.control, replace(sc.run, solver="warp-amg", device=device), KEEP)
    solver, seen, compared = sim.solver, [], []
    solve = solver.solve
    solver.solve = lambda system: seen.append(system.pattern) or solve(system)
    grown = 0
    for i in range(8):
        before = solver.dof_mask
        sim.step()
        if i == 0:  # the hierarchy of the first solve: count its comparisons of the flags from here on
            compatible = solver.hierarchy.compatible
            solver.hierarchy.compatible = lambda mask: compared.append(1) or compatible(mask)
        want = seen[-1].solved.astype(np.int32)  # the flags of the pattern this step solved
        np.testing.assert_array_equal(solver.dof_mask, want)
        np.testing.assert_array_equal(solver.dof_mask_device.numpy(), want)
        # grown in place by the appended DOFs: the same buffer, more of it
        grown += before is not None and solver.dof_mask.base is before.base and want.shape[0] > before.shape[0]
    assert len(sim.events) >= 3 and grown >= 2
    assert solver.stats.setups == 1 and not compared  # the hierarchy's flags were never compared again

    # A pattern that is no successor (a DOF taken out of the solve) gets a mask of its own, and
    # the hierarchy built for the old flags is set up afresh
    system = sim.next_system()
    flags = system.pattern.solved.copy()
    flags[np.flatnonzero(flags)[0]] = False
    other = StiffnessPattern.build(system.tri_nodes, flags.reshape(-1, 2))
    u = solve(replace(system, pattern=other)).node_displacement
    np.testing.assert_array_equal(solver.dof_mask, flags.astype(np.int32))
    np.testing.assert_array_equal(solver.dof_mask_device.numpy(), flags.astype(np.int32))
    assert solver.stats.setups == 2 and u.reshape(-1)[~flags].tolist() == [0.0] * int((~flags).sum())


def test_default_solver_is_warp_amg_for_large_sheets_on_a_gpu():
    from warp_paper import Control, Model, grid_mesh

    small, large = (Model.from_mesh(grid_mesh(1.0, 1.0, n, n), MATERIAL) for n in (8, 101))
    assert 2 * small.node_count < GPU_SOLVER_FROM <= 2 * large.node_count
    control = Control(node_fixed=small.node_rest_position[:, 1] <= 1e-9, node_load=np.zeros((small.node_count, 2)))
    assert Simulator(small, control, RunConfig(device="cpu")).solver.name == "cholmod"
    assert 2 * small.node_count < SKSPARSE_FROM <= 2 * large.node_count
    # the CPU: CHOLMOD below SKSPARSE_FROM, sksparse from there where installed
    assert default_solver(large.node_count, gpu=False) == ("sksparse" if sksparse_available() else "cholmod")
    # the choice on a GPU (no GPU needed to check it)
    assert default_solver(small.node_count, gpu=True) == "cholmod"
    assert default_solver(large.node_count, gpu=True) == "warp-amg"


def test_analysis_reads_device_inputs_in_place_and_names_a_mismatch(rng):
    mesh = ref.random_mesh(rng, "grid", 5)
    x, tri = mesh.node_position, mesh.tri_nodes
    u = rng.normal(size=x.shape) * 1e-4
    host = analysis("cpu").evaluate(x, tri, u, MATERIAL, "truss")
    xd, ud = (wp.array(a, dtype=krylov.vec2d, device="cpu") for a in (x, u))
    on_device = analysis("cpu").evaluate(xd, tri, ud, MATERIAL, "truss")
    np.testing.assert_array_equal(on_device.node_separation, host.node_separation)
    with pytest.raises(ValueError, match=r"expected a 1-d one of float32 \(2,\)"):
        analysis("cpu", dtype="float32").evaluate(xd, tri, ud, MATERIAL, "truss")


def test_start_is_the_last_solution_grown_by_the_remapped_dofs(device, rng):
    from warp_paper.model import NodeMap

    mesh, system = _system(rng, device, n=8)
    solver = _amg(system)
    solver.solve(system)
    prev = solver.warm_start.previous.copy()
    n = mesh.node_count
    # two rebuilds before the next solve: a copy of node 5 and a node between 7 and 9, then a node
    # between node 5's copy (node n) and node 2
    none = np.zeros(0, np.int64)
    solver.notify_topology_changed(NodeMap(n, node_source=np.array([[5, 5], [7, 9]]),
                                           node_weight=np.array([0.0, 0.25])), none)
    solver.notify_topology_changed(NodeMap(n + 2, node_source=np.array([[n, 2]]), node_weight=np.array([0.5])), none)
    node = prev.reshape(-1, 2)
    grown = np.concatenate([node, [node[5], 0.75 * node[7] + 0.25 * node[9]]])
    grown = np.concatenate([grown, [0.5 * grown[n] + 0.5 * grown[2]]]).reshape(-1)
    mask = np.ones(2 * (n + 3), dtype=np.int32)
    mask[[1, 2 * n + 2]] = 0  # two DOFs out of the solve start at 0
    x = solver.warm_start.iterate(solver.vectors, mask.shape[0], wp.array(mask, dtype=wp.int32, device=device))
    np.testing.assert_allclose(x.numpy(), grown * mask, rtol=1e-15)
    assert solver.warm_start.kept == []  # the projection's solutions do not outlive a rebuild


def test_a_solve_that_raises_midway_leaves_no_stale_start(rng):
    mesh, system = _system(rng, "cpu", n=8)
    solver = _amg(system)
    solver.solve(system)
    run = solver.cg.run

    def broken(hierarchy, vectors, fine, b, x, *args):
        x.fill_(float("nan"))  # CG's iterate is garbage when the failure comes
        raise RuntimeError("interrupted")

    solver.cg.run = broken
    with pytest.raises(RuntimeError, match="interrupted"):
        solver.solve(system)
    assert solver.warm_start.previous is None  # the next solve starts from 0, not from the garbage
    solver.cg.run = run
    x = _reduced(system, solver)
    np.testing.assert_allclose(x, _cholmod(system), rtol=1e-7, atol=1e-9 * np.abs(x).max())


def test_shapes_are_checked_before_a_launch(rng):
    import scipy.sparse as sp

    M = krylov.DeviceMatrix(sp.random(20, 10, density=0.3, format="csr", random_state=np.random.RandomState(5)), "cpu")
    vec = lambda n: wp.zeros(n, dtype=wp.float64, device="cpu")  # noqa: E731
    M.apply(vec(12), vec(20), vec(20), Product.MULTIPLY, vec(20))  # a longer input is read in its first 10 items
    for v, out in ((vec(9), vec(20)), (vec(10), vec(19))):
        with pytest.raises(ValueError, match=r"DeviceMatrix \(20, 10\)"):
            M.apply(v, out, out, Product.MULTIPLY, out)
    mesh = ref.random_mesh(rng, "grid", 5)
    with pytest.raises(ValueError, match=r"\d+ node positions but 3 displacements"):
        analysis("cpu").evaluate(mesh.node_position, mesh.tri_nodes, np.zeros((3, 2)), MATERIAL, "truss")


def test_the_same_system_gets_the_same_hierarchy_and_numpys_generator_is_left_alone():
    """PyAMG's spectral radius estimates start from random vectors: a set-up runs with NumPy's
    global generator seeded, so two set-ups of a system above the dense-estimate size (400 DOFs)
    agree in every bit, and the generator's state outside is untouched."""
    sim = make_scenario("pull-apart", *PAPER_PULL_APART, mesh_grid=24, run_device="cpu",
                        run_solver="warp-amg").simulator()
    system = sim.next_system()
    assert system.pattern.free_count > 400
    np.random.seed(12345)
    state = np.random.get_state()
    hierarchies = []
    for _ in range(2):
        sim.solver.set_up(system)
        hierarchies.append(sim.solver.hierarchy)
        np.random.rand(7)  # the world outside draws between the set-ups
    a, b = hierarchies
    assert len(a.levels) >= 2 and a.sizes == b.sizes
    assert a.fine_weight == b.fine_weight
    for la, lb in zip(a.levels[1:], b.levels[1:]):
        np.testing.assert_array_equal(la.w.numpy(), lb.w.numpy())
        np.testing.assert_array_equal(la.A.data.numpy(), lb.A.data.numpy())
    np.testing.assert_array_equal(a.coarse_inverse.numpy(), b.coarse_inverse.numpy())
    np.random.set_state(state)
    np.random.rand(7)
    expected = np.random.rand(3)
    np.random.set_state(state)
    sim.solver.set_up(system)
    np.random.rand(7)
    np.testing.assert_array_equal(np.random.rand(3), expected)  # a set-up draws nothing from it


def test_each_levels_spectral_radius_is_estimated_once_and_pyamgs_estimator_is_put_back(monkeypatch):
    """PyAMG's prolongation smoother and the V-cycle's Jacobi weights need the same rho(D^-1 A) of
    each level: a set-up estimates each once (the fine level's before PyAMG runs, handed to it; the
    coarser ones PyAMG's, recorded for the weights), and leaves PyAMG's smoothing module as it was."""
    import pyamg.aggregation.smooth as smooth
    import pyamg.util.linalg as linalg

    estimated = []
    estimate = linalg.approximate_spectral_radius

    def counted(A, *args, **kwargs):
        estimated.append(A.shape[0])
        return estimate(A, *args, **kwargs)

    monkeypatch.setattr(linalg, "approximate_spectral_radius", counted)
    monkeypatch.setattr(smooth, "approximate_spectral_radius", counted)
    sim = make_scenario("pull-apart", *PAPER_PULL_APART, mesh_grid=60, run_device="cpu",
                        run_solver="warp-amg").simulator()
    system = sim.next_system()
    sim.solver.set_up(system)
    sizes = sim.solver.hierarchy.sizes
    assert len([n for n in sizes if n > 400]) >= 2  # the fine level and a coarse one are estimated
    assert sorted(estimated) == sorted(n for n in sizes if n > 400)  # each once (the last level's, dense)
    assert smooth.approximate_spectral_radius is counted
    x = _reduced(system, sim.solver)
    np.testing.assert_allclose(x, _cholmod(system), rtol=0, atol=1e-7 * np.abs(x).max())


def test_projection_kernels_match_numpy(device, rng):
    """gram3: the nine dot products of three vectors, their products and b (over a length that is
    no multiple of the reduction's chunk); combine3: their combination."""
    n = 3000 + krylov.CHUNK // 3
    v, k, b = rng.normal(size=(3, n)), rng.normal(size=(3, n)), rng.normal(size=n)
    dev = lambda a: wp.array(a, dtype=wp.float64, device=device)  # noqa: E731
    out = wp.full(9, 7.0, dtype=wp.float64, device=device)  # zeroed first
    krylov.gram3([dev(a) for a in v], [dev(a) for a in k], dev(b), out)
    want = [v[0] @ k[0], v[0] @ k[1], v[0] @ k[2], v[1] @ k[1], v[1] @ k[2], v[2] @ k[2], v[0] @ b, v[1] @ b, v[2] @ b]
    np.testing.assert_allclose(out.numpy(), want, rtol=1e-12)
    x = wp.full(n, 5.0, dtype=wp.float64, device=device)
    krylov.combine3([0.5, -2.0, 1e-3], [dev(a) for a in v], x)
    np.testing.assert_allclose(x.numpy(), 0.5 * v[0] - 2.0 * v[1] + 1e-3 * v[2], rtol=1e-14, atol=1e-14)


def test_the_start_is_the_energy_best_combination_of_the_kept_solutions(device, rng):
    """After two and after three solves the warm start keeps their solutions; the start it makes
    for the next system is V c with V' K V c = V' b, K the reduced stiffness matrix (a float64
    dense solve here), zero at the DOFs out of the solve."""
    mesh, system = _system(rng, device, n=8)
    solver = _amg(system)
    pattern = system.pattern
    solved = pattern.solved
    mask = solved.astype(np.int32)
    K = system.matrix().toarray()
    for count in (2, 3):
        while len(solver.warm_start.kept) < count:
            solver.solve(replace(system, node_load=rng.normal(size=(pattern.node_count, 2))))
        kept = solver.warm_start.kept
        V = np.column_stack([v.numpy()[solved] for v in kept])
        b_full = np.where(solved, rng.normal(size=2 * pattern.node_count), 0.0)
        c = np.linalg.solve(V.T @ K @ V, V.T @ b_full[solved])
        fine = solver.fine_level(system, mask)
        x = wp.full(mask.shape[0], 3.0, dtype=wp.float64, device=device)
        assert solver.warm_start.project(fine, wp.array(b_full, dtype=wp.float64, device=device), x)
        got = x.numpy()
        np.testing.assert_allclose(got[solved], V @ c, rtol=1e-9, atol=1e-9 * np.abs(V @ c).max())
        np.testing.assert_array_equal(got[~solved], 0.0)


def _untorn_run(device, solver: str, depth: int = 3, steps: int = 8) -> tuple[list, list]:
    """Paper mode on the paper's scene at grid 24, toughness out of reach: the CG iterations and the
    displacement of each step (warp-amg keeping ``depth`` solutions)."""
    from warp_paper.solvers.amg.warm_start import WarmStart

    sim = make_scenario("paper-fig1b", run_device=device, run_mode="paper", run_solver=solver, mesh_grid=24,
                        material_tau=1e30).simulator()
    if solver == "warp-amg":
        sim.solver.warm_start = WarmStart(depth)
    iterations, displacements = [], []
    for _ in range(steps):
        rec = sim.step()
        assert not rec.events
        iterations.append(sim.solver.stats.last_iterations)
        displacements.append(rec.state.node_displacement)
    if solver == "warp-amg":  # the last solve started from the projection where two were kept
        assert sim.solver.stats.projected == (depth > 1)
    return iterations, displacements


def test_steps_that_do_not_tear_start_from_the_kept_solutions_in_fewer_iterations(device):
    """The nodes and the load move every step: from the last solution alone (depth 1) CG takes
    the same iterations step after step; from the best combination of the last three it takes
    fewer from the fourth step on, and every step still equals cholmod's solve."""
    alone, _ = _untorn_run(device, "warp-amg", depth=1)
    kept, u = _untorn_run(device, "warp-amg", depth=3)
    _, reference = _untorn_run(device, "cholmod")
    assert sum(kept[3:]) < sum(alone[3:]), (kept, alone)
    for a, b in zip(u, reference):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-7 * np.abs(b).max())


@pytest.mark.parametrize("limit", [20, 60])
def test_a_fresh_hierarchy_once_the_iterations_past_the_first_solves_add_up_to_a_set_up(limit):
    """warp-amg's count rule: after each set-up the first solve's CG iterations are the baseline,
    the iterations past it add up over the solves that follow, and once they reach
    ``amg_resetup_after`` the next solve sets up afresh (and starts a new count)."""
    sc = make_scenario("pull-apart", *PAPER_PULL_APART, run_device="cpu", mesh_grid=16)
    sim = Simulator(sc.model, sc.control, replace(sc.run, solver="warp-amg", device="cpu"),
                    SolverConfig(amg_resetup_after=limit))
    stats, log = sim.solver.stats, []
    for _ in range(10):
        sim.step()
        log.append((stats.setups, stats.last_iterations))
    expected, base, excess, setups = [], None, 0, 0
    for i, (_, its) in enumerate(log):
        if i == 0 or excess >= limit:  # a set-up: this solve's iterations are the new baseline
            setups, base, excess = setups + 1, its, 0
        else:
            excess += max(its - base, 0)
        expected.append((setups, its))
    assert log == expected
    assert log[-1][0] >= 2  # the rule fired
    kept = Simulator(sc.model, sc.control, replace(sc.run, solver="warp-amg", device="cpu"), KEEP)
    for _ in range(10):
        kept.step()
    assert kept.solver.stats.setups == 1


def test_a_set_up_is_worth_about_its_measured_iterations_on_a_gpu_and_fifteen_on_the_cpu():
    from warp_paper.solvers.amg.solver import RESETUP_CPU, RESETUP_GPU, resetup_after

    # the measured sizes, held beyond them, log-log between (the geometric mean halfway)
    assert [resetup_after(True, n) for n, _ in RESETUP_GPU] == [300, 5000, 14000]
    assert resetup_after(True, 1000) == 300 and resetup_after(True, 10**7) == 14000
    assert resetup_after(True, round((2e4 * 2e5) ** 0.5)) == round((300 * 5000) ** 0.5)
    assert resetup_after(False, 20000) == resetup_after(False, 10**6) == RESETUP_CPU == 15
    assert SolverConfig().amg_resetup_after is None
    with pytest.raises(InputError, match="amg_resetup_after"):
        SolverConfig.from_table({"amg_resetup_after": 0})
