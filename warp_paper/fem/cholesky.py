"""CHOLMOD through scikit-sparse (the optional 'sksparse' extra), as the step's sksparse solver
and the refined solve near crack tips use it: the binding where it is installed, and the test that
names a singular system, which a simplicial LDL' factorization does not fail on by itself."""

from __future__ import annotations

try:
    from sksparse import cholmod
except ImportError:  # the optional 'sksparse' extra
    cholmod = None

__all__ = ["cholmod", "SINGULAR_PIVOT", "singular_pivots"]

SINGULAR_PIVOT = 1e-12
"""A factorization whose smallest LDL' pivot is at most this fraction of the largest is of a
singular (or indefinite) matrix: a rigid-body mode left in the solve has a pivot at rounding level."""


def singular_pivots(factor) -> str | None:
    """Why a CHOLMOD ``factor`` is of a singular matrix (its pivots), or None when it is not."""
    pivot = factor.D()
    if pivot.min() > SINGULAR_PIVOT * pivot.max():
        return None
    return f"smallest pivot {pivot.min():.3g}, largest {pivot.max():.3g}"
