"""Nodal tensile / compressive forces (docs/method.md section 5) and their per-node accumulation.

f+_{e,i} = -s t sigma+ grad N_i, with grad N_i from the positions K was assembled on, so the
forces of a triangle sum to zero and, summed over the triangles of a node, balance its load.
Besides f+_i = sum_e f+_{e,i} the kernel accumulates sum_e m(f+_{e,i}) (and the same for f-),
the two sums the separation tensor needs (section 6).

Two ways to sum: ``accumulate_node_forces`` scatters with atomics (one thread per triangle);
``gather_node_forces`` has one thread per node walk its corners in a fixed order (a node-to-corner
table the host keeps up to date through rebuilds), so its sums are bitwise reproducible on a GPU too.
"""


import functools
from types import SimpleNamespace

import warp as wp

from ..fem.material import material_struct
from ..types import linalg

__all__ = ["force_funcs", "accumulate_node_forces", "gather_node_forces"]


@functools.lru_cache(maxsize=None)
def force_funcs(scalar) -> SimpleNamespace:
    """``wp.func`` helpers for one scalar type, shared by these kernels and the fused analysis
    (kernels/fracture/fused.py):

    scatter_tri_forces(i0, i1, i2, g0, g1, g2, area, params, sigma_plus, sigma_minus, f+, f-, m+, m-):
        add one triangle's corner forces f+ = -s t sigma+ g_k, f- (and m(f+), m(f-)) to the (N,)
        accumulators of its nodes i0, i1, i2, corner by corner; g_k and the signed area s from
        la.shape_gradients;
    gather_node_forces(i, x, tri, params, sigma+, sigma-, count, corners) -> (f+, f-, m+, m-):
        the same four sums for node i, walking its corners in the table's order.
    """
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

    @wp.func
    def scatter_tri_forces(i0: int, i1: int, i2: int, g0: vec2, g1: vec2, g2: vec2, area: scalar, params: Params,
                           sigma_plus: mat22, sigma_minus: mat22, node_force_tensile: wp.array(dtype=vec2),
                           node_force_compressive: wp.array(dtype=vec2), node_tensile_outer: wp.array(dtype=mat22),
                           node_compressive_outer: wp.array(dtype=mat22)):
        st = -area * params.t
        sp = sigma_plus * st
        sm = sigma_minus * st
        add_corner(i0, sp * g0, sm * g0, node_force_tensile, node_force_compressive, node_tensile_outer,
                   node_compressive_outer)
        add_corner(i1, sp * g1, sm * g1, node_force_tensile, node_force_compressive, node_tensile_outer,
                   node_compressive_outer)
        add_corner(i2, sp * g2, sm * g2, node_force_tensile, node_force_compressive, node_tensile_outer,
                   node_compressive_outer)

    @wp.func
    def corner_gradient(x0: vec2, x1: vec2, x2: vec2, k: int):
        g0, g1, g2, area = la.shape_gradients(x0, x1, x2)
        g = g0
        if k == 1:
            g = g1
        elif k == 2:
            g = g2
        return g, area

    @wp.func
    def gather_node_forces(i: int, node_position: wp.array(dtype=vec2), tri_nodes: wp.array2d(dtype=wp.int32),
                           params: Params, tri_stress_tensile: wp.array(dtype=mat22),
                           tri_stress_compressive: wp.array(dtype=mat22), node_corner_count: wp.array(dtype=wp.int32),
                           node_corners: wp.array2d(dtype=wp.int32)):
        fp_sum = vec2(scalar(0.0))
        fm_sum = vec2(scalar(0.0))
        op_sum = mat22(scalar(0.0))
        om_sum = mat22(scalar(0.0))
        for c in range(node_corner_count[i]):
            corner = node_corners[i, c]
            t = corner // 3
            g, area = corner_gradient(node_position[tri_nodes[t, 0]], node_position[tri_nodes[t, 1]],
                                      node_position[tri_nodes[t, 2]], corner - 3 * t)
            st = -area * params.t
            fp = (tri_stress_tensile[t] * st) * g
            fm = (tri_stress_compressive[t] * st) * g
            fp_sum = fp_sum + fp
            fm_sum = fm_sum + fm
            op_sum = op_sum + la.outer_over_norm(fp)
            om_sum = om_sum + la.outer_over_norm(fm)
        return fp_sum, fm_sum, op_sum, om_sum

    return SimpleNamespace(scatter_tri_forces=scatter_tri_forces, gather_node_forces=gather_node_forces)


