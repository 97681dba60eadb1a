"""The material criterion and equilibrium propagation (docs/method.md sections 15 and 19)."""

import json

import numpy as np
import pytest

from warp_paper.app import validate as v
from warp_paper.app.config import apply_overrides, build, load_config
from warp_paper.app.runner import Run, RunOptions
from warp_paper.errors import InputError
from warp_paper.fracture.propagation import select_tied
from warp_paper.mesh import grid_mesh
from warp_paper.model import Material
from warp_paper.simulation import RunConfig


def _scores_at(config: dict, factors) -> list:
    """node_score of the first step of a scene at each load factor (dt = factor, rate 1)."""
    out = []
    for lam in factors:
        sim = build("scene", dict(config, run=dict(config["run"], dt=lam, equilibrium_cap=1))).simulator()
        out.append(sim.step().node_score)
    return out


@pytest.mark.parametrize("criterion", ["material", "paper", "scaled"])
def test_node_score_is_proportional_to_the_load(criterion):
    """Homogeneous of degree 1 in elastic mode, for every criterion (at loads below fracture)."""
    config = v.free_strip("polygon", 12, [[[0.08, 0.2], [0.12, 0.2]]], run={"criterion": criterion})
    config["material"]["tau"] = 1e6  # the separation criteria: far from fracture
    low, high = _scores_at(config, (0.5, 1.75))
    assert np.abs(low).max() > 0 and np.all(low <= 1.0)
    np.testing.assert_allclose(high, 3.5 * low, rtol=1e-9, atol=1e-12 * np.abs(high).max())


def test_a_crack_tip_is_scored_by_its_toughness_and_a_smooth_field_by_its_strength():
    event, tips, record, sim = v.first_fracture(v.free_strip("polygon", 12, [[[0.08, 0.2], [0.12, 0.2]]]))
    assert event.node in tips.node  # the first fracture is at the tip node
    a = 0.5 * np.ptp(sim.model.node_rest_position[tips.node, 0])
    want = v.MATERIAL["toughness"] / (np.sqrt(np.pi * a) * v.centre_crack_factor(2 * a / v.W))
    assert event.load_factor * v.STRESS_UNIT == pytest.approx(want, rel=0.05)
    strip, _, _, _ = v.first_fracture(v.roller_strip("polygon", 12))
    assert strip.load_factor * v.STRESS_UNIT == pytest.approx(v.MATERIAL["strength"], rel=1e-9)


def test_an_inclined_slit_grows_from_its_tip_along_the_mts_direction():
    row = v.inclined_rows((12,), (45,))[0]
    assert row.detail["at_tip"] and abs(row.error) < 1.0  # degrees


def test_equal_candidates_grow_together_on_a_mirror_symmetric_mesh():
    config = v.clamped_sheet("polygon", 12, [[[0.08, 0.2], [0.12, 0.2]]], run={"dt": 30.0, "equilibrium_cap": 2})
    sim = v.simulator(config, v.mirrored_polygon_mesh(12, 0.02))
    record = sim.step()
    rest = sim.model.node_rest_position
    assert len(record.events) == 2
    a, b = (rest[e.node] for e in record.events)
    np.testing.assert_allclose(a, [v.W - b[0], b[1]], atol=1e-12)  # mirror images
    assert record.events[0].load_factor == record.events[1].load_factor
    assert len({e.crack for e in record.events}) == 2


def test_ties_ignore_node_numbering(rng):
    """A permutation of the node indices picks the same positions."""
    x, y = np.meshgrid(np.linspace(0, 1, 7), np.linspace(0, 1, 7))
    pos = np.column_stack([x.ravel(), y.ravel()])
    tri = grid_mesh(1.0, 1.0, 7, 7, "alternating").tri_nodes
    score = np.full(len(pos), 2.0)  # a uniform field: everything ties
    chosen = pos[select_tied(score, pos, tri)]
    np.testing.assert_allclose(chosen, [[0.5, 0.5]])  # the tie group's middle
    perm = rng.permutation(len(pos))
    inverse = np.argsort(perm)
    again = pos[perm][select_tied(score[perm], pos[perm], inverse[tri])]
    np.testing.assert_allclose(again, chosen)
    score[[3, 45]] = 3.0  # (0.5, 0) and (0.5, 1): a mirror pair ahead of the rest
    np.testing.assert_allclose(np.sort(pos[select_tied(score, pos, tri)], axis=0), [[0.5, 0.0], [0.5, 1.0]])
    score[45] = 3.0 * (1 + 1e-8)  # still equal within TIE_RTOL
    assert len(select_tied(score, pos, tri)) == 2
    score[45] = 3.1
    assert pos[select_tied(score, pos, tri)].tolist() == [[0.5, 1.0]]
    assert select_tied(np.zeros(len(pos)), pos, tri) == []


def test_tied_candidates_that_share_a_triangle_do_not_fracture_together():
    mesh = grid_mesh(1.0, 1.0, 3, 3)
    score = np.zeros(9)
    score[[3, 4]] = 2.0  # neighbours
    assert len(select_tied(score, mesh.node_position, mesh.tri_nodes)) == 1


