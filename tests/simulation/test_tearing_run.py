"""The paper's scene torn for 200 steps on the 24 x 24 grid: every rebuild keeps every invariant,
and the tear is one connected crack (at least 90% of the crack edges) that starts at the top edge."""

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from warp_paper.fracture.rebuild import validate


def test_paper_scene_tears_a_connected_crack_from_the_top_edge(scenario):
    sc = scenario("paper-fig1b", mesh_grid=24, run_steps=200)
    sim = sc.simulator()
    area = sim.model.rest_area()
    events = 0
    for _ in range(200):
        rec = sim.step()
        events += len(rec.events)
        validate(sim.model)
        assert abs(sim.model.rest_area() - area) <= 1e-12 * area
        assert np.isfinite(rec.state.node_displacement).all()
    assert events >= 20
    crack = sim.model.crack_edges
    rest = sim.model.node_rest_position
    # Crack edges joined where they share a material point (the two sides coincide in rest space).
    key = np.round(rest / 1e-9).astype(np.int64)
    _, point = np.unique(key, axis=0, return_inverse=True)
    point = point.reshape(-1)
    a, b = point[crack.nodes[:, 0]], point[crack.nodes[:, 1]]
    n = int(point.max()) + 1
    graph = coo_matrix((np.ones(len(a)), (a, b)), shape=(n, n))
    _, label = connected_components(graph, directed=False)
    main = np.bincount(label[a]).argmax()
    in_main = label[a] == main
    # Other nodes may start small cracks of their own; the tear itself is one connected crack.
    assert in_main.mean() >= 0.9, f"the main crack holds only {in_main.mean():.0%} of the crack edges"
    top = rest[:, 1].max()
    assert np.isclose(rest[crack.nodes[in_main].ravel(), 1], top).any(), "the crack does not reach the top edge"
