"""The solver 'sksparse' (warp_paper.solvers.cholmod_update: CHOLMOD through scikit-sparse with one
analysis per pattern, numeric refactorisation and rank updates for tears) and the lower CSC it
follows rebuilds with (warp_paper.solvers.lower_matrix): every step of torn runs in paper and
elastic mode, after rebuilds, detachments and a checkpoint's resume, gives the displacement of a
fresh scipy solve of the same system to the stated tolerance; singular systems are named."""

import dataclasses
import json

import numpy as np
import pytest
from helpers import ScipyChecked as Checked
from helpers import device_mesh, linear_system, make_scenario

from warp_paper import Material, grid_mesh
from warp_paper.errors import InputError, SingularSystemError
from warp_paper.fem.device import resolve_device
from warp_paper.fem.pattern import StiffnessPattern
from warp_paper.solvers import SOLVERS, CholmodUpdateSolver, ScipySolver, SolverConfig, cholmod_update, make_solver
from warp_paper.solvers.base import LinearSystem
from warp_paper.solvers.lower_matrix import LowerMatrix

RTOL = SolverConfig().sksparse_rtol
"""The stated tolerance: relative residual ||K u - b|| <= RTOL ||b|| (solver.sksparse_rtol, by default)."""

DISPLACEMENT_TOL = 1e-7
"""The displacement's largest difference from scipy's, relative to scipy's largest value."""

MATERIAL = Material(E=3.0e9, A=1.0e-6, t=1.0e-4, nu=0.3, tau=1e30)
CPU = resolve_device("cpu")
FIXED_PATH = SolverConfig(sksparse_adaptive=False)
"""The machine-independent path (the default): refactored after too many CG iterations and where
it must be."""


def _tearing(sim, steps: int) -> int:
    """Step ``sim`` once, set the toughness to 0.9 of that step's largest separation value (so that
    it tears every step), then step ``steps`` times; returns the fracture events of those."""
    first = sim.step()
    value = np.linalg.eigvalsh(first.state.node_separation)[:, 1]
    sim.model.material = dataclasses.replace(sim.model.material, tau=0.9 * float(value.max()))
    return sum(len(sim.step().events) for _ in range(steps))


def _checked_run(name: str, steps: int, config: SolverConfig = SolverConfig(), **keys) -> tuple:
    sim = make_scenario(name, run_device="cpu", **keys).simulator()
    sim.solver = checked = Checked(CholmodUpdateSolver(sim.device, config))
    return checked, sim, _tearing(sim, steps)


def _assert_every_step_matches(checked: Checked) -> None:
    assert checked.steps
    for k, (x, expected, residual, n, *_) in enumerate(checked.steps):
        assert residual <= RTOL, f"step {k}: relative residual {residual:.2e}"
        scale = np.abs(expected).max() if n else 1.0
        np.testing.assert_allclose(x, expected, rtol=0, atol=DISPLACEMENT_TOL * scale, err_msg=f"step {k}")


def test_registered_under_its_name():
    assert SOLVERS["sksparse"] is CholmodUpdateSolver
    assert isinstance(make_solver("sksparse", CPU), CholmodUpdateSolver)


@pytest.mark.parametrize("adaptive", [True, False])
def test_paper_mode_torn_every_step_matches_scipy(adaptive):
    checked, _, events = _checked_run("paper-fig1b", 24, SolverConfig(sksparse_adaptive=adaptive), mesh_grid=16)
    assert events >= 20
    _assert_every_step_matches(checked)
    s = checked.inner.stats
    if not adaptive:  # where the timed rule leaves the path to the machine, this one is fixed
        assert s.updates >= 16 and s.update_rank > 0  # tears went into the factor as rank updates
        assert s.factorizations <= 4  # only when the spare slots ran out: the stale factor did the rest


def test_a_supernodal_factor_kept_through_tears_matches_scipy():
    """A supernodal factor (the kind of the largest systems) turns simplicial at its first rank
    update; the tears that follow go into it as updates, every step within the tolerance."""
    config = dataclasses.replace(FIXED_PATH, sksparse_simplicial_below=0)
    checked, sim, events = _checked_run("paper-fig1b", 12, config, mesh_grid=12)
    assert events >= 10
    _assert_every_step_matches(checked)
    s = checked.inner.stats
    assert s.updates >= 8 and s.update_rank > 0 and s.factorizations <= 2


