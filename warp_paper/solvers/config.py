"""The [solver] table: the linear solvers' options a user may tune (docs/method.md section 13).

Each solver reads the keys of its prefix (``cholmod_``, ``sksparse_``, ``cudss_``, ``cg_`` for warp-cg, ``amg_``
for warp-amg); the rest of a solver's settings are constants of its module. A new solver's options
are new fields here, named with its prefix.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

from ..errors import InputError
from ..settings import Table, boolean, integer_at_least, number, one_of, optional, setting

__all__ = ["SolverConfig"]


def _fraction(where, value):
    value = number()(where, value)
    if not 0.0 <= value < 1.0:
        raise InputError(f"{where} must be a number in [0, 1), got {value!r}")
    return value


@dataclass(frozen=True)
class SolverConfig(Table):
    """The solvers' options (the [solver] table)."""

    TABLE = "solver"

    cholmod_refactor_below: int = setting(
        256, "cholmod: systems of fewer DOFs are factored afresh at every solve", integer_at_least(0))
    cholmod_refactor_after_rebuild_below: int = setting(
        20000, "cholmod: after a rebuild, systems of fewer DOFs are factored afresh (faster there than the "
        "low-rank correction)", integer_at_least(0))
    cholmod_refactor_after: int = setting(
        12, "cholmod: refactor once the stale-factor CG takes more iterations than this", integer_at_least(0))
    cholmod_max_rank: int = setting(
        512, "cholmod: refactor once the rows changed since the factor exceed this many DOFs", integer_at_least(0))
    cholmod_rtol: float = setting(1e-10, "cholmod: relative residual the stale-factor CG stops at",
                                  number(positive=True))
    sksparse_rtol: float = setting(1e-8, "sksparse: relative residual CG on the kept factor stops at",
                                   number(positive=True))
    sksparse_max_iterations: int = setting(100, "sksparse: CG iterations on the kept factor before it is "
                                           "refactored", integer_at_least(1))
    sksparse_spare_min: int = setting(64, "sksparse: spare identity slots a new analysis keeps for the DOFs tears "
                                      "append (at least)", integer_at_least(0))
    sksparse_spare_fraction: float = setting(1 / 64, "sksparse: spare slots as a fraction of the DOFs (the larger "
                                             "of the two counts), in [0, 1)", _fraction)
    sksparse_simplicial_below: int = setting(250000, "sksparse: systems of fewer DOFs get a simplicial factor "
                                             "(slower to make above 1e5 DOFs, faster to solve with), larger ones "
                                             "a supernodal one", integer_at_least(0))
    sksparse_update_cut: float = setting(1e-3, "sksparse, paper mode (K moves with the nodes): a tear's rank "
                                         "update leaves out the directions of its change below this fraction of "
                                         "the largest (the drift since the factor, which CG absorbs), in [0, 1); "
                                         "elastic mode keeps them all, so the factor stays exact", _fraction)
    sksparse_adaptive: bool = setting(False, "sksparse: true: refactor once the kept factor's extra CG iterations "
                                      "have cost a factorization (timed: faster on small sheets, but a run's bits "
                                      "then depend on the machine's speed); false: once CG takes more than "
                                      "sksparse_refactor_after iterations (bitwise reproducible)", boolean())
    sksparse_refactor_after: int = setting(20, "sksparse with sksparse_adaptive false: refactor once CG on the kept "
                                           "factor takes more iterations than this", integer_at_least(1))
    cudss_rtol: float = setting(1e-8, "cudss: relative residual CG on the kept factor stops at", number(positive=True))
    cudss_max_iterations: int = setting(100, "cudss: CG iterations on the kept factor before it is made afresh",
                                        integer_at_least(1))
    cudss_refactor_after: int = setting(20, "cudss: refactor once CG on the kept factor takes more iterations than "
                                        "this", integer_at_least(1))
    cudss_spare_min: int = setting(64, "cudss: spare identity slots a new analysis keeps for the DOFs tears append "
                                   "(at least)", integer_at_least(0))
    cudss_spare_fraction: float = setting(1 / 64, "cudss: spare slots as a fraction of the DOFs (the larger of the "
                                          "two counts), in [0, 1)", _fraction)
    cg_rtol: float = setting(1e-10, "warp-cg: relative residual CG stops at", number(positive=True))
    cg_max_iterations: int = setting(20000, "warp-cg: iterations before the solve fails", integer_at_least(1))
    amg_rtol: float = setting(1e-9, "warp-amg: relative residual CG stops at", number(positive=True))
    amg_max_iterations: int = setting(400, "warp-amg: iterations per solve before a fresh hierarchy is tried, "
                                      "then the solve fails", integer_at_least(1))
    amg_resetup_after: Optional[int] = setting(
        None, "warp-amg: set up a fresh hierarchy once the CG iterations past the first solve's count since the "
        "last set-up add up to this many (what a set-up costs, in iterations); unset: on a GPU 300 at 2e4 DOFs, 5000 "
        "at 2e5, 14000 at 1e6 (log-log between), on the CPU 15", optional(integer_at_least(1)))
    amg_sweeps: int = setting(1, "warp-amg: damped Jacobi sweeps on the fine level before and after the coarse "
                              "correction", integer_at_least(1))
    amg_theta: float = setting(0.1, "warp-amg: strength-of-connection threshold of the aggregation, in [0, 1)",
                               _fraction)
    amg_precision: str = setting("float32", "warp-amg: how the hierarchy's matrices store their values "
                                 "(float32 or float64)", one_of("float32", "float64"))
    amg_max_coarse: int = setting(300, "warp-amg: size of the coarsest level (solved by a dense inverse)",
                                  integer_at_least(1))
