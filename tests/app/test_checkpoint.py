"""Checkpoint validation (warp_paper/app/checkpoint.py): a real checkpoint loads; each corruption of one
is refused by name; the bad-input table (test_bad_input.py) runs them all through the CLI."""

import json

import numpy as np
import pytest

from warp_paper.app.checkpoint import CHECKPOINT_ARRAYS, CHECKPOINT_META, load_checkpoint
from warp_paper.app.cli import main
from warp_paper.errors import InputError


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    """A checkpoint of a pull-apart run that has torn (it has crack edges)."""
    out = tmp_path_factory.mktemp("ck") / "run"
    assert main(["run", "--scenario", "pull-apart", "--grid", "8", "--steps", "6", "--checkpoint-every", "6",
                 "--out", str(out), "--quiet"]) == 0
    return out / "checkpoints" / "step_00006.npz"


def rewrite(path, target, change):
    """Copy the checkpoint at ``path`` to ``target`` with ``change(arrays, meta)`` applied."""
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    meta = json.loads(str(arrays.pop("meta")))
    change(arrays, meta)
    np.savez(target, meta=np.array(json.dumps(meta)), **arrays)
    return target


def test_a_real_checkpoint_loads_with_every_array_and_key(checkpoint):
    ck = load_checkpoint(checkpoint)
    assert set(CHECKPOINT_ARRAYS) <= set(ck) and set(CHECKPOINT_META) <= set(ck["meta"])
    assert len(ck["crack_edge_nodes"]) > 0 and ck["tri_nodes"].dtype == np.int32


def test_a_crafted_checkpoint_with_nan_positions_is_refused(checkpoint, tmp_path, capsys):
    def nan(arrays, meta):
        arrays["node_position"][3, 1] = np.nan

    bad = rewrite(checkpoint, tmp_path / "nan.npz", nan)
    assert main(["resume", str(bad), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "node_position" in err and "non-finite" in err
    assert not (tmp_path / "o").exists()


def test_text_and_random_files_are_not_called_pickled_data(tmp_path):
    for name, data in (("notes.npz", b"just some text\n"), ("noise.npz", np.random.default_rng(1).bytes(4096))):
        (tmp_path / name).write_bytes(data)
        with pytest.raises(InputError) as info:
            load_checkpoint(tmp_path / name)
        assert "not an .npz archive" in str(info.value) and "pickle" not in str(info.value)


def test_an_object_array_is_refused_without_numpys_unpickling_hint(checkpoint, tmp_path):
    def objects(arrays, meta):
        arrays["node_load"] = np.array([{"evil": 1}], dtype=object)

    bad = rewrite(checkpoint, tmp_path / "obj.npz", objects)
    with pytest.raises(InputError, match="object array") as info:
        load_checkpoint(bad)
    assert "allow_pickle" not in str(info.value)


@pytest.mark.parametrize("key, value, words", [
    ("state_time", float("nan"), "meta.state_time"),
    ("state_step", -1, "meta.state_step"),
    ("state_step", 2.5, "meta.state_step"),
    ("topology_version", "x", "meta.topology_version"),
    ("sim_events", [[0, {"node": 10 ** 6, "normal": [1.0, 0.0], "eigenvalue": 1.0}]], "meta.sim_events"),
    ("options", {"save_every": "x"}, "meta.options"),
])
def test_garbage_metadata_is_refused_by_key(checkpoint, tmp_path, key, value, words):
    bad = rewrite(checkpoint, tmp_path / "meta.npz", lambda arrays, meta: meta.__setitem__(key, value))
    with pytest.raises(InputError, match=words.replace(".", r"\.")):
        load_checkpoint(bad)


def test_an_out_of_range_crack_edge_is_refused(checkpoint, tmp_path):
    def far(arrays, meta):
        arrays["crack_edge_nodes"][0, 0] = len(arrays["node_rest_position"]) + 5

    with pytest.raises(InputError, match="crack_edge_nodes holds indices outside"):
        load_checkpoint(rewrite(checkpoint, tmp_path / "far.npz", far))


def test_a_checkpoint_holds_the_regions_and_a_resumed_run_records_the_same_curves(tmp_path):
    args = ["run", "--scenario", "pull-apart", "--grid", "8", "--steps", "12", "--quiet"]
    assert main([*args, "--out", str(tmp_path / "full")]) == 0
    assert main([*args, "--checkpoint-every", "6", "--out", str(tmp_path / "cut")]) == 0
    checkpoint = tmp_path / "cut" / "checkpoints" / "step_00006.npz"
    regions = load_checkpoint(checkpoint)["regions"]
    assert [r.name for r in regions.regions] == ["boundary.fixed[0]", "load.loads[0]", "load.loads[1]"]
    assert regions.node_count == len(load_checkpoint(checkpoint)["node_rest_position"])
    assert main(["resume", str(checkpoint), "--out", str(tmp_path / "resumed"), "--quiet"]) == 0
    full, resumed = (json.loads((tmp_path / d / "summary.json").read_text()) for d in ("full", "resumed"))
    assert full["events"] and full["events"] == resumed["events"]
    assert sum(s["events"] for s in full["steps"][6:]) > 0  # the resumed steps tore: their regions were remapped
    for a, b in zip(full["steps"], resumed["steps"], strict=True):
        assert (a["regions"], a["reaction_total"], a["load_total"]) == (b["regions"], b["reaction_total"],
                                                                         b["load_total"])
    assert resumed["regions"] == full["regions"]


@pytest.mark.parametrize("change, words", [
    (lambda a: a.__setitem__("region_node", a["region_node"] + 10 ** 6), "region_node holds indices outside"),
    (lambda a: a.__setitem__("region_weight", -a["region_weight"]), "region_weight holds a negative"),
    (lambda a: a.__setitem__("region_offset", a["region_offset"][:-1]), "do not describe segments"),
    (lambda a: a.__setitem__("region_meta", np.array('[["x", "glue", [0, 0]]]')), "names a kind other than"),
    (lambda a: a.__setitem__("region_meta", np.array("{")), "region_meta is not a list"),
    (lambda a: a.pop("region_meta"), "but not region_meta"),
])
def test_a_checkpoint_with_broken_regions_is_refused_by_name(checkpoint, tmp_path, capsys, change, words):
    bad = rewrite(checkpoint, tmp_path / "regions.npz", lambda arrays, meta: change(arrays))
    assert main(["resume", str(bad), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err, err
    assert not (tmp_path / "o").exists()


def test_a_checkpoint_without_regions_resumes_without_curves(tmp_path):
    assert main(["run", "--scenario", "pull-apart", "--grid", "8", "--steps", "8", "--checkpoint-every", "4",
                 "--out", str(tmp_path / "r"), "--quiet"]) == 0

    def older(arrays, meta):
        for key in [k for k in arrays if k.startswith("region_")]:
            del arrays[key]

    bad = rewrite(tmp_path / "r" / "checkpoints" / "step_00004.npz", tmp_path / "older.npz", older)
    assert load_checkpoint(bad)["regions"] is None
    assert main(["resume", str(bad), "--out", str(tmp_path / "o"), "--quiet"]) == 0
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["regions"] == [] and len(summary["steps"]) == 8
    assert all("regions" in s for s in summary["steps"][:4]) and not any("regions" in s for s in summary["steps"][4:])
