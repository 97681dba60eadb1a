"""Checkpoint validation (warp_paper/app/checkpoint.py): a real checkpoint loads; each corruption of one
is refused by name; the bad-input table (test_bad_input.py) runs them all through the CLI."""

import json

import numpy as np
import pytest
from helpers import PAPER_PULL_APART_FLAGS

from warp_paper.app.checkpoint import CHECKPOINT_ARRAYS, CHECKPOINT_META, load_checkpoint
from warp_paper.app.cli import main
from warp_paper.errors import InputError


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    """A checkpoint of a pull-apart run that has torn (it has crack edges)."""
    out = tmp_path_factory.mktemp("ck") / "run"
    assert main(["run", "--scenario", "pull-apart", *PAPER_PULL_APART_FLAGS, "--grid", "8", "--steps", "6",
                 "--checkpoint-every", "6",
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
