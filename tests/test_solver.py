"""The reduced system and its solvers: agreement, factor reuse, singular systems named."""

import numpy as np
import pytest

import reference as ref
from warp_paper import Control, Material, Model, grid_mesh
from warp_paper.fracture.analysis import FractureAnalysis
from warp_paper.fem.pattern import StiffnessPattern
from warp_paper.simulation import SimConfig, Simulator
from warp_paper.errors import SingularSystemError
from warp_paper.solvers import CholmodSolver, ScipySolver, WarpCGSolver

MATERIAL = Material(E=3.0e9, A=1.0e-6, t=1.0e-4, nu=0.3, tau=1e30)


def _system(rng, n=8, element="truss"):
    mesh = ref.random_mesh(rng, "grid", n)
    pos = mesh.node_position
    fixed = pos[:, 1] <= 1e-9
    pattern = StiffnessPattern.build(mesh.tri_nodes, ~fixed)
    values = FractureAnalysis("cpu").stiffness_values(pos, mesh.tri_nodes, MATERIAL, element, pattern)
    rhs = rng.normal(size=pattern.free_count)
    return mesh, pattern, values, rhs


@pytest.mark.parametrize("element", ["truss", "cst"])
def test_solvers_agree(element, rng):
    _, pattern, values, rhs = _system(rng, element=element)
    dense = pattern.to_scipy(values).toarray()
    expected = np.linalg.solve(dense, rhs)
    for solver in (CholmodSolver(), ScipySolver()):
        np.testing.assert_allclose(solver.solve(pattern, values, rhs), expected, rtol=1e-9, atol=1e-12 * np.abs(expected).max())


def test_warp_cg_solver(device, rng):
    _, pattern, values, rhs = _system(rng, n=5)
    expected = np.linalg.solve(pattern.to_scipy(values).toarray(), rhs)
    x = WarpCGSolver(device=device, rtol=1e-12).solve(pattern, values, rhs)
    np.testing.assert_allclose(x, expected, rtol=1e-7, atol=1e-9 * np.abs(expected).max())


def test_warp_cg_that_does_not_converge_raises(rng):
    _, pattern, values, rhs = _system(rng, n=8)
    with pytest.raises(SingularSystemError, match="did not converge"):
        WarpCGSolver(device="cpu", rtol=1e-12, max_iterations=3).solve(pattern, values, rhs)


def test_factor_reused_for_same_key_and_stale_cg_for_changed_matrix(rng):
    _, pattern, values, rhs = _system(rng)
    solver = CholmodSolver(refactor_below=0)
    x0 = solver.solve(pattern, values, rhs, key="k")
    solver.solve(pattern, values, 2 * rhs, key="k")
    assert solver.stats.factorizations == 1 and not solver.stats.last_factored
    changed = values * (1 + 0.01 * rng.random(values.shape))  # a nearby matrix: stale-factor CG
    x1 = solver.solve(pattern, changed, rhs)
    assert solver.stats.factorizations == 1 and solver.stats.last_iterations > 0
    expected = np.linalg.solve(pattern.to_scipy(changed).toarray(), rhs)
    np.testing.assert_allclose(x1, expected, rtol=1e-8, atol=1e-9 * np.abs(expected).max())
    assert not np.allclose(x0, x1)


def test_singular_matrix_is_reported():
    mesh = grid_mesh(1, 1, 3, 3)
    pattern = StiffnessPattern.build(mesh.tri_nodes, np.ones(mesh.node_count, bool))  # nothing fixed
    values = FractureAnalysis("cpu").stiffness_values(mesh.node_position, mesh.tri_nodes, MATERIAL, "truss", pattern)
    with pytest.raises(SingularSystemError, match="not positive definite"):
        CholmodSolver().solve(pattern, values, np.ones(pattern.free_count))


def _two_pieces():
    # Two squares side by side, not connected; only the left one is held.
    a = grid_mesh(1, 1, 3, 3)
    pos = np.concatenate([a.node_position, a.node_position + [2.0, 0.0]])
    tri = np.concatenate([a.tri_nodes, a.tri_nodes + a.node_count])
    fixed = np.zeros(len(pos), bool)
    fixed[:3] = True
    load = np.zeros_like(pos)
    load[-1] = [1.0, 0.0]
    load[7] = [1.0, 0.0]
    return Model(pos, tri, MATERIAL), Control(fixed, load)


