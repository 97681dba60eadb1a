"""The node-to-corner table: kept up to date through rebuilds, equal to a fresh build."""

import numpy as np

from warp_paper.corners import NodeCorners
from warp_paper.simulation import Simulator


def _fresh_lists(tri_nodes, node_count):
    flat = np.asarray(tri_nodes).reshape(-1)
    lists = [[] for _ in range(node_count)]
    for corner, v in enumerate(flat):
        lists[v].append(corner)
    return lists


def test_table_follows_rebuilds_incrementally(device):
    from warp_paper.config import apply_overrides, build, load_config

    name, cfg = load_config("pull-apart")
    sc = build(name, apply_overrides(cfg, ["mesh.grid=14", f'run.device="{device}"', "run.deterministic=true"]))
    sim = Simulator(sc.model, sc.control, sc.sim_config)
    events, first = 0, None
    for _ in range(8):
        events += len(sim.step().events)
        table = sim.analysis._buffers["node_corners"][1]
        first = first or table
        assert table is first  # updated in place, never dropped
        model = sim.model
        sim.analysis._node_corners(model.tri_nodes, model.node_count)  # the table the next step uses
        assert table.lists() == _fresh_lists(model.tri_nodes, model.node_count)
        count, rows = (a.numpy() for a in table.arrays())  # the device copy equals the host's
        np.testing.assert_array_equal(count, table.count[: model.node_count])
        np.testing.assert_array_equal(rows, table.table[: model.node_count])
    assert events >= 3
    assert table.full_builds == 1


def test_row_that_outgrows_the_width_rebuilds_the_table():
    tri = np.array([[0, 1, 2]], dtype=np.int32)
    table = NodeCorners("cpu")
    table.build(tri, 3)
    width = table.width
    fan = np.array([[0, 1 + k, 2 + k] for k in range(width + 2)], dtype=np.int32)  # node 0 in every one
    table.update(fan, width + 4, np.arange(len(fan)), np.array([0]))
    assert table.full_builds == 2 and table.lists() == _fresh_lists(fan, width + 4)