def test_equilibrium_propagation_terminates_and_reports_its_cap(tmp_path):
    config = v.clamped_sheet("polygon", 12, [[[0.0, 0.1], [0.04, 0.1]]], height=0.2, run={"dt": 30.0, "steps": 3})
    capped = build("capped", apply_overrides(config, ["run.equilibrium_cap=3"]))
    run = Run(capped, RunOptions(out_dir=tmp_path / "capped"))
    summary = run.execute()
    first = summary["steps"][0]
    assert first["events"] == 3 and first["capped"] is True
    assert summary["steps"][1]["events"] >= 1  # the next step goes on
    assert all(e["crack"] == 0 for e in summary["events"])
    loads = [e["load_factor"] for e in summary["events"]]
    assert loads == sorted(loads) and loads[-1] <= 30.0
    free = build("free", config)
    sim = free.simulator()
    record = sim.step()
    assert not record.capped and record.solves == len(record.events) + 1
    assert record.node_score.max() <= 1.0  # it stopped where nothing exceeds 1
    saved = json.loads((tmp_path / "capped" / "summary.json").read_text())
    assert saved["events"][0]["load_factor"] > 0


def test_the_step_size_does_not_change_the_tear():
    rows = v.dt_rows(12)
    assert all(r.passed for r in rows)
    assert rows[0].error == pytest.approx(0.0, abs=1e-12) and rows[1].measured == pytest.approx(0.0, abs=1e-9)


def test_material_criterion_inputs_are_checked():
    name, config = load_config("center-crack")
    with pytest.raises(InputError, match="material.strength"):
        build(name, apply_overrides({k: v_ for k, v_ in config.items() if k != "material"}, []))
    with pytest.raises(InputError, match="run.element"):
        build(name, apply_overrides(config, ['run.element="truss"']))
    with pytest.raises(InputError, match="material.toughness"):
        Material(toughness=-1.0)
    with pytest.raises(InputError, match="run.propagation"):
        RunConfig(mode="paper", propagation="equilibrium")
    with pytest.raises(InputError, match="run.propagation"):
        RunConfig(propagation="sometimes")
    with pytest.raises(InputError, match="run.equilibrium_cap"):
        RunConfig(equilibrium_cap=0)


@pytest.mark.parametrize("criterion", ["material", "paper", "scaled"])
def test_equilibrium_is_the_default_in_elastic_mode_for_every_criterion(criterion):
    element = "cst" if criterion == "material" else "truss"
    assert RunConfig(mode="elastic", element=element, criterion=criterion).resolved_propagation == "equilibrium"
    assert RunConfig(mode="elastic", element=element, criterion=criterion,
                     propagation="step").resolved_propagation == "step"
    if criterion != "material":
        assert RunConfig(mode="paper", criterion=criterion).resolved_propagation == "step"


def test_equilibrium_under_the_paper_criterion_gives_each_event_its_load():
    """The separation criterion's score is proportional to the load too: a step at a load far
    past the first fracture records that fracture at the load it happened at, as small steps do."""
    def first(dt, steps):
        config = v.clamped_sheet("polygon", 12, [[[0.0, 0.1], [0.04, 0.1]]], height=0.2,
                                 run={"dt": dt, "criterion": "paper", "equilibrium_cap": 1})
        config["material"]["tau"] = 0.05
        sim = build("paper-eq", config).simulator()
        for _ in range(steps):
            record = sim.step()
            if record.events:
                return record.events[0]
        raise AssertionError("no fracture")
    big, small = first(50.0, 1), first(0.5, 100)
    assert big.node == small.node
    assert big.load_factor == pytest.approx(small.load_factor, rel=1e-9)
    assert 0 < big.load_factor < 50.0 and big.score > 1.0


def test_a_run_stopped_at_its_cap_resumes_bit_for_bit(tmp_path):
    """A checkpoint after a capped step keeps the load its growth goes on from (pending_load):
    the resumed steps equal the uninterrupted run's, state file for state file."""
    from warp_paper.app.checkpoint import load_checkpoint
    from warp_paper.app.runner import resume
    from warp_paper.app.state_files import read_state

    config = v.clamped_sheet("polygon", 12, [[[0.0, 0.1], [0.04, 0.1]]], height=0.2,
                             run={"dt": 30.0, "steps": 4, "equilibrium_cap": 3})
    full = Run(build("capped", config), RunOptions(out_dir=tmp_path / "full", save_states=True, checkpoint_every=1))
    summary = full.execute()
    assert summary["steps"][0]["capped"] is True
    checkpoint = load_checkpoint(tmp_path / "full" / "checkpoints" / "step_00001.npz")
    assert checkpoint["meta"]["pending_load"] is not None
    again = resume(checkpoint, RunOptions(out_dir=tmp_path / "resumed", save_states=True, checkpoint_every=1))
    resumed = again.execute()
    assert [e["load_factor"] for e in resumed["events"]] == [e["load_factor"] for e in summary["events"]]
    for step in (1, 2, 3):
        a = read_state(tmp_path / "full" / "states" / f"step_{step:05d}.npz")
        b = read_state(tmp_path / "resumed" / "states" / f"step_{step:05d}.npz")
        for name in a:
            if name != "params":
                assert np.array_equal(a[name], b[name]), (step, name)
