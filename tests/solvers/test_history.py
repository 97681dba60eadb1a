"""CG's start from the last solutions (warp_paper.solvers.history, docs/method.md section 13.4): the
K-optimal combination of the kept solutions, checked against a float64 dense reference; the
solutions followed through a rebuild; and in sksparse, a sheet that does not tear converges from
it in one CG iteration, every step still equal to scipy's solve."""

import numpy as np
import pytest
from helpers import ScipyChecked, make_scenario

from warp_paper.model import NodeMap
from warp_paper.solvers import CholmodUpdateSolver
from warp_paper.solvers.cholmod_update import available as sksparse_available
from warp_paper.solvers.history import SolutionHistory, appended_dof_map


def _spd(rng, n: int) -> np.ndarray:
    a = rng.standard_normal((n, n))
    return a @ a.T + n * np.eye(n)


def _energy(K, e) -> float:
    return float(e @ K @ e)


def test_the_start_is_the_energy_minimiser_over_the_kept_solutions(rng):
    """x0 = V c with V' K V c = V' b (solved densely in float64 here), and r0 = b - K x0."""
    n = 40
    K, b = _spd(rng, n), rng.standard_normal(n)
    solved = np.ones(n, dtype=bool)
    history = SolutionHistory(depth=3)
    V = rng.standard_normal((n, 3))
    for j in range(3):
        history.record(solved, V[:, j])
    x0, r0 = history.start(solved, lambda v: K @ v, b)
    c = np.linalg.solve(V.T @ K @ V, V.T @ b)
    np.testing.assert_allclose(x0, V @ c, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(r0, b - K @ x0, rtol=1e-12, atol=1e-12)
    x_star = np.linalg.solve(K, b)
    for j in range(3):  # no kept solution alone is closer in the energy norm
        assert _energy(K, x0 - x_star) <= _energy(K, V[:, j] - x_star) * (1 + 1e-12)


def test_a_displacement_that_follows_the_load_quadratically_is_the_start_itself(rng):
    """u(t) = a + b t + c t^2: the solutions at t = 0, 1, 2 (nearly parallel, as successive steps'
    are) span u(3), so the start solves the system at t = 3 up to rounding."""
    n = 60
    K = _spd(rng, n)
    a, b, c = rng.standard_normal(n), 1e-2 * rng.standard_normal(n), 1e-4 * rng.standard_normal(n)
    solved = np.ones(n, dtype=bool)
    history = SolutionHistory()
    for t in range(3):
        history.record(solved, a + b * t + c * t * t)
    u3 = a + 3 * b + 9 * c
    x0, r0 = history.start(solved, lambda v: K @ v, K @ u3)
    assert np.abs(x0 - u3).max() <= 1e-9 * np.abs(u3).max()
    assert np.linalg.norm(r0) <= 1e-9 * np.linalg.norm(K @ u3)


def test_depth_eliminated_dofs_zero_and_parallel_solutions(rng):
    """It keeps the newest ``depth`` solutions over every DOF (eliminated ones 0); equal solutions
    (a singular projected matrix) and zero ones still give a finite start; without a solution of
    the mesh's size the start is zero."""
    n = 10
    solved = np.ones(n, dtype=bool)
    solved[[0, 5]] = False
    history = SolutionHistory(depth=2)
    xs = [rng.standard_normal(8) for _ in range(3)]
    for x in xs:
        history.record(solved, x)
    assert len(history.solutions) == 2
    np.testing.assert_array_equal(history.solutions[-1][solved], xs[-1])
    assert not history.solutions[-1][~solved].any()
    K, b = _spd(rng, 8), rng.standard_normal(8)
    same = SolutionHistory()
    for _ in range(3):
        same.record(solved, xs[0])
    same.record(solved, np.zeros(8))
    x0, r0 = same.start(solved, lambda v: K @ v, b)
    assert np.all(np.isfinite(x0))
    x_star = np.linalg.solve(K, b)
    assert _energy(K, x0 - x_star) <= _energy(K, xs[0] - x_star) * (1 + 1e-9)
    x0, r0 = SolutionHistory().start(np.ones(8, dtype=bool), lambda v: K @ v, b)
    assert not x0.any() and np.array_equal(r0, b)
    with pytest.raises(ValueError, match="at least one"):
        SolutionHistory(depth=0)


def test_a_rebuild_gives_appended_dofs_their_sources_interpolated_values(rng):
    """The newest solution is carried: old DOFs keep their values, an appended node takes
    (1 - w) src0 + w src1 per axis (a copy: src0 = src1). Older solutions, and one of another
    node count than the rebuild's, are dropped."""
    solved = np.ones(8, dtype=bool)  # 4 nodes
    history = SolutionHistory()
    history.record(solved, rng.standard_normal(8))
    x = rng.standard_normal(8)
    history.record(solved, x)
    history.record(np.ones(6, dtype=bool), rng.standard_normal(6))  # another mesh: dropped below
    node_map = NodeMap(old_node_count=4, node_source=np.array([[1, 1], [0, 3]]), node_weight=np.array([0.0, 0.25]))
    S = appended_dof_map(node_map)
    assert S.shape == (4, 8)
    history.follow(node_map)
    assert len(history.solutions) == 1
    got = history.solutions[0]
    np.testing.assert_array_equal(got[:8], x)
    node = x.reshape(4, 2)
    np.testing.assert_allclose(got[8:].reshape(2, 2), [node[1], 0.75 * node[0] + 0.25 * node[3]], rtol=1e-15)
    np.testing.assert_allclose(node_map.appended(node), got[8:].reshape(2, 2), rtol=1e-15)


def test_the_appended_values_are_the_dof_maps_product_bit_for_bit(rng):
    """follow() interpolates without building appended_dof_map's CSR, and gives its product's bits:
    copies (w = 0) and inserted nodes (w in (0, 1], sources either way round), over values with
    zeros of both signs."""
    n, k = 50, 400
    src = rng.integers(0, n, size=(k, 2))
    w = rng.random(k)
    copies = rng.random(k) < 0.3
    src[copies, 1], w[copies] = src[copies, 0], 0.0
    w[rng.random(k) < 0.05] = 1.0
    node_map = NodeMap(old_node_count=n, node_source=src, node_weight=w)
    x = rng.standard_normal(2 * n)
    x[rng.random(2 * n) < 0.2] = 0.0
    x[rng.random(2 * n) < 0.2] = -0.0
    history = SolutionHistory()
    history.record(np.ones(2 * n, dtype=bool), x)
    history.follow(node_map)
    got = history.solutions[0]
    assert got[: 2 * n].tobytes() == x.tobytes()
    assert got[2 * n:].tobytes() == (appended_dof_map(node_map) @ x).tobytes()


def _untorn_sksparse_run(depth: int, steps: int = 8) -> ScipyChecked:
    sim = make_scenario("paper-fig1b", run_device="cpu", run_mode="paper", run_solver="sksparse",
                        solver_sksparse_adaptive=False, mesh_grid=24, material_tau=1e30).simulator()
    assert isinstance(sim.solver, CholmodUpdateSolver)
    sim.solver.history = SolutionHistory(depth)
    sim.solver = checked = ScipyChecked(sim.solver)
    for _ in range(steps):
        assert not sim.step().events
    return checked


@pytest.mark.skipif(not sksparse_available(), reason="needs the 'sksparse' extra (scikit-sparse)")
def test_sksparse_steps_that_do_not_tear_converge_from_the_start_in_one_iteration():
    """Paper mode, toughness out of reach: the nodes and the load move every step, so K drifts
    from the kept factor, and from the last solution alone (depth 1) CG takes two or three
    iterations a step; from the kept three it takes at most one from the fourth step on. Every
    step equals scipy's solve to 1e-7 of its largest value (the sksparse tests' tolerance)."""
    alone, kept = _untorn_sksparse_run(1), _untorn_sksparse_run(3)
    assert min(step[5] for step in alone.steps[3:]) >= 2
    iterations = [step[5] for step in kept.steps]
    assert len(iterations) == 8 and max(iterations[3:]) <= 1, iterations
    for k, (x, expected, *_) in enumerate(alone.steps + kept.steps):
        difference = np.abs(x - expected).max() / np.abs(expected).max()
        assert difference <= 1e-7, f"solve {k}: {difference:.2e}"
