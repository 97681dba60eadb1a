"""Element stress (docs/method.md section 3).

truss: the virial of the triangle's three bars, the unique constant stress that produces the same
nodal forces, sigma = 1/(s t) sum_k N_k l_k n_k n_k^T with N_k = E A n_k . (u_b - u_a) / l_k.
cst: sigma = D(E, nu) eps with eps = sym(grad u), plane stress.
"""


import functools
from types import SimpleNamespace

import warp as wp

from ..types import TRUSS, linalg
from .material import lame_func, material_struct

__all__ = ["stress_funcs", "eval_tri_stress", "first_inverted_triangle"]


@functools.lru_cache(maxsize=None)
def stress_funcs(scalar) -> SimpleNamespace:
    """``wp.func`` helpers for one scalar type, shared by these kernels and the fused analysis
    (kernels/fracture/fused.py):

    element_stress(x0, x1, x2, u0, u1, u2, g0, g1, g2, area, params) -> sigma [Pa]: the stress of
        one triangle of either element model from its corners' positions and displacements, its
        shape gradients and signed area at the positions (la.shape_gradients);
    inverted(a, b, c) -> whether the triangle with corners a, b, c has a signed area <= 0.
    """
    la = linalg(scalar)
    vec2, mat22 = la.vec2, la.mat22
    Params = material_struct(scalar)
    lame = lame_func(scalar)

    @wp.func
    def bar_virial(xa: vec2, xb: vec2, ua: vec2, ub: vec2) -> mat22:
        # N l n n^T / (E A) = (n . du) n n^T
        n = wp.normalize(xb - xa)
        return wp.outer(n, n) * wp.dot(n, ub - ua)

    @wp.func
    def element_stress(x0: vec2, x1: vec2, x2: vec2, u0: vec2, u1: vec2, u2: vec2, g0: vec2, g1: vec2, g2: vec2,
                       area: scalar, params: Params) -> mat22:
        if params.model == TRUSS:
            v = bar_virial(x1, x2, u1, u2) + bar_virial(x2, x0, u2, u0) + bar_virial(x0, x1, u0, u1)
            return v * (params.E * params.A / (area * params.t))
        grad_u = wp.outer(u0, g0) + wp.outer(u1, g1) + wp.outer(u2, g2)
        eps = (grad_u + wp.transpose(grad_u)) * scalar(0.5)
        lam, mu = lame(params)
        return wp.identity(n=2, dtype=scalar) * (lam * wp.trace(eps)) + eps * (scalar(2.0) * mu)

    @wp.func
    def inverted(a: vec2, b: vec2, c: vec2) -> bool:
        e = b - a
        f = c - a
        return e[0] * f[1] - e[1] * f[0] <= scalar(0.0)

    return SimpleNamespace(element_stress=element_stress, inverted=inverted)


@functools.lru_cache(maxsize=None)
def _kernel(scalar):
    la = linalg(scalar)
    vec2, mat22 = la.vec2, la.mat22
    Params = material_struct(scalar)
    fn = stress_funcs(scalar)

    @wp.kernel(module="unique")
    def eval_tri_stress_kernel(node_position: wp.array(dtype=vec2), tri_nodes: wp.array2d(dtype=wp.int32),
                               node_displacement: wp.array(dtype=vec2), params: Params,
                               tri_stress: wp.array(dtype=mat22)):
        t = wp.tid()
        i0 = tri_nodes[t, 0]
        i1 = tri_nodes[t, 1]
        i2 = tri_nodes[t, 2]
        x0 = node_position[i0]
        x1 = node_position[i1]
        x2 = node_position[i2]
        g0, g1, g2, area = la.shape_gradients(x0, x1, x2)
        tri_stress[t] = fn.element_stress(x0, x1, x2, node_displacement[i0], node_displacement[i1],
                                          node_displacement[i2], g0, g1, g2, area, params)

    @wp.kernel(module="unique")
    def first_inverted_kernel(node_position: wp.array(dtype=vec2), tri_nodes: wp.array2d(dtype=wp.int32),
                              node_displacement: wp.array(dtype=vec2), first: wp.array(dtype=wp.int32)):
        # first[0] = the lowest t whose signed area at x + u is not positive (left alone if none)
        t = wp.tid()
        i0 = tri_nodes[t, 0]
        i1 = tri_nodes[t, 1]
        i2 = tri_nodes[t, 2]
        if fn.inverted(node_position[i0] + node_displacement[i0], node_position[i1] + node_displacement[i1],
                       node_position[i2] + node_displacement[i2]):
            wp.atomic_min(first, 0, t)

    return eval_tri_stress_kernel, first_inverted_kernel


def eval_tri_stress(node_position: wp.array, tri_nodes: wp.array, node_displacement: wp.array, params,
                    tri_stress: wp.array) -> None:
    """tri_stress (M,) mat22 [Pa] from positions (N,) vec2 [m] and displacements (N,) vec2 [m]."""
    kernel = _kernel(tri_stress.dtype._wp_scalar_type_)[0]
    wp.launch(kernel, dim=tri_nodes.shape[0],
              inputs=[node_position, tri_nodes, node_displacement, params, tri_stress], device=tri_stress.device)


def first_inverted_triangle(node_position: wp.array, tri_nodes: wp.array, node_displacement: wp.array,
                            first: wp.array) -> None:
    """first[0] = min(first[0], lowest triangle whose signed area at x + u is <= 0): set first[0]
    to M beforehand; it stays M when no triangle inverts (the paper-mode check of a step)."""
    kernel = _kernel(node_position.dtype._wp_scalar_type_)[1]
    wp.launch(kernel, dim=tri_nodes.shape[0], inputs=[node_position, tri_nodes, node_displacement, first],
              device=first.device)