def test_matrix_free_product_above_the_threshold_matches_scipy(monkeypatch):
    """Large systems multiply by K through the kernel (LinearSystem.apply) instead of the lower CSC,
    and a solve on the kept factor reads the entries of the touched triangles alone: the whole K
    is assembled only where the solve factors."""
    monkeypatch.setattr(cholmod_update, "MATRIX_FREE_ABOVE", 0)
    checked, _, events = _checked_run("paper-fig1b", 8, FIXED_PATH, mesh_grid=12)
    assert events >= 6
    _assert_every_step_matches(checked)
    assert checked.inner.stats.updates >= 4
    kept = [assembled for *_, factored, iterations, assembled in checked.steps if not factored and iterations]
    assert len(kept) >= 4 and not any(kept)


def test_paper_mode_refactors_on_the_kept_analysis_when_the_pattern_is_unchanged(rng):
    mesh = grid_mesh(1.0, 1.0, 12, 12)
    fixed = mesh.node_position[:, 1] <= 1e-12
    pattern = StiffnessPattern.build(mesh.tri_nodes, ~fixed)
    rhs = rng.normal(size=pattern.free_count)
    dmesh = device_mesh()
    solver = CholmodUpdateSolver(CPU, SolverConfig(sksparse_adaptive=True))
    position = mesh.node_position.copy()
    for k in range(40):  # the nodes drift further each step, as in paper mode
        position += 0.004 * rng.normal(size=position.shape) * (position[:, 1:2] > 0)
        system = linear_system(dmesh, pattern, position.copy(), mesh.tri_nodes, MATERIAL, "truss", rhs=rhs)
        x = pattern.reduce(solver.solve(system).node_displacement)
        expected = pattern.reduce(ScipySolver(CPU).solve(system).node_displacement)
        np.testing.assert_allclose(x, expected, rtol=0, atol=DISPLACEMENT_TOL * np.abs(expected).max(),
                                   err_msg=f"step {k}")
    assert solver.stats.factorizations >= 2  # the drift made refactoring pay ...
    assert solver.stats.analyses == 1  # ... on the one analysis of the unchanged pattern


def test_paper_mode_updates_leave_out_the_drift_and_still_match_scipy():
    """In paper mode a tear's update leaves out the change's directions below sksparse_update_cut
    of its largest (drift since the factor): a smaller rank than the whole change's on the same
    run, every step still within the tolerance."""
    ranks = {}
    for cut in (0.0, SolverConfig().sksparse_update_cut):
        checked, _, events = _checked_run("paper-fig1b", 10, dataclasses.replace(FIXED_PATH, sksparse_update_cut=cut),
                                          mesh_grid=16)
        assert events >= 8
        _assert_every_step_matches(checked)
        ranks[cut] = checked.inner.stats.update_rank
    assert 0 < ranks[SolverConfig().sksparse_update_cut] < ranks[0.0]


def test_elastic_mode_tears_are_rank_updates_and_the_solve_stays_direct():
    # Elastic mode keeps every direction of a change, whatever the cut: the factor stays K's own
    config = dataclasses.replace(FIXED_PATH, sksparse_update_cut=0.5)
    checked, _, events = _checked_run("edge-notch", 10, config, mesh_edge_length=0.02, run_dt=0.3,
                                      run_criterion="paper", run_propagation="step")  # _tearing sets tau
    assert events >= 5
    _assert_every_step_matches(checked)
    s = checked.inner.stats
    assert s.factorizations == 1 and s.updates >= 5
    # The updated factor is K's own: each solve on it is F^-1 b, checked by one matrix-free product,
    # with no CG iteration and no assembly of the whole K
    kept = [(iterations, assembled) for *_, factored, iterations, assembled in checked.steps if not factored]
    assert len(kept) >= 5 and all(k == (0, False) for k in kept)


