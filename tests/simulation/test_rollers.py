"""Rollers: a fixed region may fix one DOF (docs/method.md section 20)."""

import numpy as np
import pytest

from warp_paper.app.checkpoint import load_checkpoint
from warp_paper.app.config import build
from warp_paper.app.runner import Run, RunOptions, resume
from warp_paper.app.state_files import read_state
from warp_paper.errors import InputError
from warp_paper.fem.constraints import piece_held_by_dofs
from warp_paper.model import Control, NodeMap

W, H, T, E, NU = 0.1, 0.2, 1e-4, 3.0e9, 0.3
FORCE = 20.0  # total pull on the top edge [N]


def strip_config(bottom=None, **run):
    """A W x H Triangle strip: bottom edge on y-rollers, its left corner pinned in x, top pulled up."""
    fixed = bottom if bottom is not None else [{"edge": "bottom", "dofs": "y"}, {"box": [0, 0, 0, 0], "dofs": "x"}]
    return {
        "mesh": {"kind": "polygon", "outline": [[0, 0], [W, 0], [W, H], [0, H]], "edge_length": 0.012},
        "material": {"E": E, "t": T, "nu": NU, "tau": 1e30},
        "boundary": {"fixed": fixed},
        "load": {"loads": [{"edge": "top", "total_force": [0.0, FORCE]}]},
        "run": {"mode": "elastic", "element": "cst", "dt": 1.0, **run},
    }


@pytest.mark.parametrize("solver", ["cholmod", "scipy", "warp-cg", "warp-amg"])
def test_a_strip_on_rollers_is_in_exact_uniaxial_tension(solver):
    sc = build("strip", strip_config(solver=solver, device="cpu"))
    rec = sc.simulator().step()
    sigma = FORCE / (W * T)
    stress = rec.state.tri_stress
    np.testing.assert_allclose(stress[:, 1, 1], sigma, rtol=1e-9)
    np.testing.assert_allclose(stress[:, 0, 0], 0.0, atol=1e-9 * sigma)
    np.testing.assert_allclose(stress[:, 0, 1], 0.0, atol=1e-9 * sigma)
    x = sc.model.node_rest_position
    eps = sigma / E
    # Free lateral contraction about the pinned corner: u = (-nu eps x, eps y), exactly linear.
    np.testing.assert_allclose(rec.state.node_displacement, np.column_stack([-NU * eps * x[:, 0], eps * x[:, 1]]),
                               rtol=0, atol=1e-9 * eps * H)


def test_a_roller_fixes_only_its_dof_and_records_it():
    sc = build("strip", strip_config())
    control = sc.control
    bottom = sc.model.node_rest_position[:, 1] < 1e-12
    inner = bottom & (sc.model.node_rest_position[:, 0] > 0)
    assert control.node_fixed_dof[bottom, 1].all() and not control.node_fixed_dof[inner, 0].any()
    assert control.node_fixed.sum() == 1  # only the pinned corner has both DOFs fixed
    rec = sc.simulator().step()
    np.testing.assert_array_equal(rec.node_fixed_dof, control.node_fixed_dof)
    assert np.all(rec.state.node_displacement[bottom, 1] == 0.0)
    assert np.any(rec.state.node_displacement[bottom, 0] != 0.0)


def test_rollers_that_leave_a_rigid_motion_are_refused():
    with pytest.raises(InputError, match="rigid motion"):
        build("strip", strip_config(bottom=[{"edge": "bottom", "dofs": "y"}]))  # free to slide in x
    with pytest.raises(InputError, match="dofs"):
        build("strip", strip_config(bottom=[{"edge": "bottom", "dofs": "z"}]))


def test_a_prescribed_displacement_on_rollers_moves_only_its_dof():
    config = strip_config()
    config["load"] = {"loads": [{"edge": "top", "displacement": [0.0, 1e-4], "dofs": "y"}]}
    sc = build("strip", config)
    rec = sc.simulator().step()
    eps = 1e-4 / H
    x = sc.model.node_rest_position
    np.testing.assert_allclose(rec.state.node_displacement, np.column_stack([-NU * eps * x[:, 0], eps * x[:, 1]]),
                               rtol=0, atol=1e-9 * eps * H)


