"""Whole steps: a tearing run on every device matches the CPU run; modes, selection, drag."""

import numpy as np
import pytest
from helpers import PAPER_PULL_APART, make_scenario

from warp_paper.fracture.selection import select_events
from warp_paper.simulation import RunConfig


def _sim(preset, device, *sets):
    paper = PAPER_PULL_APART if preset == "pull-apart" else ()  # the paper's tearing scene
    return make_scenario(preset, *paper, *sets, run_device=device).simulator()


def test_tearing_run_matches_cpu(device):
    ref, sim = _sim("pull-apart", "cpu", "mesh.grid=10"), _sim("pull-apart", device, "mesh.grid=10")
    if device != "cpu":  # the CPU solver on both, so the comparison is of the kernels and the data path
        sim.solver = type(ref.solver)(sim.device)
    for _ in range(12):
        a, b = ref.step(), sim.step()
        assert [e.node for e in a.events] == [e.node for e in b.events]
        np.testing.assert_allclose(b.state.node_separation, a.state.node_separation, rtol=1e-9,
                                   atol=1e-9 * np.abs(a.state.node_separation).max())
    assert ref.model.tri_count > 162  # it tore
    np.testing.assert_array_equal(sim.model.tri_nodes, ref.model.tri_nodes)


def test_kept_records_hold_their_own_analysis(device):
    """Records kept over later steps (whose analyses reuse the device buffers) still give their
    own step's stresses and separation: those of a fresh analysis of the recorded configuration."""
    from helpers import analysis

    sim = _sim("pull-apart", device, "mesh.grid=8")
    records = [sim.step(keep_model=True) for _ in range(6)]
    assert sum(len(r.events) for r in records) > 0  # it tore, so the meshes differ between records
    fresh = analysis("cpu")
    for rec in records:
        s = rec.state
        expected = fresh.evaluate(s.node_position, rec.model.tri_nodes, s.node_displacement, rec.model.material,
                                  sim.config.element)
        for key in ("tri_stress", "tri_stress_tensile", "node_force_compressive", "node_separation"):
            want = getattr(expected, key)
            np.testing.assert_allclose(getattr(s, key), want, rtol=1e-9, atol=1e-9 * np.abs(want).max(), err_msg=key)
    assert sim.state.tri_stress is None  # the advanced state has no analysis yet


def test_elastic_mode_ramps_the_load():
    sim = _sim("edge-notch", "cpu", "mesh.edge_length=0.02", "material.tau=1e30")
    r1, r2 = sim.step(), sim.step()
    assert r2.load_factor == pytest.approx(2 * r1.load_factor)
    np.testing.assert_allclose(r2.state.node_displacement, 2 * r1.state.node_displacement, rtol=1e-9, atol=1e-18)
    np.testing.assert_array_equal(r1.state.node_position, sim.model.node_rest_position)


def test_paper_mode_accumulates_deformation():
    sim = _sim("paper-fig1b", "cpu", "mesh.grid=8", "material.tau=1e30")
    r1 = sim.step()
    np.testing.assert_allclose(sim.state.node_position, r1.state.node_position + r1.state.node_displacement)
    r2 = sim.step()
    np.testing.assert_array_equal(r2.state.node_position, r1.state.node_position + r1.state.node_displacement)


def test_torn_paper_step_moves_then_remaps_the_state(monkeypatch):
    """A paper-mode step that tears rebuilds first and moves the nodes at their new count: the
    state is, bit for bit, the moved state followed through the rebuild by State.remapped."""
    from warp_paper.model import State
    from warp_paper.simulation import simulator

    sim = _sim("pull-apart", "cpu", "mesh.grid=10")
    maps, rebuild = [], simulator.rebuild

    def spy(model, events):
        model, node_map = rebuild(model, events)
        maps.append(node_map)
        return model, node_map

    monkeypatch.setattr(simulator, "rebuild", spy)
    torn = 0
    for _ in range(8):
        before, count = sim.state, len(maps)
        rec = sim.step()
        moved = State(before.node_position + rec.state.node_displacement,
                      before.node_displacement + rec.state.node_displacement)
        if len(maps) > count:
            torn += 1
            moved = moved.remapped(maps[-1])
        for key in ("node_position", "node_displacement"):
            np.testing.assert_array_equal(getattr(sim.state, key), getattr(moved, key), err_msg=key)
        assert sim.state.step == rec.step + 1 and sim.state.node_position.shape == (sim.model.node_count, 2)
    assert torn >= 2


def test_prescribed_displacements_are_met_with_equilibrium_inside():
    """Fixed nodes with a prescribed displacement: the solve gives them exactly that (scaled by
    the load factor), and every free DOF is in equilibrium under K u (no load is applied)."""
    import reference as ref

    from warp_paper import Control, Material, Model, grid_mesh
    from warp_paper.simulation import Simulator

    model = Model.from_mesh(grid_mesh(1.0, 1.0, 6, 6), Material(E=3.0e9, A=1.0e-6, t=1.0e-4, nu=0.3, tau=1e30))
    y = model.node_rest_position[:, 1]
    fixed = (y <= 1e-9) | (y >= 1.0 - 1e-9)
    disp = np.zeros((model.node_count, 2))
    disp[y >= 1.0 - 1e-9] = [2e-5, 1e-4]  # the top row pulled up and sideways; the bottom held
    control = Control(node_fixed=fixed, node_load=np.zeros((model.node_count, 2)), node_fixed_displacement=disp)
    sim = Simulator(model, control, RunConfig(mode="elastic", dt=0.5, device="cpu"))
    rec = sim.step()
    u = rec.state.node_displacement
    np.testing.assert_allclose(u[fixed], disp[fixed] * rec.load_factor, rtol=1e-12)
    m = model.material
    K = ref.global_stiffness(model.node_rest_position, model.tri_nodes, m.E, m.A, m.t, m.nu, sim.config.element)
    force = (K @ u.reshape(-1)).reshape(-1, 2)
    assert np.abs(u[~fixed]).max() > 1e-6  # the inside moved
    np.testing.assert_allclose(force[~fixed], 0.0, atol=1e-9 * np.abs(force[fixed]).max())
    np.testing.assert_allclose(force[fixed].sum(axis=0), 0.0, atol=1e-9 * np.abs(force[fixed]).max())


