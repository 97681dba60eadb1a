"""Meshes and their connectivity, below the finite elements.

- ``core``: the :class:`Mesh` value object and its validation (:func:`check_mesh`);
- ``generators``: the paper's grids, equilateral lattices, quality meshes of any outline
  (Shewchuk's Triangle), cuts along edges, and size estimates;
- ``layout``: the checks of a polygon's holes and slits before Triangle runs;
- ``topology``: the incremental adjacency the crack-following rebuild keeps;
- ``corners``: each node's triangle corners (the node-to-corner table of the per-node gathers);
- ``pieces``: connected pieces followed through rebuilds.
"""

from .core import MAX_COORDINATE, Mesh, check_mesh
from .generators import (
                         cut_along_edges,
                         equilateral_mesh,
                         equilateral_node_count,
                         grid_mesh,
                         grid_node_count,
                         polygon_area,
                         polygon_mesh,
                         polygon_node_count,
)

__all__ = ["Mesh", "check_mesh", "MAX_COORDINATE", "grid_mesh", "equilateral_mesh", "polygon_mesh",
           "cut_along_edges", "grid_node_count", "equilateral_node_count", "polygon_node_count", "polygon_area"]
