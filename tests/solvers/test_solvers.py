"""The reduced system and its solvers: agreement, factor reuse, singular systems named."""

from dataclasses import replace

import numpy as np
import pytest
import reference as ref
from helpers import PAPER_CRITERION, PAPER_PULL_APART, device_mesh, linear_system, make_scenario

from warp_paper import Control, Material, Model, grid_mesh
from warp_paper.errors import SingularSystemError
from warp_paper.fem.device import resolve_device
from warp_paper.fem.pattern import StiffnessPattern
from warp_paper.simulation import RunConfig, Simulator
from warp_paper.solvers import CholmodSolver, ScipySolver, SolverConfig, WarpCGSolver
from warp_paper.solvers.base import LinearSystem

MATERIAL = Material(E=3.0e9, A=1.0e-6, t=1.0e-4, nu=0.3, tau=1e30)
CPU = resolve_device("cpu")


def _system(rng, n=8, element="truss", device="cpu"):
    """A random grid held at its bottom edge, and the system of a random load on it."""
    mesh = ref.random_mesh(rng, "grid", n)
    pos = mesh.node_position
    fixed = pos[:, 1] <= 1e-9
    pattern = StiffnessPattern.build(mesh.tri_nodes, ~fixed)
    rhs = rng.normal(size=pattern.free_count)
    return mesh, linear_system(device_mesh(device), pattern, pos, mesh.tri_nodes, MATERIAL, element, rhs=rhs)


def _reduced(system, result):
    return system.pattern.reduce(result.node_displacement)


@pytest.mark.parametrize("element", ["truss", "cst"])
def test_solvers_agree(element, rng):
    _, system = _system(rng, element=element)
    expected = np.linalg.solve(system.matrix().toarray(), system.rhs)
    for solver in (CholmodSolver(CPU), ScipySolver(CPU)):
        np.testing.assert_allclose(_reduced(system, solver.solve(system)), expected, rtol=1e-9,
                                   atol=1e-12 * np.abs(expected).max())


def test_warp_cg_solver(device, rng):
    _, system = _system(rng, n=5, device=device)
    expected = np.linalg.solve(system.matrix().toarray(), system.rhs)
    x = _reduced(system, WarpCGSolver(resolve_device(device), SolverConfig(cg_rtol=1e-12)).solve(system))
    np.testing.assert_allclose(x, expected, rtol=1e-7, atol=1e-9 * np.abs(expected).max())


def test_warp_cg_that_does_not_converge_raises(rng):
    _, system = _system(rng, n=8)
    with pytest.raises(SingularSystemError, match="did not converge"):
        WarpCGSolver(CPU, SolverConfig(cg_rtol=1e-12, cg_max_iterations=3)).solve(system)


def test_factor_reused_for_the_same_version_and_stale_cg_for_a_changed_matrix(rng):
    mesh, system = _system(rng)
    solver = CholmodSolver(CPU, SolverConfig(cholmod_refactor_below=0))
    same = replace(system, version=("k",))
    x0 = _reduced(system, solver.solve(same))
    solver.solve(replace(same, node_load=2 * same.node_load))
    assert solver.stats.factorizations == 1 and not solver.stats.last_factored
    # The nodes moved a little (a nearby matrix, no version): CG preconditioned by the stale factor.
    moved = replace(system, node_position=mesh.node_position + 1e-3 * rng.normal(size=mesh.node_position.shape))
    x1 = _reduced(moved, solver.solve(moved))
    assert solver.stats.factorizations == 1 and solver.stats.last_iterations > 0
    expected = np.linalg.solve(moved.matrix().toarray(), moved.rhs)
    np.testing.assert_allclose(x1, expected, rtol=1e-8, atol=1e-9 * np.abs(expected).max())
    assert not np.allclose(x0, x1)


