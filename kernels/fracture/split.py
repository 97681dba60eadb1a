"""Tensile / compressive split of the element stress (docs/method.md section 4, O'Brien & Hodgins 1999):
sigma+ = sum_i max(0, v_i) n_i n_i^T, sigma- = sum_i min(0, v_i) n_i n_i^T.
"""


import functools

import warp as wp

from ..types import linalg

__all__ = ["split_tri_stress"]


@functools.lru_cache(maxsize=None)
def _kernel(scalar):
    la = linalg(scalar)
    mat22 = la.mat22

    @wp.kernel(module="unique")
    def split_tri_stress_kernel(tri_stress: wp.array(dtype=mat22), tri_stress_tensile: wp.array(dtype=mat22),
                                tri_stress_compressive: wp.array(dtype=mat22)):
        t = wp.tid()
        plus, minus = la.split_sym2(tri_stress[t])
        tri_stress_tensile[t] = plus
        tri_stress_compressive[t] = minus

    return split_tri_stress_kernel


def split_tri_stress(tri_stress: wp.array, tri_stress_tensile: wp.array, tri_stress_compressive: wp.array) -> None:
    """Split each (M,) mat22 stress [Pa] into its tensile and compressive parts."""
    kernel = _kernel(tri_stress.dtype._wp_scalar_type_)
    wp.launch(kernel, dim=tri_stress.shape[0], inputs=[tri_stress, tri_stress_tensile, tri_stress_compressive],
              device=tri_stress.device)