def test_elastic_mode_direct_solve_above_the_tolerance_goes_on_with_cg(monkeypatch):
    """Where the check of the updated factor's direct solve finds it above the tolerance (here the
    matrix-free product it checks with is scaled by 1 + 1e-6; CG multiplies with the lower CSC),
    the solve goes on with CG on the updated factor and still matches scipy."""
    apply = LinearSystem.apply
    monkeypatch.setattr(LinearSystem, "apply", lambda self, v: (1.0 + 1e-6) * apply(self, v))
    checked, _, events = _checked_run("edge-notch", 6, FIXED_PATH, mesh_edge_length=0.02, run_dt=0.3,
                                      run_criterion="paper", run_propagation="step")
    assert events >= 3
    _assert_every_step_matches(checked)
    kept = [iterations for *_, factored, iterations, _ in checked.steps if not factored]
    assert kept and all(k >= 1 for k in kept)
    assert "direct" in checked.inner.stats.last_phases and "cg" in checked.inner.stats.last_phases


def test_detached_piece_changes_the_dof_prefix_and_still_matches_scipy():
    checked, sim, _ = _checked_run("pull-apart", 60, mesh_grid=8, run_mode="elastic")
    assert sim.detached, "the scene is meant to tear a piece off"
    _assert_every_step_matches(checked)
    sizes = [step[3] for step in checked.steps]
    drop = int(np.argmax(np.diff(sizes) < 0)) + 1  # the step whose system lost the piece's DOFs
    assert sizes[drop] < sizes[drop - 1] and checked.steps[drop][4], "a new prefix is factored afresh"


@pytest.mark.parametrize("mode", ["paper", "elastic"])
def test_resumed_run_matches_scipy_and_repeats_the_uninterrupted_one(mode):
    """A checkpoint drops the kept factor (Simulator.drop_solver_cache) and a resume restores the
    snapshot with a fresh solver: every step after it still equals scipy's solve, and on the
    machine-independent path the resumed run repeats the uninterrupted one bit for bit."""
    sizes = {"mesh_grid": 12} if mode == "paper" else {"mesh_edge_length": 0.02, "run_dt": 0.3,
                                                       "run_criterion": "paper", "run_propagation": "step"}
    name = "paper-fig1b" if mode == "paper" else "edge-notch"

    def simulator():
        return make_scenario(name, run_device="cpu", run_mode=mode, run_solver="sksparse",
                             solver_sksparse_adaptive=False, **sizes).simulator()

    whole = simulator()
    events = _tearing(whole, 5)
    whole.drop_solver_cache()  # the checkpoint
    snapshot = whole.snapshot()
    after = [whole.step().state.node_displacement for _ in range(5)]
    resumed = simulator()
    resumed.restore(snapshot)
    assert isinstance(resumed.solver, CholmodUpdateSolver)
    resumed.solver = checked = Checked(resumed.solver)
    again = [resumed.step().state.node_displacement for _ in range(5)]
    # It tore before and after (counted by crack edges: a cut along lattice lines adds no triangle).
    assert events >= 3 and resumed.model.crack_edges.count > snapshot.model.crack_edges.count
    _assert_every_step_matches(checked)
    assert checked.inner.stats.updates >= 1  # tears after the resume went into the fresh factor
    for a, b in zip(after, again):
        np.testing.assert_array_equal(a, b)


def test_singular_system_is_reported():
    mesh = grid_mesh(1, 1, 3, 3)
    pattern = StiffnessPattern.build(mesh.tri_nodes, np.ones(mesh.node_count, bool))  # nothing fixed
    system = linear_system(device_mesh(), pattern, mesh.node_position, mesh.tri_nodes, MATERIAL, "truss",
                           rhs=np.ones(pattern.free_count))
    with pytest.raises(SingularSystemError, match="not positive definite"):
        CholmodUpdateSolver(CPU).solve(system)