def test_singular_matrix_is_reported():
    mesh = grid_mesh(1, 1, 3, 3)
    pattern = StiffnessPattern.build(mesh.tri_nodes, np.ones(mesh.node_count, bool))  # nothing fixed
    system = linear_system(device_mesh(), pattern, mesh.node_position, mesh.tri_nodes, MATERIAL, "truss",
                           rhs=np.ones(pattern.free_count))
    with pytest.raises(SingularSystemError, match="not positive definite"):
        CholmodSolver(CPU).solve(system)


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
    sim = Simulator(model, control, RunConfig(mode="elastic", detached="error", device="cpu"))
    with pytest.raises(SingularSystemError, match=r"piece starting at node 9 \(9 nodes\) is held by 0 fixed"):
        sim.step()


def test_unheld_piece_is_removed_from_the_solve():
    model, control = _two_pieces()
    sim = Simulator(model, control, RunConfig(mode="elastic", device="cpu"))
    rec = sim.step()
    u = rec.state.node_displacement
    assert np.all(np.isfinite(u)) and np.all(u[9:] == 0) and np.abs(u[:9]).max() > 0
    assert sim.detached == [{"first_node": 9, "node_count": 9, "fixed_nodes": 0, "step": 0}]
    np.testing.assert_array_equal(sim.state.node_position[9:], model.node_rest_position[9:])


@pytest.mark.parametrize("mode", ["elastic", "paper"])
def test_low_rank_correction_after_rebuilds_matches_a_fresh_solve(mode, monkeypatch):
    # The changed set's triangles come from the mesh's corner table, not a pass over every triangle
    from_corners, read = [], LinearSystem.triangles_changed_since
    monkeypatch.setattr(LinearSystem, "triangles_changed_since",
                        lambda self, *a: from_corners.append(1) or read(self, *a))
    sizes = {"mesh_grid": 12} if mode == "paper" else {"mesh_edge_length": 0.02, "run_dt": 0.3}
    sets = PAPER_PULL_APART if mode == "paper" else PAPER_CRITERION
    sim = make_scenario("pull-apart" if mode == "paper" else "edge-notch", *sets, **sizes).simulator()
    always_correct = SolverConfig(cholmod_refactor_below=0, cholmod_refactor_after_rebuild_below=0,
                                  cholmod_refactor_after=1000)
    sim.solver = CholmodSolver(sim.device, always_correct)
    events = 0
    for _ in range(8):
        rec = sim.step()
        events += len(rec.events)
        if mode == "elastic" and rec.step >= 1:
            assert sim.solver.stats.last_iterations <= 2  # exact up to rounding: one CG step
    assert events >= 3
    assert sim.solver.stats.factorizations == 1 and from_corners
    # The corrected solve equals a direct solve of the same system.
    system = sim.next_system()
    corrected = sim.solver.solve(system).node_displacement
    expected = ScipySolver(sim.device).solve(replace(system)).node_displacement
    np.testing.assert_allclose(corrected, expected, rtol=1e-7, atol=1e-8 * np.abs(expected).max())


def _triangles_of_dofs(pattern, tri_nodes, dofs):
    """The triangles with a node owning one of the reduced ``dofs``."""
    nodes = np.flatnonzero(pattern.dof_free >= 0)[np.asarray(dofs, dtype=np.int64)] // 2
    return np.flatnonzero(np.isin(tri_nodes, nodes).any(axis=1))


def test_submatrix_from_incident_triangles_equals_the_full_pass(rng):
    mesh, system = _system(rng, n=10)
    pattern, values = system.pattern, system.values
    dofs = rng.choice(pattern.free_count, 12, replace=False)
    tris = _triangles_of_dofs(pattern, mesh.tri_nodes, dofs)
    assert 0 < tris.size < mesh.tri_count
    np.testing.assert_array_equal(pattern.submatrix(values, dofs, tris), pattern.submatrix(values, dofs))
    dense = pattern.to_scipy(values).toarray()
    np.testing.assert_allclose(pattern.submatrix(values, dofs), dense[np.ix_(dofs, dofs)], rtol=1e-12)


