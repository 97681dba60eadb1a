"""The cudss solver (NVIDIA's cuDSS on a CUDA GPU): the reference solve on random, torn and drifted
systems, singular systems named; refused with a clear error where it cannot run (every CPU run)."""

from dataclasses import replace

import numpy as np
import pytest
import reference as ref
from helpers import PAPER_CRITERION, PAPER_PULL_APART, device_mesh, linear_system, make_scenario

from warp_paper import Material, grid_mesh
from warp_paper.errors import InputError, SingularSystemError
from warp_paper.fem.device import resolve_device
from warp_paper.fem.pattern import StiffnessPattern
from warp_paper.solvers import ScipySolver, SolverConfig, check_installed, cudss, make_solver
from warp_paper.solvers.cudss import CudssSolver

MATERIAL = Material(E=3.0e9, A=1.0e-6, t=1.0e-4, nu=0.3, tau=1e30)
TIGHT = SolverConfig(cudss_rtol=1e-12)


def _solver(device, config=TIGHT):
    """The cudss solver on ``device``: on the CPU, the test that it is refused (and None); on a
    GPU without nvmath-python's cuDSS, a skip."""
    if device == "cpu":
        with pytest.raises(InputError, match="solver 'cudss'"):
            CudssSolver(resolve_device("cpu"), config)
        return None
    if not cudss.available():
        pytest.skip(cudss.MISSING)
    return CudssSolver(resolve_device(device), config)


def test_cudss_solve_equals_a_dense_solve(device, rng):
    if _solver(device) is None:
        return
    mesh = ref.random_mesh(rng, "grid", 8)
    fixed = mesh.node_position[:, 1] <= 1e-9
    pattern = StiffnessPattern.build(mesh.tri_nodes, ~fixed)
    for element in ("truss", "cst"):
        solver = _solver(device, replace(TIGHT, cudss_refactor_after=1))
        system = linear_system(device_mesh(device), pattern, mesh.node_position, mesh.tri_nodes, MATERIAL, element,
                               rhs=rng.normal(size=pattern.free_count), version=(element,))
        expected = np.linalg.solve(system.matrix().toarray(), system.rhs)
        scale = np.abs(expected).max()
        x = pattern.reduce(solver.solve(system).node_displacement)
        np.testing.assert_allclose(x, expected, rtol=1e-9, atol=1e-12 * scale)
        assert solver.stats.last_factored and solver.stats.last_iterations == 0
        # The same version again: the kept factor's direct solve, no factorisation.
        twice = replace(system, node_load=2 * system.node_load)
        x2 = pattern.reduce(solver.solve(twice).node_displacement)
        np.testing.assert_allclose(x2, 2 * expected, rtol=1e-9, atol=1e-12 * scale)
        assert not solver.stats.last_factored and solver.stats.last_iterations == 0
        # Moved nodes (a nearby matrix, no version): CG on the kept factor.
        moved = replace(system, node_position=mesh.node_position + 1e-3 * rng.normal(size=mesh.node_position.shape),
                        version=None)
        expected = np.linalg.solve(moved.matrix().toarray(), moved.rhs)
        x3 = pattern.reduce(solver.solve(moved).node_displacement)
        np.testing.assert_allclose(x3, expected, rtol=1e-8, atol=1e-10 * np.abs(expected).max())
        assert not solver.stats.last_factored and solver.stats.last_iterations > 0
        # CG took more than refactor_after (1) iterations: the next solve refactors on the kept analysis.
        x4 = pattern.reduce(solver.solve(moved).node_displacement)
        assert solver.stats.last_factored and solver.stats.factorizations == 2 and solver.stats.analyses == 1
        np.testing.assert_allclose(x4, expected, rtol=1e-9, atol=1e-12 * np.abs(expected).max())


