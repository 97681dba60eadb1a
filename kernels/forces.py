"""Nodal tensile / compressive forces (PAPER.md section 5) and their per-node accumulation.

f+_{e,i} = -s t sigma+ grad N_i, with grad N_i from the positions K was assembled on, so the
forces of a triangle sum to zero and, summed over the triangles of a node, balance its load.
Besides f+_i = sum_e f+_{e,i} the kernel accumulates sum_e m(f+_{e,i}) (and the same for f-),
the two sums the separation tensor needs (section 6).
"""


import functools

import warp as wp

from .material import material_struct
from .types import linalg

__all__ = ["accumulate_node_forces"]


@functools.lru_cache(maxsize=None)
def _kernel(scalar):
    la = linalg(scalar)
    vec2, mat22 = la.vec2, la.mat22
    Params = material_struct(scalar)

    @wp.func
    def add_corner(i: int, fp: vec2, fm: vec2, node_force_tensile: wp.array(dtype=vec2),
                   node_force_compressive: wp.array(dtype=vec2), node_tensile_outer: wp.array(dtype=mat22),
                   node_compressive_outer: wp.array(dtype=mat22)):
        wp.atomic_add(node_force_tensile, i, fp)
        wp.atomic_add(node_force_compressive, i, fm)
        wp.atomic_add(node_tensile_outer, i, la.outer_over_norm(fp))
        wp.atomic_add(node_compressive_outer, i, la.outer_over_norm(fm))

    @wp.kernel(module="unique")
    def accumulate_node_forces_kernel(node_position: wp.array(dtype=vec2), tri_nodes: wp.array2d(dtype=wp.int32),
                                      params: Params, tri_stress_tensile: wp.array(dtype=mat22),
                                      tri_stress_compressive: wp.array(dtype=mat22),
                                      node_force_tensile: wp.array(dtype=vec2),
                                      node_force_compressive: wp.array(dtype=vec2),
                                      node_tensile_outer: wp.array(dtype=mat22),
                                      node_compressive_outer: wp.array(dtype=mat22)):
        t = wp.tid()
        i0 = tri_nodes[t, 0]
        i1 = tri_nodes[t, 1]
        i2 = tri_nodes[t, 2]
        g0, g1, g2, area = la.shape_gradients(node_position[i0], node_position[i1], node_position[i2])
        st = -area * params.t
        sp = tri_stress_tensile[t] * st
        sm = tri_stress_compressive[t] * st
        add_corner(i0, sp * g0, sm * g0, node_force_tensile, node_force_compressive, node_tensile_outer,
                   node_compressive_outer)
        add_corner(i1, sp * g1, sm * g1, node_force_tensile, node_force_compressive, node_tensile_outer,
                   node_compressive_outer)
        add_corner(i2, sp * g2, sm * g2, node_force_tensile, node_force_compressive, node_tensile_outer,
                   node_compressive_outer)

    return accumulate_node_forces_kernel


def accumulate_node_forces(node_position: wp.array, tri_nodes: wp.array, params, tri_stress_tensile: wp.array,
                           tri_stress_compressive: wp.array, node_force_tensile: wp.array,
                           node_force_compressive: wp.array, node_tensile_outer: wp.array,
                           node_compressive_outer: wp.array) -> None:
    """Add every triangle's f+ and f- [N] and m(f+), m(f-) [N] to its nodes' (N,) accumulators.

    The four outputs are accumulated into: zero them first.
    """
    kernel = _kernel(node_force_tensile.dtype._wp_scalar_type_)
    wp.launch(kernel, dim=tri_nodes.shape[0],
              inputs=[node_position, tri_nodes, params, tri_stress_tensile, tri_stress_compressive,
                      node_force_tensile, node_force_compressive, node_tensile_outer, node_compressive_outer],
              device=node_force_tensile.device)
