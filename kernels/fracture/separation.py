"""The separation tensor of each node and its largest eigenpair (docs/method.md section 6):
zeta_i = 1/2 ( -m(f+_i) + sum_e m(f+_{e,i}) + m(f-_i) - sum_e m(f-_{e,i}) ).
"""


import functools

import warp as wp

from ..types import linalg

__all__ = ["eval_node_separation"]


@functools.lru_cache(maxsize=None)
def _kernel(scalar):
    la = linalg(scalar)
    vec2, mat22 = la.vec2, la.mat22

    @wp.kernel(module="unique")
    def eval_node_separation_kernel(node_force_tensile: wp.array(dtype=vec2),
                                    node_force_compressive: wp.array(dtype=vec2),
                                    node_tensile_outer: wp.array(dtype=mat22),
                                    node_compressive_outer: wp.array(dtype=mat22),
                                    node_separation: wp.array(dtype=mat22),
                                    node_separation_value: wp.array(dtype=scalar),
                                    node_separation_normal: wp.array(dtype=vec2)):
        i = wp.tid()
        zeta = (node_tensile_outer[i] - la.outer_over_norm(node_force_tensile[i])
                + la.outer_over_norm(node_force_compressive[i]) - node_compressive_outer[i]) * scalar(0.5)
        node_separation[i] = zeta
        l1, l2, n1, n2 = la.eig_sym2(zeta)
        node_separation_value[i] = l1
        node_separation_normal[i] = n1

    return eval_node_separation_kernel


def eval_node_separation(node_force_tensile: wp.array, node_force_compressive: wp.array,
                         node_tensile_outer: wp.array, node_compressive_outer: wp.array,
                         node_separation: wp.array, node_separation_value: wp.array,
                         node_separation_normal: wp.array) -> None:
    """zeta (N,) mat22 [N], its largest eigenvalue (N,) [N] and unit eigenvector (N,) vec2."""
    kernel = _kernel(node_separation_value.dtype)
    wp.launch(kernel, dim=node_separation.shape[0],
              inputs=[node_force_tensile, node_force_compressive, node_tensile_outer, node_compressive_outer,
                      node_separation, node_separation_value, node_separation_normal],
              device=node_separation.device)
