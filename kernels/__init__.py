"""Warp kernels of warp-paper, one module per concern, each with a typed launch wrapper.

stiffness: element stiffness as COO values, and K u without forming K. stress: element stress.
split: tensile/compressive decomposition. forces: nodal f+/f- and their accumulation.
separation: the separation tensor and its largest eigenpair. selection: fracture scores.
noise: Perlin / turbulence noise for the torn-edge textures (OpenCL, with a NumPy reference).
"""