def test_unheld_piece_is_named_when_detached_is_error():
    model, control = _two_pieces()
    sim = Simulator(model, control, SimConfig(mode="elastic", detached="error", device="cpu"))
    with pytest.raises(SingularSystemError, match=r"piece starting at node 9 \(9 nodes\) is held by 0 fixed"):
        sim.step()


def test_unheld_piece_is_removed_from_the_solve():
    model, control = _two_pieces()
    sim = Simulator(model, control, SimConfig(mode="elastic", device="cpu"))
    rec = sim.step()
    u = rec.state.node_displacement
    assert np.all(np.isfinite(u)) and np.all(u[9:] == 0) and np.abs(u[:9]).max() > 0
    assert sim.detached == [{"first_node": 9, "node_count": 9, "fixed_nodes": 0, "step": 0}]
    np.testing.assert_array_equal(sim.state.node_position[9:], model.node_rest_position[9:])


@pytest.mark.parametrize("mode", ["elastic", "paper"])
def test_low_rank_correction_after_rebuilds_matches_a_fresh_solve(mode):
    from warp_paper.app.config import apply_overrides, build, load_config

    name, cfg = load_config("pull-apart" if mode == "paper" else "edge-notch")
    sets = ["mesh.grid=12"] if mode == "paper" else ["mesh.edge_length=0.02", "run.dt=0.3"]
    sc = build(name, apply_overrides(cfg, sets))
    sim = sc.simulator()
    sim.solver = CholmodSolver(refactor_below=0, refactor_after_rebuild_below=0, refactor_after=1000)
    events = 0
    for _ in range(8):
        rec = sim.step()
        events += len(rec.events)
        if mode == "elastic" and rec.step >= 1:
            assert sim.solver.stats.last_iterations <= 2  # exact up to rounding: one CG step
    assert events >= 3
    assert sim.solver.stats.factorizations == 1
    # The corrected solve equals a direct solve of the final system.
    rec = sim.step(keep_model=True)
    pattern = sim._pattern_cache[1]
    x = rec.state.node_position
    values = sim.analysis.stiffness_values(x, rec.model.tri_nodes, sim.model.material, sc.sim_config.element, pattern)
    rhs = pattern.reduce(rec.node_load)
    expected = ScipySolver().solve(pattern, values, rhs)
    np.testing.assert_allclose(pattern.reduce(rec.state.node_displacement), expected, rtol=1e-7,
                               atol=1e-8 * np.abs(expected).max())


def test_submatrix_from_incident_triangles_equals_the_full_pass(rng):
    mesh, pattern, values, _ = _system(rng, n=10)
    dofs = rng.choice(pattern.free_count, 12, replace=False)
    tris = pattern.incident_triangles(mesh.tri_nodes, dofs)
    assert 0 < tris.size < mesh.tri_count
    np.testing.assert_array_equal(pattern.submatrix(values, dofs, tris), pattern.submatrix(values, dofs))
    dense = pattern.to_scipy(values).toarray()
    np.testing.assert_allclose(pattern.submatrix(values, dofs), dense[np.ix_(dofs, dofs)], rtol=1e-12)


def test_pattern_followed_through_rebuilds_equals_a_fresh_build():
    """The stiffness pattern the simulator updates incrementally after each rebuild is the one a
    fresh build of the rebuilt mesh gives: the same reduced numbering and the same entries."""
    from warp_paper.app.config import apply_overrides, build, load_config

    name, cfg = load_config("pull-apart")
    sim = build(name, apply_overrides(cfg, ["mesh.grid=12", 'run.device="cpu"'])).simulator()
    incremental, first = 0, sim.model.tri_count
    for _ in range(10):
        sim.step()
        node_solved, _ = sim._solved_nodes()
        incremental += sim._changed_tris is not None
        pattern = sim._pattern(node_solved)
        fresh = StiffnessPattern.build(sim.model.tri_nodes, node_solved & ~sim.control.node_fixed)
        assert pattern.free_count == fresh.free_count and pattern.node_count == fresh.node_count
        np.testing.assert_array_equal(pattern.dof_free, fresh.dof_free)
        np.testing.assert_array_equal(pattern.solved, fresh.solved)
        np.testing.assert_array_equal(pattern.rows, fresh.rows)
        np.testing.assert_array_equal(pattern.cols, fresh.cols)
    assert incremental >= 5 and sim.model.tri_count > first  # it tore, and followed the rebuilds
