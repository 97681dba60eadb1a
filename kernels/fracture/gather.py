"""The internal nodal force f+ + f- at a few chosen nodes, gathered on the device.

The reaction of a fixed region is a sum of f = f+ + f- over its nodes (docs/method.md section 23).
Those nodes are a small part of the sheet (an edge of it), so only their rows are gathered and
copied to the host, never the (N, 2) fields.
"""


import functools

import warp as wp

from ..types import linalg

__all__ = ["gather_node_force"]


@functools.lru_cache(maxsize=None)
def _kernel(scalar):
    vec2 = linalg(scalar).vec2

    @wp.kernel(module="unique")
    def gather_node_force_kernel(node_force_tensile: wp.array(dtype=vec2), node_force_compressive: wp.array(dtype=vec2),
                                 nodes: wp.array(dtype=wp.int32), out: wp.array(dtype=vec2)):
        i = wp.tid()
        n = nodes[i]
        out[i] = node_force_tensile[n] + node_force_compressive[n]

    return gather_node_force_kernel


def gather_node_force(node_force_tensile: wp.array, node_force_compressive: wp.array, nodes: wp.array,
                      out: wp.array) -> None:
    """out[i] = f+[nodes[i]] + f-[nodes[i]] [N], summed in the fields' precision: (K,) vec2 from
    (N,) vec2 fields and (K,) int32 node indices, on the fields' device."""
    kernel = _kernel(node_force_tensile.dtype._wp_scalar_type_)
    wp.launch(kernel, dim=nodes.shape[0], inputs=[node_force_tensile, node_force_compressive, nodes, out],
              device=node_force_tensile.device)
