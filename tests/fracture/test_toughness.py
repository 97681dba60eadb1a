"""The scaled criterion's toughness after a rebuild (warp_paper/fracture/criteria.py): measured at the
nodes a tear touched alone, it must equal the whole mesh's measure bit for bit, tear after tear."""

import numpy as np
import warp as wp

from warp_paper.fem.device_mesh import DeviceMesh
from warp_paper.fracture.criteria import ScaledCriterion
from warp_paper.fracture.rebuild import rebuild, validate
from warp_paper.geometry import node_edge_length, node_edge_length_at, unique_edges
from warp_paper.mesh import grid_mesh
from warp_paper.mesh.corners import NodeCorners
from warp_paper.model import FractureEvent, Material, Model


def test_node_edge_length_at_some_nodes_is_the_whole_measure_there(rng):
    mesh = grid_mesh(1.0, 0.7, int(rng.integers(5, 12)), int(rng.integers(5, 12)))
    position = mesh.node_position + rng.normal(scale=0.01, size=mesh.node_position.shape)
    corners = NodeCorners(wp.get_device("cpu"))
    corners.build(mesh.tri_nodes, position.shape[0])
    whole = node_edge_length(position, unique_edges(mesh.tri_nodes))
    nodes = np.sort(rng.choice(position.shape[0], size=int(rng.integers(1, 20)), replace=False))
    at = node_edge_length_at(position, mesh.tri_nodes, corners.table[: position.shape[0]], nodes)
    np.testing.assert_array_equal(at, whole[nodes])


def test_grown_toughness_equals_the_fresh_one_through_random_tears(rng):
    """A chain of random tears (cuts into the sheet, edges split, nodes copied): after each, the
    toughness grown from the one before equals node_toughness of the new mesh, bitwise."""
    criterion = ScaledCriterion(h_ref=0.05)
    model = Model.from_mesh(grid_mesh(1.0, 1.0, 13, 13), Material(tau=2.0))
    mesh = DeviceMesh(wp.get_device("cpu"))
    mesh.corners(model.tri_nodes, model.node_count)
    toughness = criterion.node_toughness(model)
    tears = 0
    for _ in range(12):
        node = int(rng.integers(model.node_count))
        angle = rng.uniform(0.0, np.pi)
        model, node_map = rebuild(model, [FractureEvent(node, (float(np.cos(angle)), float(np.sin(angle))))])
        validate(model)
        changed = np.concatenate([node_map.tri_changed, np.arange(node_map.old_tri_count, model.tri_count)])
        touched = np.unique(np.concatenate([model.tri_nodes[changed.astype(np.int64)].ravel(),
                                            node_map.node_source.ravel()]))
        mesh.update_topology(model.tri_nodes, changed, model.node_count, touched)
        table = mesh.corners(model.tri_nodes, model.node_count).table[: model.node_count]
        toughness = criterion.grown_toughness(toughness, model, node_map, touched, table)
        np.testing.assert_array_equal(toughness, criterion.node_toughness(model))
        tears += node_map.node_source.shape[0] > 0
    assert tears >= 6  # most events cut (a few land where the rebuild skips them)


def test_a_scaled_run_keeps_the_toughness_of_its_mesh(scenario, monkeypatch):
    """Through a run's tears the simulator's kept toughness is the scaled criterion's of the mesh,
    measured whole once (the first step) and grown after every rebuild."""
    sim = scenario("pull-apart", "mesh.grid=10", 'run.mode="elastic"', "run.dt=0.5", 'run.criterion="scaled"',
                   run_device="cpu").simulator()
    fresh, calls = ScaledCriterion.node_toughness, []
    monkeypatch.setattr(ScaledCriterion, "node_toughness", lambda self, model: calls.append(1) or fresh(self, model))
    events = 0
    for _ in range(12):
        events += len(sim.step().events)
        np.testing.assert_array_equal(sim.topology.node_toughness, fresh(sim.criterion, sim.model))
    assert events >= 3 and len(calls) == 1