def test_triangles_changed_since_are_those_with_a_touched_or_appended_node(rng):
    """LinearSystem.triangles_changed_since, read from the corner table kept through rebuilds,
    is every triangle with a corner at a touched node or at a node appended since, on a torn mesh."""
    sim = make_scenario("pull-apart", *PAPER_PULL_APART, mesh_grid=12).simulator()
    before = sim.model.node_count
    events = sum(len(sim.step().events) for _ in range(6))
    system = sim.next_system()
    assert events >= 2 and system.pattern.node_count > before
    touched = rng.choice(before, 7, replace=False)
    owners = np.union1d(touched, np.arange(before, system.pattern.node_count))
    expected = np.flatnonzero(np.isin(system.tri_nodes, owners).any(axis=1))
    np.testing.assert_array_equal(system.triangles_changed_since(touched, before), expected)
    # nodes past the mesh's (a rebuild's touched set of an older numbering) are ignored
    np.testing.assert_array_equal(system.triangles_changed_since(np.append(touched, 10 ** 9), before), expected)


@pytest.mark.parametrize("dtype", ["float64", "float32"])
def test_triangle_values_hold_the_whole_assemblys_bits_at_those_triangles(device, dtype, rng):
    """LinearSystem.triangle_values, assembled for a few triangles alone (no whole assembly) or
    read from the whole one, is the whole assembly's entries of those triangles, bit for bit; the
    submatrix made of them is the full pass's."""
    mesh = ref.random_mesh(rng, "grid", 10)
    pos, tri = mesh.node_position, mesh.tri_nodes
    pattern = StiffnessPattern.build(tri, ~(pos[:, 1] <= 1e-9))
    def system():
        return linear_system(device_mesh(device, dtype), pattern, pos, tri, MATERIAL, "cst",
                             rhs=np.ones(pattern.free_count))
    dofs = np.sort(rng.choice(pattern.free_count, 9, replace=False))
    tris = _triangles_of_dofs(pattern, tri, dofs)
    alone = system()
    part = alone.triangle_values(tris)
    assert "values" not in alone.__dict__ and alone.assembly_seconds > 0  # the whole K was never assembled
    whole = system()
    values = whole.values
    at = (tris[:, None] * 24 + np.arange(24)).reshape(-1)
    assert part.dtype == np.float64 and part.shape == (24 * tris.size,)
    np.testing.assert_array_equal(part, values[at])
    np.testing.assert_array_equal(whole.triangle_values(tris), values[at])
    np.testing.assert_array_equal(pattern.submatrix(part, dofs, tris, values_of_tris=True),
                                  pattern.submatrix(values, dofs))
    with pytest.raises(ValueError, match="needs the triangles"):
        pattern.submatrix(part, dofs, values_of_tris=True)
    none = system().triangle_values(np.zeros(0, dtype=np.int64))
    assert none.dtype == np.float64 and none.shape == (0,)


def test_summed_matrix_equals_the_cached_one_and_is_symmetric_on_torn_patterns():
    """pattern.summed (the multigrid set-up's matrix, built afresh) is to_scipy's matrix with its
    duplicates summed, on the patterns a tearing run follows."""
    sim = make_scenario("pull-apart", *PAPER_PULL_APART, mesh_grid=10, run_device="cpu").simulator()
    for _ in range(4):
        sim.step()
        system = sim.next_system()
        pattern, values = system.pattern, system.values
        summed = pattern.summed(values)
        assert summed.has_canonical_format and summed.shape == (pattern.free_count,) * 2
        dense = pattern.to_scipy(values).toarray()
        scale = np.abs(dense).max()
        np.testing.assert_allclose(summed.toarray(), dense, rtol=0, atol=1e-14 * scale)
        np.testing.assert_array_equal(summed.toarray(), summed.toarray().T)
        on = pattern.rows == pattern.cols  # the diagonal counted once, not twice
        np.testing.assert_allclose(summed.diagonal(), np.bincount(pattern.rows[on], weights=values[on],
                                                                  minlength=pattern.free_count), rtol=1e-14)
    assert sim.model.tri_count > sim.model.node_count  # a torn sheet, several patterns on