def test_copies_of_a_roller_keep_its_dof_flags():
    fixed_dof = np.array([[False, True], [True, True], [False, False], [True, False]])
    control = Control(fixed_dof.all(axis=1), np.zeros((4, 2)), node_fixed_dof=fixed_dof)
    # Node 4 copies node 0 (a roller), node 5 lies between the rollers 0 and 3, node 6 between 0 and 1.
    node_map = NodeMap(4, np.array([[0, 0], [0, 3], [0, 1]]), np.array([0.0, 0.5, 0.5]))
    out = control.remapped(node_map)
    np.testing.assert_array_equal(out.node_fixed_dof[4:], [[False, True], [False, False], [False, True]])
    np.testing.assert_array_equal(out.node_fixed, out.node_fixed_dof.all(axis=1))


def test_node_fixed_must_agree_with_the_fixed_dofs():
    with pytest.raises(InputError, match="node_fixed"):
        Control(np.array([True, False]), np.zeros((2, 2)), node_fixed_dof=np.array([[True, False], [False, False]]))


def test_a_roller_strip_resumes_with_its_rollers(tmp_path):
    sc = build("strip", dict(strip_config(), run={"mode": "elastic", "element": "cst", "dt": 1.0, "steps": 2}))
    run = Run(sc, RunOptions(out_dir=tmp_path / "a", checkpoint_every=1))
    run.execute()
    checkpoint = load_checkpoint(tmp_path / "a" / "checkpoints" / "step_00001.npz")
    resumed = resume(checkpoint, RunOptions(out_dir=tmp_path / "b"))
    np.testing.assert_array_equal(resumed.simulator.control.node_fixed_dof, sc.control.node_fixed_dof)


def test_a_state_file_holds_the_fixed_dofs_and_the_score(tmp_path):
    sc = build("strip", dict(strip_config(), run={"mode": "elastic", "element": "cst", "dt": 1.0, "steps": 1}))
    Run(sc, RunOptions(out_dir=tmp_path, save_states=True)).execute()
    state = read_state(tmp_path / "states" / "step_00000.npz")
    np.testing.assert_array_equal(state["node_fixed_dof"], sc.control.node_fixed_dof)
    assert state["node_score"].shape == (sc.model.node_count,) and state["node_score"].dtype == np.float64


def test_a_sheet_without_rollers_keeps_its_pattern():
    # node_fixed alone means both DOFs: the same reduced system as before rollers existed.
    sc = build("strip", strip_config(bottom=[{"edge": "bottom"}]))
    sim = sc.simulator()
    rec = sim.step()
    assert not sc.control.has_rollers
    assert sim.next_system().pattern.free_count == 2 * int((~sc.control.node_fixed).sum())
    assert np.all(rec.state.node_displacement[sc.control.node_fixed] == 0.0)


def test_held_by_dofs_is_the_rank_of_the_rigid_motions():
    position = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    one = np.zeros(4, np.int64)
    fixed = np.zeros((4, 2), bool)
    fixed[0] = True  # a pin: rotation left
    assert not piece_held_by_dofs(one, fixed, position)[0]
    fixed[1, 1] = True  # and a y-roller beside it: held
    assert piece_held_by_dofs(one, fixed, position)[0]
    fixed[:] = False
    fixed[:, 1] = True  # y-rollers everywhere: free to slide in x
    assert not piece_held_by_dofs(one, fixed, position)[0]
    fixed[2, 0] = True  # one x-roller too: held
    assert piece_held_by_dofs(one, fixed, position)[0]
    two = np.array([0, 0, 1, 1])
    np.testing.assert_array_equal(piece_held_by_dofs(two, fixed, position), [False, True])
