"""Fracture candidates: each node's score under the fracture criterion (docs/method.md section 6).

The criterion compares the largest separation eigenvalue v with a per-node toughness tau_i (a
constant tau for the paper's criterion, a mesh-size-scaled one for the resolution-independent
criterion); the score v / tau_i exceeds 1 exactly where the node fractures, and ranks candidates
by their largest v when tau is uniform.
"""


import functools

import warp as wp

__all__ = ["score_fracture_nodes"]


@functools.lru_cache(maxsize=None)
def _kernel(scalar):
    @wp.kernel(module="unique")
    def score_fracture_nodes_kernel(node_separation_value: wp.array(dtype=scalar),
                                    node_toughness: wp.array(dtype=scalar),
                                    node_eligible: wp.array(dtype=wp.int32),
                                    node_score: wp.array(dtype=scalar)):
        i = wp.tid()
        node_score[i] = scalar(0.0)
        if node_eligible[i] != 0:
            node_score[i] = node_separation_value[i] / node_toughness[i]

    return score_fracture_nodes_kernel


def score_fracture_nodes(node_separation_value: wp.array, node_toughness: wp.array, node_eligible: wp.array,
                         node_score: wp.array) -> None:
    """node_score = v / tau where node_eligible != 0, else 0 (all (N,))."""
    kernel = _kernel(node_score.dtype)
    wp.launch(kernel, dim=node_score.shape[0],
              inputs=[node_separation_value, node_toughness, node_eligible, node_score], device=node_score.device)