def test_summed_matrix_of_a_system_keeps_no_values_it_assembled(rng):
    _, system = _system(rng, n=6, element="cst")
    K = system.summed_matrix()
    assert "values" not in system.__dict__ and system.assembly_seconds > 0  # assembled for it, not kept
    np.testing.assert_array_equal(K.toarray(), system.pattern.summed(system.values).toarray())
    read = system.values  # once read, the kept values serve it
    np.testing.assert_array_equal(system.summed_matrix().toarray(), system.pattern.summed(read).toarray())


def test_pattern_followed_through_rebuilds_equals_a_fresh_build(monkeypatch):
    """The stiffness pattern the simulator updates incrementally after each rebuild is the one a
    fresh build of the rebuilt mesh gives: the same reduced numbering and the same entries."""
    updates = []
    updated = StiffnessPattern.updated
    monkeypatch.setattr(StiffnessPattern, "updated",
                        lambda self, *a, **k: updates.append(k.get("appended_only", False)) or updated(self, *a, **k))
    sim = make_scenario("pull-apart", *PAPER_PULL_APART, mesh_grid=12, run_device="cpu").simulator()
    first = sim.model.tri_count
    for _ in range(10):
        sim.step()
        system = sim.next_system()
        pattern, node_solved = system.pattern, system.node_solved
        fresh = StiffnessPattern.build(sim.model.tri_nodes, node_solved & ~sim.control.node_fixed)
        assert pattern.free_count == fresh.free_count and pattern.node_count == fresh.node_count
        np.testing.assert_array_equal(pattern.dof_free, fresh.dof_free)
        np.testing.assert_array_equal(pattern.solved, fresh.solved)
        np.testing.assert_array_equal(pattern.rows, fresh.rows)
        np.testing.assert_array_equal(pattern.cols, fresh.cols)
    assert len(updates) >= 5 and sim.model.tri_count > first  # it tore, and followed the rebuilds
    # every rebuild only appended nodes: the new pattern read the appended nodes' flags alone
    assert all(updates), updates


def test_a_control_replaced_after_a_rebuild_is_read_whole_by_the_next_pattern(monkeypatch):
    """After a rebuild the next pattern reads only the appended nodes' flags when the control is
    the one the rebuild remapped; a control put in its place is compared whole, so a node it
    fixes leaves the solve."""
    updates = []
    updated = StiffnessPattern.updated
    monkeypatch.setattr(StiffnessPattern, "updated",
                        lambda self, *a, **k: updates.append(k.get("appended_only", False)) or updated(self, *a, **k))
    sim = make_scenario("pull-apart", *PAPER_PULL_APART, mesh_grid=12, run_device="cpu").simulator()

    def until_torn():
        assert any(sim.step().events for _ in range(20)), "the sheet did not tear"

    until_torn()
    free = np.flatnonzero(~sim.control.node_fixed & sim.next_system().node_solved)
    assert updates == [True]  # the remapped control: the appended nodes only
    until_torn()
    count = len(updates)
    node = int(free[0])  # a node solved for so far, fixed by the new control
    fixed, fixed_dof = sim.control.node_fixed.copy(), sim.control.node_fixed_dof.copy()
    fixed[node], fixed_dof[node] = True, True
    sim.control = replace(sim.control, node_fixed=fixed, node_fixed_dof=fixed_dof)
    pattern = sim.next_system().pattern
    assert updates[count:] == [False]  # compared whole: the flag that changed makes a fresh build
    assert pattern.parent is None and pattern.dof_free[2 * node] == -1 and pattern.dof_free[2 * node + 1] == -1
    fresh = StiffnessPattern.build(sim.model.tri_nodes, sim.next_system().node_solved[:, None] & ~fixed_dof)
    np.testing.assert_array_equal(pattern.dof_free, fresh.dof_free)