@pytest.mark.parametrize("mode", ["elastic", "paper"])
def test_cudss_through_tears_matches_the_reference_solve(device, mode):
    config = replace(TIGHT, cudss_refactor_after=100, cudss_max_iterations=400)
    solver = _solver(device, config)
    if solver is None:
        return
    sizes = {"mesh_grid": 12} if mode == "paper" else {"mesh_edge_length": 0.02, "run_dt": 0.3}
    sets = PAPER_PULL_APART if mode == "paper" else PAPER_CRITERION
    sim = make_scenario("pull-apart" if mode == "paper" else "edge-notch", *sets, run_device=device,
                        **sizes).simulator()
    sim.solver = solver
    events, stale = 0, 0
    for _ in range(8):
        rec = sim.step()
        events += len(rec.events)
        # The system after each step's tears, solved by the kept factor (directly or by CG on it
        # while stale), is the reference solve of that system.
        system = sim.next_system()
        got = solver.solve(system).node_displacement
        stale += not solver.stats.last_factored
        expected = ScipySolver(sim.device).solve(replace(system)).node_displacement
        np.testing.assert_allclose(got, expected, rtol=1e-8, atol=1e-9 * np.abs(expected).max())
    assert events >= 3 and stale >= 1
    assert solver.stats.analyses < 8, solver.stats  # the analysis outlived tears


def test_cudss_runs_repeat_bit_for_bit(device):
    """cuDSS runs in its deterministic mode: two runs of a tearing scene agree in every bit."""
    if _solver(device) is None:
        return

    def run():
        sim = make_scenario("pull-apart", *PAPER_PULL_APART, mesh_grid=12, run_device=device).simulator()
        sim.solver = _solver(device, SolverConfig())
        for _ in range(5):
            rec = sim.step()
        return rec.state.node_position.copy(), rec.state.node_displacement.copy()

    (x1, u1), (x2, u2) = run(), run()
    np.testing.assert_array_equal(x1, x2)
    np.testing.assert_array_equal(u1, u2)


def test_cudss_names_a_singular_system(device):
    solver = _solver(device)
    if solver is None:
        return
    mesh = grid_mesh(1, 1, 3, 3)
    pattern = StiffnessPattern.build(mesh.tri_nodes, np.ones(mesh.node_count, bool))  # nothing fixed
    system = linear_system(device_mesh(device), pattern, mesh.node_position, mesh.tri_nodes, MATERIAL, "truss",
                           rhs=np.ones(pattern.free_count))
    with pytest.raises(SingularSystemError, match="not positive definite"):
        solver.solve(system)


def test_cudss_is_refused_before_a_run_where_it_cannot_run(monkeypatch):
    why = cudss.unavailable(resolve_device("cpu"))
    assert why is not None and "solver 'cudss'" in why
    with pytest.raises(InputError, match="solver 'cudss'"):
        make_solver("cudss", resolve_device("cpu"))
    # Without nvmath-python (as on every machine without it): the option itself is refused.
    monkeypatch.setattr(cudss, "_binding", lambda: (None, "ModuleNotFoundError: No module named 'nvmath'"))
    assert not cudss.available()
    with pytest.raises(InputError, match=r"run.solver: solver 'cudss' needs NVIDIA's cuDSS .* nvmath"):
        check_installed("run.solver", "cudss")
    with pytest.raises(InputError, match=r"run.solver: solver 'cudss' needs .*pip install 'warp-paper\[cudss\]'"):
        make_scenario("pull-apart", mesh_grid=8, run_device="cpu", run_solver="cudss")


def test_cudss_on_the_cpu_device_is_refused_with_the_run_options(monkeypatch):
    monkeypatch.setattr(cudss, "_binding", lambda: (object(), None))  # as on a GPU machine with nvmath-python
    monkeypatch.setattr(cudss.wp, "is_cuda_available", lambda: True)
    with pytest.raises(InputError, match="run.solver = 'cudss' runs on a CUDA GPU: set run.device = 'cuda'"):
        make_scenario("pull-apart", mesh_grid=8, run_device="cpu", run_solver="cudss")


def test_a_cudss_failure_names_its_phase_and_the_way_out_of_memory():
    class Failed(Exception):
        pass

    text = cudss.failure("FACTORIZATION", Failed("ALLOC_FAILED (1)"), 2_000_000)
    assert text.startswith("cuDSS's factorization failed on 2000000 DOFs (ALLOC_FAILED (1))")
    assert "does not fit in the GPU's free memory" in text and "solver 'warp-amg'" in text
    assert cudss.failure("SOLVE", Failed("EXECUTION_FAILED (3)"), 10) == "cuDSS's solve failed on 10 DOFs " \
        "(EXECUTION_FAILED (3))"