def test_a_singular_system_after_a_good_one_is_reported(rng):
    mesh = grid_mesh(1, 1, 5, 5)
    fixed = mesh.node_position[:, 1] <= 1e-12
    pattern = StiffnessPattern.build(mesh.tri_nodes, ~fixed)
    dmesh = device_mesh()
    good = linear_system(dmesh, pattern, mesh.node_position, mesh.tri_nodes, MATERIAL, "truss",
                         rhs=rng.normal(size=pattern.free_count))
    solver = CholmodUpdateSolver(CPU)
    solver.solve(good)
    negative = dataclasses.replace(good)
    negative.values = -good.values  # the same pattern, K negative definite
    with pytest.raises(SingularSystemError, match="not positive definite"):
        solver.solve(negative)


def test_lower_matrix_follows_rebuilds_as_a_fresh_build(rng):
    """Followed through a run's rebuilds, the lower CSC multiplies and sums as the pattern's own
    matrix does; following a successor by the entries it rewrote (pattern.rewritten) lands every
    entry where comparing all of them does (a copy of the pattern, which has no parent)."""
    sim = make_scenario("paper-fig1b", mesh_grid=12, material_tau=0.3, run_device="cpu").simulator()
    lower, compared, followed, by_parent = None, None, 0, 0
    for _ in range(12):
        sim.step()
        pattern = sim.next_system().pattern
        values = rng.normal(size=pattern.nnz)
        try:
            by_parent += lower is not None and pattern.parent == lower.followed
            lower.follow(pattern)
            lower.follow(pattern)  # the pattern followed last: nothing to do
            compared.follow(dataclasses.replace(pattern))
            followed += 1
        except (AttributeError, ValueError):  # the first pattern, or one that is no successor
            lower, compared = LowerMatrix(pattern), LowerMatrix(dataclasses.replace(pattern))
        assert dataclasses.replace(pattern).parent is None
        np.testing.assert_array_equal(lower.slot, compared.slot)
        np.testing.assert_array_equal(lower.apart, compared.apart)
        np.testing.assert_array_equal(lower.apart, np.flatnonzero(lower.slot == lower.slots))  # kept incrementally
        np.testing.assert_array_equal(lower.indices, compared.indices)
        dense = pattern.to_scipy(values).toarray()
        n = pattern.free_count
        x = rng.normal(size=n)
        np.testing.assert_allclose(lower.product(values, n)(x), dense @ x, rtol=1e-12, atol=1e-12 * np.abs(dense).max())
        lower.merge(n)  # the entries kept apart (the appended DOFs' rows) get slots of their own
        assert lower.apart_count == 0
        csc = lower.csc(values).toarray()
        np.testing.assert_allclose(csc + np.tril(csc, -1).T, dense, rtol=1e-12, atol=1e-12 * np.abs(dense).max())
        compared.merge(n)
    assert sim.model.tri_count > 2 * 11 * 11 and followed >= 6  # it tore, and followed the rebuilds
    assert by_parent >= 6  # most by the rewritten entries alone


def test_the_solver_table_reaches_it():
    sim = make_scenario("pull-apart", "solver.sksparse_rtol=1e-8", "solver.sksparse_spare_min=5",
                        "solver.sksparse_adaptive=false", "solver.sksparse_refactor_after=3", mesh_grid=8,
                        run_device="cpu", run_solver="sksparse", solver_sksparse_simplicial_below=7).simulator()
    s = sim.solver
    assert isinstance(s, CholmodUpdateSolver)
    assert (s.rtol, s.spare_min, s.adaptive, s.simplicial_below, s.refactor_after) == (1e-8, 5, False, 7, 3)


def test_without_scikit_sparse_the_solver_is_refused_with_the_package_named(monkeypatch):
    monkeypatch.setattr(cholmod_update, "cholmod", None)  # as where scikit-sparse is not installed
    assert not cholmod_update.available()
    with pytest.raises(InputError, match=r"needs scikit-sparse: pip install 'warp-paper\[sksparse\]'"):
        CholmodUpdateSolver(CPU)
    with pytest.raises(InputError, match="run.solver: solver 'sksparse' needs scikit-sparse"):
        make_scenario("pull-apart", mesh_grid=8, run_device="cpu", run_solver="sksparse")