@functools.lru_cache(maxsize=None)
def _kernel(scalar):
    la = linalg(scalar)
    vec2, mat22 = la.vec2, la.mat22
    Params = material_struct(scalar)
    fn = force_funcs(scalar)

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
        fn.scatter_tri_forces(i0, i1, i2, g0, g1, g2, area, params, tri_stress_tensile[t], tri_stress_compressive[t],
                              node_force_tensile, node_force_compressive, node_tensile_outer, node_compressive_outer)

    @wp.kernel(module="unique")
    def gather_node_forces_kernel(node_position: wp.array(dtype=vec2), tri_nodes: wp.array2d(dtype=wp.int32),
                                  params: Params, tri_stress_tensile: wp.array(dtype=mat22),
                                  tri_stress_compressive: wp.array(dtype=mat22),
                                  node_corner_count: wp.array(dtype=wp.int32),
                                  node_corners: wp.array2d(dtype=wp.int32),
                                  node_force_tensile: wp.array(dtype=vec2),
                                  node_force_compressive: wp.array(dtype=vec2),
                                  node_tensile_outer: wp.array(dtype=mat22),
                                  node_compressive_outer: wp.array(dtype=mat22)):
        i = wp.tid()
        fp, fm, op, om = fn.gather_node_forces(i, node_position, tri_nodes, params, tri_stress_tensile,
                                               tri_stress_compressive, node_corner_count, node_corners)
        node_force_tensile[i] = fp
        node_force_compressive[i] = fm
        node_tensile_outer[i] = op
        node_compressive_outer[i] = om

    return accumulate_node_forces_kernel, gather_node_forces_kernel


def accumulate_node_forces(node_position: wp.array, tri_nodes: wp.array, params, tri_stress_tensile: wp.array,
                           tri_stress_compressive: wp.array, node_force_tensile: wp.array,
                           node_force_compressive: wp.array, node_tensile_outer: wp.array,
                           node_compressive_outer: wp.array) -> None:
    """Add every triangle's f+ and f- [N] and m(f+), m(f-) [N] to its nodes' (N,) accumulators.

    The four outputs are accumulated into: zero them first.
    """
    kernel = _kernel(node_force_tensile.dtype._wp_scalar_type_)[0]
    wp.launch(kernel, dim=tri_nodes.shape[0],
              inputs=[node_position, tri_nodes, params, tri_stress_tensile, tri_stress_compressive,
                      node_force_tensile, node_force_compressive, node_tensile_outer, node_compressive_outer],
              device=node_force_tensile.device)


def gather_node_forces(node_position: wp.array, tri_nodes: wp.array, params, tri_stress_tensile: wp.array,
                       tri_stress_compressive: wp.array, node_corner_count: wp.array, node_corners: wp.array,
                       node_force_tensile: wp.array, node_force_compressive: wp.array, node_tensile_outer: wp.array,
                       node_compressive_outer: wp.array) -> None:
    """The same sums as :func:`accumulate_node_forces`, written (not accumulated), in a fixed order.

    node_corner_count: (N,) int32; node_corners: (N, W) int32, row i holding the corner ids 3 t + k
    of node i's triangles, ascending (so that on the CPU the sums equal the atomic ones bit for
    bit), then padding (warp_paper.mesh.corners.NodeCorners).
    """
    kernel = _kernel(node_force_tensile.dtype._wp_scalar_type_)[1]
    wp.launch(kernel, dim=node_force_tensile.shape[0],
              inputs=[node_position, tri_nodes, params, tri_stress_tensile, tri_stress_compressive,
                      node_corner_count, node_corners, node_force_tensile, node_force_compressive,
                      node_tensile_outer, node_compressive_outer],
              device=node_force_tensile.device)
