"""What every linear solver shares."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["SolveStats"]


@dataclass
class SolveStats:
    """What the last solve did: factorizations so far, CG iterations, seconds spent factoring."""

    factorizations: int = 0
    last_iterations: int = 0
    last_factored: bool = False
    factor_seconds: float = 0.0