def test_cli_resume_with_sksparse_repeats_the_run_and_agrees_with_scipy(tmp_path, capsys):
    """`warp-paper run --solver sksparse --checkpoint-every` then `resume` from a checkpoint: the
    resumed states are the uninterrupted run's bit for bit (the machine-independent path), and
    within the solve's tolerance of the same run solved by scipy."""
    from warp_paper.app.cli import main
    from warp_paper.app.state_files import read_state

    common = ["run", "--scenario", "pull-apart", "--grid", "8", "--steps", "30", "--set", "material.tau=1.2",
              "--save-states", "--checkpoint-every", "10", "--quiet"]
    assert main([*common, "--solver", "sksparse", "--set", "solver.sksparse_adaptive=false",
                 "--out", str(tmp_path / "full")]) == 0
    assert main([*common, "--solver", "scipy", "--out", str(tmp_path / "scipy")]) == 0
    checkpoint = tmp_path / "full" / "checkpoints" / "step_00010.npz"
    assert main(["resume", str(checkpoint), "--out", str(tmp_path / "resumed"), "--quiet"]) == 0
    capsys.readouterr()
    summary = json.loads((tmp_path / "full" / "summary.json").read_text())
    assert summary["solver"] == "sksparse" and len(summary["events"]) >= 10 and summary["final"]["pieces"] > 1

    def states(out):
        return {f.name: read_state(f) for f in sorted((out / "states").glob("*.npz"))}

    full, resumed, scipy = states(tmp_path / "full"), states(tmp_path / "resumed"), states(tmp_path / "scipy")
    assert resumed and set(resumed) <= set(full) == set(scipy)
    for name, state in resumed.items():
        for key in ("tri_nodes", "node_position", "node_displacement"):
            np.testing.assert_array_equal(state[key], full[name][key], err_msg=f"{name}:{key}")
    for name, state in full.items():
        np.testing.assert_array_equal(state["tri_nodes"], scipy[name]["tri_nodes"], err_msg=name)  # the same tears
        u, expected = state["node_displacement"], scipy[name]["node_displacement"]
        np.testing.assert_allclose(u, expected, rtol=0, atol=DISPLACEMENT_TOL * np.abs(expected).max(), err_msg=name)


def test_default_on_the_cpu_is_sksparse_for_large_sheets_where_installed(monkeypatch):
    from warp_paper.simulation.config import GPU_SOLVER_FROM, SKSPARSE_FROM
    from warp_paper.simulation.simulator import default_solver

    below, at = SKSPARSE_FROM // 2 - 1, SKSPARSE_FROM // 2  # node counts (2 DOFs a node)
    assert default_solver(below, gpu=False) == "cholmod"
    assert default_solver(at, gpu=False) == "sksparse"
    assert SKSPARSE_FROM < GPU_SOLVER_FROM  # a GPU keeps its own rule: host CHOLMOD below GPU_SOLVER_FROM
    assert default_solver(at, gpu=True) == "cholmod"
    assert default_solver(GPU_SOLVER_FROM // 2 - 1, gpu=True) == "cholmod"
    assert default_solver(GPU_SOLVER_FROM // 2, gpu=True) == "warp-amg"
    monkeypatch.setattr(cholmod_update, "cholmod", None)  # as where scikit-sparse is not installed
    assert default_solver(at, gpu=False) == "cholmod"


def test_cli_without_scikit_sparse_exits_2_with_one_line_and_writes_nothing(tmp_path):
    """Where scikit-sparse cannot be imported (a stand-in package that raises ImportError is put
    first on the path), `--solver sksparse` is bad input, named before any work."""
    import os
    import subprocess
    import sys

    blocker = tmp_path / "path" / "sksparse"
    blocker.mkdir(parents=True)
    (blocker / "__init__.py").write_text("raise ImportError('scikit-sparse is not installed here')\n")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path / "path"), os.environ.get("PYTHONPATH", "")]))
    out = tmp_path / "out"
    done = subprocess.run([sys.executable, "-m", "warp_paper", "run", "--scenario", "pull-apart", "--grid", "8",
                           "--solver", "sksparse", "--out", str(out)], env=env, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "run.solver" in lines[0] and "pip install 'warp-paper[sksparse]'" in lines[0]
    assert not out.exists()