def test_select_events_best_first_and_independent():
    tri = np.array([[0, 1, 2], [1, 3, 2], [3, 4, 2], [4, 5, 6]])
    score = np.array([0.5, 3.0, 2.5, 1.5, 0.1, 1.2, 0.0])
    normal = np.tile([1.0, 0.0], (7, 1))
    assert [e.node for e in select_events(score, score, normal, tri, 1)] == [1]
    # 2 shares a triangle with 1; 3 too; 5 does not.
    assert [e.node for e in select_events(score, score, normal, tri, 3)] == [1, 5]


def test_drag_pulls_the_node_toward_the_target():
    sim = _sim("paper-fig1b", "cpu", "mesh.grid=8", "material.tau=1e30", "load.loads=[]")
    node = int(np.argmax(sim.model.node_rest_position[:, 1] + sim.model.node_rest_position[:, 0]))
    start = sim.state.node_position[node].copy()
    sim.set_drag(node, start + [0.01, 0.0], stiffness=1e3)
    sim.step()
    assert sim.state.node_position[node, 0] > start[0]
    sim.set_drag(None)
    assert sim.drag is None


def test_config_validation_names_the_field():
    from warp_paper.errors import InputError

    with pytest.raises(InputError, match="run.events_per_step"):
        RunConfig(events_per_step=0)
    with pytest.raises(InputError, match="run.device"):
        RunConfig(device="tpu")


def test_records_keep_their_load_whatever_the_caller_does_with_theirs(scenario):
    sc = scenario("pull-apart", *PAPER_PULL_APART, mesh_grid=8, run_device="cpu")
    sim = sc.simulator()
    rec = sim.step()
    want = rec.node_load.copy()
    sc.control.node_load *= 0.0  # the caller's own control array
    np.testing.assert_array_equal(rec.node_load, want)
    with pytest.raises(ValueError, match="read-only"):
        rec.node_load[0] = 1.0  # a record cannot change the simulation's load either
    # the simulation kept its own copy: the next step's total load is the first one's (a rebuild
    # shares a cut node's load among its copies)
    np.testing.assert_allclose(sim.step().node_load.sum(axis=0), want.sum(axis=0), rtol=1e-12,
                               atol=1e-12 * np.abs(want).sum())


def test_the_solver_table_reaches_the_solver():
    """[solver] keys given on the command line's --set are the options the step's solver runs with."""
    amg = _sim("pull-apart", "cpu", "mesh.grid=8", 'run.solver="warp-amg"', "solver.amg_sweeps=3",
               "solver.amg_rtol=1e-7", 'solver.amg_precision="float64"').solver
    assert (amg.cg.settings.sweeps, amg.cg.settings.rtol, amg.options.precision) == (3, 1e-7, "float64")
    cholmod = _sim("pull-apart", "cpu", "mesh.grid=8", "solver.cholmod_refactor_below=0",
                   "solver.cholmod_max_rank=7").solver
    assert (cholmod.refactor_below, cholmod.max_rank) == (0, 7)
    sim = _sim("pull-apart", "cpu", "mesh.grid=8", "solver.cholmod_refactor_below=0")
    sim.step()
    sim.drop_solver_cache()  # a checkpoint's fresh solver keeps the options
    assert sim.solver.refactor_below == 0


@pytest.mark.parametrize("solver", ["cholmod", "warp-amg"])
def test_a_control_put_in_place_is_read_by_the_next_step(solver):
    """A control replaced between steps (no rebuild in between) is read whole: a node it fixes
    leaves the solve at once and stays put; a control of another node count is refused."""
    from dataclasses import replace

    from warp_paper.errors import InputError

    sim = make_scenario("pull-apart", *PAPER_PULL_APART, mesh_grid=12, run_device="cpu", run_solver=solver,
                        material_tau=1e30).simulator()
    sim.step()
    sim.step()  # no tear: the pattern is current
    node = int(np.flatnonzero(~sim.control.node_fixed & (np.abs(sim.state.node_displacement).sum(axis=1) > 0))[0])
    fixed, fixed_dof = sim.control.node_fixed.copy(), sim.control.node_fixed_dof.copy()
    fixed[node], fixed_dof[node] = True, True
    sim.control = replace(sim.control, node_fixed=fixed, node_fixed_dof=fixed_dof)
    pattern = sim.next_system().pattern
    assert pattern.dof_free[2 * node] == -1 and pattern.dof_free[2 * node + 1] == -1
    record = sim.step()
    assert record.state.node_displacement[node].tolist() == [0.0, 0.0]
    assert record.node_fixed[node]
    other = make_scenario("pull-apart", *PAPER_PULL_APART, mesh_grid=8, run_device="cpu").control
    with pytest.raises(InputError, match="control has .* nodes, the model"):
        sim.control = other
    assert sim.control.node_fixed[node]  # the refused control left the current one in place
