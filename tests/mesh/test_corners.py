"""The node-to-corner table: kept up to date through rebuilds, equal to a fresh build."""

import numpy as np
from helpers import PAPER_PULL_APART

from warp_paper.fem.device import resolve_device
from warp_paper.mesh.corners import NodeCorners


def _fresh_lists(tri_nodes, node_count):
    flat = np.asarray(tri_nodes).reshape(-1)
    lists = [[] for _ in range(node_count)]
    for corner, v in enumerate(flat):
        lists[v].append(corner)
    return lists


def test_table_follows_rebuilds_incrementally(device, scenario):
    sim = scenario("pull-apart", *PAPER_PULL_APART, mesh_grid=14, run_device=device,
                   run_deterministic=True).simulator()
    events, first = 0, None
    for _ in range(8):
        events += len(sim.step().events)
        model = sim.model
        table = sim.mesh.corners(model.tri_nodes, model.node_count)  # the table the next step uses
        first = first or table
        assert table is first  # updated in place, never dropped
        assert table.lists() == _fresh_lists(model.tri_nodes, model.node_count)
        count, rows = (a.numpy() for a in table.arrays())  # the device copy equals the host's
        np.testing.assert_array_equal(count, table.count[: model.node_count])
        np.testing.assert_array_equal(rows, table.table[: model.node_count])
        # triangles_at: the triangles with a corner at the nodes, as a pass over every triangle finds
        nodes = np.unique(np.concatenate([model.tri_nodes[-3:].ravel(), [0, model.node_count - 1]]))
        every = np.flatnonzero(np.isin(model.tri_nodes, nodes).any(axis=1))
        np.testing.assert_array_equal(table.triangles_at(nodes), every)
    assert events >= 3
    assert table.full_builds == 1


def test_row_that_outgrows_the_width_rebuilds_the_table():
    tri = np.array([[0, 1, 2]], dtype=np.int32)
    table = NodeCorners(resolve_device("cpu"))
    table.build(tri, 3)
    width = table.width
    fan = np.array([[0, 1 + k, 2 + k] for k in range(width + 2)], dtype=np.int32)  # node 0 in every one
    table.update(fan, width + 4, np.arange(len(fan)), np.array([0]))
    assert table.full_builds == 2 and table.lists() == _fresh_lists(fan, width + 4)


def _same_partition(a, b):
    pairs = set(zip(a.tolist(), b.tolist()))
    return len(pairs) == len(set(a.tolist())) == len(set(b.tolist()))


def test_pieces_followed_through_rebuilds_until_the_sheet_separates(monkeypatch, scenario):
    from warp_paper.simulation import topology_cache

    sim = scenario("pull-apart", *PAPER_PULL_APART, mesh_grid=10, run_device="cpu").simulator()
    calls = {"followed": 0, "global": 0}
    follow = topology_cache.follow_rebuild

    def counted(*args, **kwargs):
        out = follow(*args, **kwargs)
        calls["followed" if out is not None else "global"] += 1
        return out

    monkeypatch.setattr(topology_cache, "follow_rebuild", counted)
    for _ in range(60):
        sim.step()
        labels = sim.topology.piece_labels(sim.model)
        fresh = sim.model.pieces()
        assert _same_partition(labels, fresh)
        held = np.bincount(fresh, weights=sim.control.node_fixed) >= 2  # the solved flags, followed too
        np.testing.assert_array_equal(sim.next_system().node_solved, held[fresh])
        if sim.piece_count() > 1:
            break
    assert sim.piece_count() == 2  # the split was found ...
    assert calls["followed"] >= 3 and calls["global"] >= 1  # ... by the global pass, the rest followed


def test_follow_rebuild_finds_a_cut_that_separates():
    from warp_paper.mesh.corners import NodeCorners
    from warp_paper.mesh.pieces import follow_rebuild

    # two triangles sharing edge (1, 2), then "cut": the second triangle gets copies 4, 5 of 1, 2
    tri = np.array([[0, 1, 2], [4, 3, 5]], dtype=np.int32)
    table = NodeCorners(resolve_device("cpu"))
    table.build(tri, 6)
    labels = follow_rebuild(np.zeros(4, np.int32), np.array([[1, 1], [2, 2]]), np.array([1, 2, 3, 4, 5]), tri,
                            table.count[:6], table.table[:6])
    assert labels is None  # nodes 1, 2 cannot reach 3: labelled anew
    joined = np.array([[0, 1, 2], [1, 3, 5]], dtype=np.int32)  # copy 5 only: still joined through node 1
    table.build(joined, 6)
    labels = follow_rebuild(np.zeros(5, np.int32), np.array([[2, 2]]), np.array([1, 2, 3, 5]), joined,
                            table.count[:6], table.table[:6])
    assert labels is not None and labels.tolist() == [0] * 6
