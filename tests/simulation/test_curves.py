"""Load-displacement curves (warp_paper/simulation/curves.py, docs/method.md section 23): each
step's reactions at the supported regions and mean displacements of the load regions, checked
against equilibrium, linearity and mirror symmetry at two mesh sizes, and the regions followed
through rebuilds (warp_paper/model.py Regions)."""

import json

import numpy as np
import pytest

from warp_paper.app.config import build
from warp_paper.app.runner import Run, RunOptions
from warp_paper.model import NodeMap, Region, Regions


def run_summary(sc):
    run = Run(sc, RunOptions())
    return run, run.execute()


def held_steps(summary):
    """The steps before the first piece came loose (their loads are all solved for)."""
    loose = [d["step"] for d in summary["detached_pieces"]]
    return [s for s in summary["steps"] if s["pieces"] == 1 and (not loose or s["step"] < min(loose))]


@pytest.mark.parametrize("element", ["cst", "truss"])
@pytest.mark.parametrize("edge_length", [0.02, 0.016])
def test_the_reactions_balance_the_applied_load_at_every_step_of_a_tearing_elastic_run(scenario, element,
                                                                                         edge_length):
    _, summary = run_summary(scenario("center-crack", mesh_edge_length=edge_length, run_element=element,
                                      run_steps=70))
    steps = held_steps(summary)
    assert len(steps) >= 20 and sum(e["step"] < steps[-1]["step"] for e in summary["events"]) >= 3  # torn steps too
    for s in steps:
        load, reaction = np.array(s["load_total"]), np.array(s["reaction_total"])
        np.testing.assert_allclose(reaction, -load, rtol=0, atol=1e-9 * np.abs(load).max(), err_msg=f"step {s['step']}")
        # One fixed region: it holds every reaction; the load region's load is the factor times its force.
        np.testing.assert_array_equal(s["regions"]["boundary.fixed[0]"]["reaction"], s["reaction_total"])
        np.testing.assert_allclose(s["regions"]["load.loads[0]"]["load"], np.array([0.0, 40.0]) * s["load_factor"],
                                   rtol=1e-14)
    assert summary["regions"] == [{"name": "boundary.fixed[0]", "kind": "fixed"},
                                  {"name": "load.loads[0]", "kind": "force", "force": [0.0, 40.0]}]


def test_paper_mode_balances_each_steps_load_too(scenario):
    _, summary = run_summary(scenario("pull-apart", mesh_grid=10, run_steps=12))
    assert summary["events"]
    for s in held_steps(summary):
        loads = [np.array(s["regions"][f"load.loads[{k}]"]["load"]) for k in (0, 1)]
        np.testing.assert_allclose(loads, [[-8.0, 0.0], [8.0, 0.0]], rtol=1e-14)
        np.testing.assert_allclose(s["reaction_total"], -np.array(s["load_total"]), rtol=0, atol=1e-9 * 16)


@pytest.mark.parametrize("edge_length", [0.02, 0.016])
def test_the_curve_is_linear_in_the_load_factor_before_the_first_fracture(scenario, edge_length):
    _, summary = run_summary(scenario("center-crack", mesh_edge_length=edge_length, run_steps=40))
    first = summary["events"][0]["step"]
    assert first >= 5
    before = summary["steps"][:first + 1]  # the fracturing step's analysis is still the untorn sheet
    factor = np.array([s["load_factor"] for s in before])
    for region, key in [("load.loads[0]", "displacement"), ("boundary.fixed[0]", "reaction"),
                        ("load.loads[0]", "load")]:
        values = np.array([s["regions"][region][key] for s in before])
        per_factor = values / factor[:, None]
        np.testing.assert_allclose(per_factor, np.broadcast_to(per_factor[-1], per_factor.shape), rtol=1e-9,
                                   atol=1e-12 * np.abs(per_factor).max(), err_msg=f"{region} {key}")
    assert before[-1]["regions"]["load.loads[0]"]["displacement"][1] > 0  # pulled up, it moves up


def symmetric(grid):
    """A sheet held by two mirrored halves of its bottom edge and pulled up at its top (an odd
    grid mirrors onto itself)."""
    return {
        "mesh": {"kind": "alternating", "width": 0.2, "height": 0.16, "grid": grid},
        "material": {"E": 3.0e9, "t": 1.0e-4, "nu": 0.3, "tau": 1e30},
        "boundary": {"fixed": [{"edge": "bottom", "box": [0.0, 0.0, 0.0999, 1.0]},
                               {"edge": "bottom", "box": [0.1001, 0.0, 0.2, 1.0]}]},
        "load": {"loads": [{"edge": "top", "total_force": [0.0, 10.0]}]},
        "run": {"mode": "elastic", "element": "cst", "steps": 3},
    }


@pytest.mark.parametrize("grid", [9, 15])
def test_a_mirror_symmetric_sheet_splits_its_reaction_into_mirrored_halves(grid):
    run, summary = run_summary(build("symmetric", symmetric(grid)))
    model = run.simulator.model
    mirrored = model.node_rest_position * [-1.0, 1.0] + [0.2, 0.0]
    image = {tuple(p): k for k, p in enumerate(np.round(model.node_rest_position, 12).tolist())}
    to = np.array([image[tuple(p)] for p in np.round(mirrored, 12).tolist()])
    assert {frozenset(t) for t in to[model.tri_nodes].tolist()} == {frozenset(t) for t in model.tri_nodes.tolist()}
    for s in summary["steps"]:
        left, right = (np.array(s["regions"][f"boundary.fixed[{k}]"]["reaction"]) for k in (0, 1))
        load = 10.0 * s["load_factor"]
        np.testing.assert_allclose(left, [-right[0], right[1]], atol=1e-9 * load)  # mirror images
        np.testing.assert_allclose(left[1] + right[1], -load, rtol=1e-9)
        assert abs(left[0]) > 1e-3 * load  # Poisson contraction pulls the halves in: a real x reaction
        u = s["regions"]["load.loads[0]"]["displacement"]
        assert abs(u[0]) < 1e-9 * abs(u[1])  # the pulled edge moves straight up on average


