"""The per-launch material parameters, one ``wp.struct`` per scalar type."""


import functools

import warp as wp

from ..types import CST, TRUSS

__all__ = ["material_struct", "make_material_params", "lame_func"]


@functools.lru_cache(maxsize=None)
def material_struct(scalar):
    """The struct type for one scalar type: E [Pa], A [m^2], t [m], nu, model (TRUSS or CST)."""

    @wp.struct
    class MaterialParams:
        E: scalar
        A: scalar
        t: scalar
        nu: scalar
        model: wp.int32

    return MaterialParams


@functools.lru_cache(maxsize=None)
def lame_func(scalar):
    """``wp.func`` params -> (lambda, mu), the plane-stress Lame constants of the CST [Pa]."""
    Params = material_struct(scalar)

    @wp.func
    def lame(p: Params):
        return p.E * p.nu / (scalar(1.0) - p.nu * p.nu), p.E / (scalar(2.0) * (scalar(1.0) + p.nu))

    return lame


def make_material_params(scalar, E: float, A: float, t: float, nu: float, model: str):
    """Fill a MaterialParams struct; ``model`` is 'truss' or 'cst'."""
    if model not in ("truss", "cst"):
        raise ValueError(f"model must be 'truss' or 'cst', got {model!r}")
    p = material_struct(scalar)()
    p.E, p.A, p.t, p.nu = scalar(E), scalar(A), scalar(t), scalar(nu)
    p.model = TRUSS if model == "truss" else CST
    return p
