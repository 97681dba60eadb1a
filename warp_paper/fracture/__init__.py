"""Where the paper breaks and how the mesh follows (docs/method.md sections 3-7 and 11).

- ``analysis``: stress, its split, nodal forces, the separation tensor and the scores, launched
  on a Warp device;
- ``criteria``: the per-node toughness a criterion sets;
- ``selection``: the fracturing nodes chosen from the scores;
- ``rebuild``: the crack-following mesh rebuild, the only code that changes topology.
"""
