"""Warp kernels of warp-paper, organised by the concern they serve, each with a typed launch
wrapper beside it. ``types``: the scalar-generic vector and matrix types and the small linear
algebra every kernel shares.

- ``fem``: material parameters, element stiffness (COO values, K u without forming K), element
  stress and the inverted-triangle test;
- ``fracture``: the tensile / compressive split, nodal forces, the separation tensor, fracture
  scores and the finiteness check of an analysis;
- ``solvers``: the device Krylov kernels of warp-amg (matrix-free fine level, sparse products,
  CG updates);
- ``texture``: Perlin / turbulence noise for the torn-edge textures (OpenCL, with a NumPy
  reference);
- ``parallel``: CPU launches of many elements cut into ranges run on host threads at once.
"""
