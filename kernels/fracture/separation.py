"""The separation tensor of each node and its largest eigenpair (docs/method.md section 6):
zeta_i = 1/2 ( -m(f+_i) + sum_e m(f+_{e,i}) + m(f-_i) - sum_e m(f-_{e,i}) ).
"""


import functools

import warp as wp

from .. import parallel
from ..types import linalg

__all__ = ["separation_func", "eval_node_separation"]


@functools.lru_cache(maxsize=None)
def separation_func(scalar):
    """``wp.func`` (f+, f-, sum m(f+_e), sum m(f-_e)) -> (zeta, largest eigenvalue, its unit
    eigenvector) of one node, shared by this kernel and the fused analysis (kernels/fracture/fused.py)."""
    la = linalg(scalar)
    vec2, mat22 = la.vec2, la.mat22

    @wp.func
    def node_separation(fp: vec2, fm: vec2, op: mat22, om: mat22):
        zeta = (op - la.outer_over_norm(fp) + la.outer_over_norm(fm) - om) * scalar(0.5)
        l1, l2, n1, n2 = la.eig_sym2(zeta)
        return zeta, l1, n1

    return node_separation


@functools.lru_cache(maxsize=None)
def _kernel(scalar):
    la = linalg(scalar)
    vec2, mat22 = la.vec2, la.mat22
    separation = separation_func(scalar)

    @wp.kernel(module="unique")
    def eval_node_separation_kernel(node_force_tensile: wp.array(dtype=vec2),
                                    node_force_compressive: wp.array(dtype=vec2),
                                    node_tensile_outer: wp.array(dtype=mat22),
                                    node_compressive_outer: wp.array(dtype=mat22),
                                    node_separation: wp.array(dtype=mat22),
                                    node_separation_value: wp.array(dtype=scalar),
                                    node_separation_normal: wp.array(dtype=vec2)):
        i = wp.tid()
        zeta, value, normal = separation(node_force_tensile[i], node_force_compressive[i], node_tensile_outer[i],
                                         node_compressive_outer[i])
        node_separation[i] = zeta
        node_separation_value[i] = value
        node_separation_normal[i] = normal

    return eval_node_separation_kernel


def eval_node_separation(node_force_tensile: wp.array, node_force_compressive: wp.array,
                         node_tensile_outer: wp.array, node_compressive_outer: wp.array,
                         node_separation: wp.array, node_separation_value: wp.array,
                         node_separation_normal: wp.array) -> None:
    """zeta (N,) mat22 [N], its largest eigenvalue (N,) [N] and unit eigenvector (N,) vec2. On the
    CPU the nodes are cut into ranges run at once (kernels.parallel), each on views of its rows:
    the same bits."""
    kernel = _kernel(node_separation_value.dtype)
    device = node_separation.device
    arrays = [node_force_tensile, node_force_compressive, node_tensile_outer, node_compressive_outer,
              node_separation, node_separation_value, node_separation_normal]
    n = node_separation.shape[0]
    parallel.launch(kernel, device, parallel.ranges(device, n),
                    lambda k, start, count: arrays if count == n else [a[start:start + count] for a in arrays])
