"""Scalar-generic Warp types and the small linear-algebra functions every kernel shares.

Kernels are built per scalar type (float32 or float64) by factories cached here, so precision is a
parameter and never a fork of the code.
"""


import functools
from types import SimpleNamespace

import numpy as np
import warp as wp

__all__ = ["scalar_type", "linalg", "TRUSS", "CST"]

TRUSS = 0
"""Element model id: the paper's truss triangle, three bars of stiffness E A / l (docs/method.md section 2)."""
CST = 1
"""Element model id: linear elastic constant-strain triangle in plane stress."""

# Warp's start-up and module-load messages are noise in a CLI and in test logs.
if hasattr(wp, "LOG_WARNING"):
    wp.config.log_level = wp.LOG_WARNING
else:  # warp < 1.12
    wp.config.quiet = True


def scalar_type(dtype) -> type:
    """The Warp scalar type for a NumPy dtype or name ('float32' / 'float64')."""
    dt = np.dtype(dtype)
    if dt == np.float32:
        return wp.float32
    if dt == np.float64:
        return wp.float64
    raise ValueError(f"dtype must be float32 or float64, got {dt}")


@functools.lru_cache(maxsize=None)
def linalg(scalar) -> SimpleNamespace:
    """Types and ``wp.func`` helpers for one scalar type: vec2, mat22 and

    shape_gradients(x0, x1, x2) -> (g0, g1, g2, area): linear shape-function gradients of a
        triangle (the rows of beta in docs/method.md section 5) and its signed area;
    eig_sym2(m) -> (l1, l2, n1, n2): closed-form eigenpairs of a symmetric 2x2, l1 >= l2, unit
        eigenvectors (wp.svd2 returns |eigenvalues| and cannot be used);
    split_sym2(m) -> (m+, m-): the tensile / compressive parts of a symmetric 2x2 (docs/method.md section 4);
    outer_over_norm(a) -> a a^T / |a|, zero for a = 0 (the m(a) of docs/method.md section 4).
    """
    vec2 = wp.types.vector(2, dtype=scalar)
    mat22 = wp.types.matrix((2, 2), dtype=scalar)
    zero = scalar(0.0)
    half = scalar(0.5)

    @wp.func
    def shape_gradients(x0: vec2, x1: vec2, x2: vec2):
        area2 = (x1[0] - x0[0]) * (x2[1] - x0[1]) - (x1[1] - x0[1]) * (x2[0] - x0[0])
        inv = scalar(1.0) / area2
        g0 = vec2(x1[1] - x2[1], x2[0] - x1[0]) * inv
        g1 = vec2(x2[1] - x0[1], x0[0] - x2[0]) * inv
        g2 = vec2(x0[1] - x1[1], x1[0] - x0[0]) * inv
        return g0, g1, g2, area2 * half

    @wp.func
    def eig_sym2(m: mat22):
        # Trig-free: the eigenvector of l1 is (b, l1 - a) or (l1 - c, b), whichever is longer.
        a = m[0, 0]
        b = half * (m[0, 1] + m[1, 0])
        c = m[1, 1]
        mean = half * (a + c)
        d = half * (a - c)
        r = wp.sqrt(d * d + b * b)
        l1 = mean + r
        va = vec2(b, l1 - a)
        vc = vec2(l1 - c, b)
        v = va
        if wp.dot(vc, vc) > wp.dot(va, va):
            v = vc
        n1 = vec2(scalar(1.0), zero)
        length = wp.length(v)
        if length > zero:
            n1 = v / length
        n2 = vec2(-n1[1], n1[0])
        return l1, mean - r, n1, n2

    @wp.func
    def split_sym2(m: mat22):
        # sigma+ = max(0, l1) P1 + max(0, l2) P2 without eigenvectors: with l1 > 0 > l2,
        # P1 = (m - l2 I) / (l1 - l2), and the gap l1 - l2 exceeds both |l1| and |l2|.
        a = m[0, 0]
        b = half * (m[0, 1] + m[1, 0])
        c = m[1, 1]
        sym = mat22(a, b, b, c)
        mean = half * (a + c)
        d = half * (a - c)
        r = wp.sqrt(d * d + b * b)
        l1 = mean + r
        l2 = mean - r
        if l2 >= zero:
            return sym, mat22(zero)
        if l1 <= zero:
            return mat22(zero), sym
        plus = (sym - wp.identity(n=2, dtype=scalar) * l2) * (l1 / (l1 - l2))
        return plus, sym - plus

    @wp.func
    def outer_over_norm(a: vec2) -> mat22:
        length = wp.length(a)
        if length > zero:
            return wp.outer(a, a) / length
        return mat22(zero)

    return SimpleNamespace(
        scalar=scalar, vec2=vec2, mat22=mat22,
        shape_gradients=shape_gradients, eig_sym2=eig_sym2, split_sym2=split_sym2,
        outer_over_norm=outer_over_norm,
    )