def test_a_displacement_controlled_edge_reports_the_force_that_moves_it():
    config = json.loads(json.dumps(symmetric(9)))
    config["boundary"]["fixed"] = [{"edge": "bottom"}]
    config["load"]["loads"] = [{"edge": "top", "displacement": [0.0, 1e-4]}]
    _, summary = run_summary(build("displaced", config))
    assert summary["regions"][1] == {"name": "load.loads[0]", "kind": "displacement", "displacement": [0.0, 1e-4]}
    for s in summary["steps"]:
        top, bottom = s["regions"]["load.loads[0]"], s["regions"]["boundary.fixed[0]"]
        np.testing.assert_allclose(top["displacement"], [0.0, 1e-4 * s["load_factor"]], rtol=1e-12, atol=1e-18)
        assert top["reaction"][1] > 0  # the top is pulled up by its support
        np.testing.assert_allclose(np.add(top["reaction"], bottom["reaction"]), 0.0, atol=1e-9 * top["reaction"][1])
        assert s["load_total"] == [0.0, 0.0]
        np.testing.assert_allclose(s["reaction_total"], 0.0, atol=1e-9 * top["reaction"][1])


def test_a_per_node_force_counts_once_per_node_in_the_regions_total(scenario):
    sc = scenario("pull-apart", mesh_grid=8, run_steps=1, load_loads=[{"edge": "top", "force": [0.0, 0.5]}])
    nodes = sc.control.regions.members(1)
    assert sc.control.regions.regions[1] == Region("load.loads[0]", "force", (0.0, 0.5 * len(nodes)))
    np.testing.assert_allclose(sc.control.node_load[nodes].sum(axis=0), [0.0, 0.5 * len(nodes)])


def test_the_regions_follow_every_rebuild(scenario):
    """Through a run that tears the loaded edge: every fixed node, and only those, is in the fixed
    region; each region's weights sum to one; each load region's nodes carry exactly its load."""
    sim = scenario("pull-apart", mesh_grid=10).simulator()
    start = np.diff(sim.control.regions.offset)
    for _ in range(25):
        sim.step()
        control, regions = sim.control, sim.control.regions
        assert regions.node_count == sim.model.node_count
        entry_region = regions.entry_region
        np.testing.assert_array_equal(np.unique(regions.members(0)), np.flatnonzero(control.node_fixed))
        np.testing.assert_allclose(np.bincount(entry_region, regions.weight), 1.0, rtol=1e-12)
        for k, total in ((1, [-8.0, 0.0]), (2, [8.0, 0.0])):
            nodes = regions.members(k)
            assert len(np.unique(nodes)) == len(nodes)
            np.testing.assert_allclose(control.node_load[nodes].sum(axis=0), total, rtol=1e-12, atol=1e-12)
        loaded = np.flatnonzero(np.abs(control.node_load).sum(axis=1) > 0)
        assert set(loaded) <= set(regions.node[(entry_region == 1) | (entry_region == 2)])
    grown = np.diff(sim.control.regions.offset) - start
    assert len(sim.events) >= 10 and grown[1:].sum() > 0, "the crack copied nodes of a load region"


def test_the_remap_rules_on_a_hand_made_rebuild():
    # Nodes 0-3 fixed in two regions (0, 1 | 2, 3), 4-5 loaded; appended: 6 a copy of 1, 7 a copy of
    # 4, 8 and 9 copies of 5, 10 inserted between 0 and 1, 11 between 1 and 2 (no region holds
    # both: it joins both), 12 between 4 and 5 (loaded: it carries no load, joins no region).
    regions = Regions.of([(Region("boundary.fixed[0]", "fixed"), [0, 1]),
                          (Region("boundary.fixed[1]", "fixed"), [2, 3]),
                          (Region("load.loads[0]", "force", (0.0, 6.0)), [4, 5])], 6)
    source = np.array([[1, 1], [4, 4], [5, 5], [5, 5], [0, 1], [1, 2], [4, 5]])
    weight = np.array([0.0, 0.0, 0.0, 0.0, 0.5, 0.5, 0.5])
    out = regions.remapped(NodeMap(6, source, weight))
    members = [dict(zip(out.members(k).tolist(), out.weight[out.offset[k]:out.offset[k + 1]].tolist()))
               for k in range(3)]
    assert members[0] == {0: 0.5, 1: 0.25, 6: 0.25, 10: 0.0, 11: 0.0}
    assert members[1] == {2: 0.5, 3: 0.5, 11: 0.0}
    assert members[2] == {4: 0.25, 7: 0.25, 5: 0.5 / 3, 8: 0.5 / 3, 9: 0.5 / 3}
    assert out.node_count == 13 and out.regions == regions.regions
    assert regions.remapped(NodeMap(6)).node_count == 6  # a rebuild that appended nothing


def test_a_python_run_keeps_each_records_model_and_a_single_step_does_not(scenario):
    sim = scenario("pull-apart", mesh_grid=8).simulator()
    records = sim.run(6)
    assert all(r.model is not None and r.model.tri_count == r.tri_count for r in records)
    assert records[0].model.node_count < sim.model.node_count  # the run tore the mesh under its records
    assert sim.step().model is None and all(r.model is None for r in sim.run(2, keep_model=False))
