"""Polygon meshes have the edge length they are asked for, at every size (Triangle's area switch
is written in positional notation: it stops reading a number at an exponent's 'e')."""

import numpy as np
import pytest

from warp_paper.app.config import build, load_config
from warp_paper.geometry import unique_edges
from warp_paper.mesh import polygon_mesh


def mean_edge_length(node_position: np.ndarray, tri_nodes: np.ndarray) -> float:
    edges = unique_edges(tri_nodes)
    return float(np.linalg.norm(node_position[edges[:, 0]] - node_position[edges[:, 1]], axis=1).mean())


# (width, height, edge_length) [m]: domains of 0.01 to 10 m, edge lengths of 0.001 to 0.05 m,
# each a few thousand triangles at most. 0.015 and 0.016 lie either side of the old cut-off.
CASES = [(0.01, 0.01, 0.001), (0.05, 0.03, 0.002), (0.2, 0.1, 0.005), (0.2, 0.2, 0.008), (0.3, 0.2, 0.015),
         (0.3, 0.2, 0.016), (0.5, 0.5, 0.025), (1.0, 0.8, 0.05), (10.0, 0.15, 0.05)]


@pytest.mark.parametrize("width,height,edge_length", CASES)
def test_polygon_mean_edge_tracks_edge_length(width, height, edge_length):
    mesh = polygon_mesh([[0, 0], [width, 0], [width, height], [0, height]], edge_length)
    assert mesh.tri_count < 5000
    assert mean_edge_length(mesh.node_position, mesh.tri_nodes) == pytest.approx(edge_length, rel=0.15)


def test_finer_edge_length_gives_more_triangles():
    outline = [[0, 0], [0.3, 0], [0.3, 0.2], [0, 0.2]]
    counts = [polygon_mesh(outline, h).tri_count for h in (0.02, 0.016, 0.015, 0.012, 0.008)]
    assert counts == sorted(counts) and len(set(counts)) == len(counts), counts


def test_hole_preset_mean_edge_is_its_edge_length():
    name, config = load_config("hole")
    model = build(name, config).model
    h = config["mesh"]["edge_length"]
    assert mean_edge_length(model.node_rest_position, model.tri_nodes) == pytest.approx(h, rel=0.15)
