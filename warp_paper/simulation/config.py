"""The [run] table: how a scenario runs (docs/method.md sections 10-14), the settings a
:class:`~warp_paper.simulation.Simulator` takes."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

from ..errors import InputError
from ..fem.device import check_device_name
from ..fem.elements import ELEMENTS
from ..fracture.criteria import CRITERIA
from ..settings import Table, boolean, integer_at_least, number, one_of, optional, setting
from ..solvers import SOLVERS, check_installed
from .modes import MODES

__all__ = ["RunConfig", "UNTIL", "PROPAGATION", "check_until", "GPU_SOLVER_FROM", "SKSPARSE_FROM"]

GPU_SOLVER_FROM = 20000
"""On a GPU, the default solver is warp-amg from this many DOFs (2 per node) on, CHOLMOD below."""

SKSPARSE_FROM = 1000
"""On the CPU, the default solver is sksparse from this many DOFs on where scikit-sparse is
installed, cholmod below and without it."""

UNTIL = ("steps", "separated", "events")
"""When a run stops: after its step count, once the sheet is in pieces, or after a step without a fracture."""

check_until = one_of(*UNTIL)

PROPAGATION = ("step", "equilibrium")
"""How fractures follow each other within a step (docs/method.md section 19)."""


def _steps(where, value):
    value = number(integer=True)(where, value)
    if value < 0:
        raise InputError(f"{where} must be >= 0, got {value}")
    return value


def _solver(where, value):
    """A registered solver's name whose packages are installed."""
    return check_installed(where, one_of(*SOLVERS)(where, value))


def _device(where, value):
    check_device_name(value)
    return value


@dataclass(frozen=True)
class RunConfig(Table):
    """How to run (the [run] table)."""

    TABLE = "run"

    mode: str = setting("paper", "paper: K at the current positions, deformation accumulating step by step; "
                        "elastic: K at rest, the load growing with time", one_of(*MODES))
    element: str = setting("truss", "truss: every triangle edge a bar of stiffness E A / l (the paper); "
                           "cst: constant-strain triangles in plane stress", one_of(*ELEMENTS))
    steps: int = setting(100, "steps to run", _steps)
    seed: int = setting(0, "seed of the torn-edge noise", number(integer=True))
    events_per_step: int = setting(1, "at most this many nodes fracture in a step (no two sharing a triangle)",
                                   integer_at_least(1))
    criterion: str = setting("paper", "paper: v > tau; scaled: v > tau sqrt(h / h_ref), comparable across "
                             "meshes at a crack tip; material: material.strength away from cracks and "
                             "material.toughness at their tips (elastic CST only)", one_of(*CRITERIA))
    h_ref: float = setting(0.01, "the edge length at which tau applies (criterion 'scaled')", number(positive=True),
                           "m")
    dt: float = setting(1.0, "simulated seconds per step", number(positive=True), "s")
    detached: str = setting("remove", "remove: pieces held by fewer than two fixed nodes leave the solve; "
                            "error: they stop the run", one_of("remove", "error"))
    until: str = setting("steps", "steps: run them all; separated: stop once the sheet is in pieces; "
                         "events: stop after a step without a fracture", check_until)
    dtype: str = setting("float64", "precision of the kernels", one_of("float32", "float64"))
    solver: Optional[str] = setting(None, f"{', '.join(SOLVERS)}; unset: warp-amg on a GPU for sheets of "
                                    f"{GPU_SOLVER_FROM} DOFs or more, on the CPU sksparse from {SKSPARSE_FROM} DOFs "
                                    "(where installed), cholmod otherwise", optional(_solver))
    device: Optional[str] = setting(None, "cpu or cuda; unset: the GPU when Warp sees one", _device)
    deterministic: Optional[bool] = setting(None, "sum nodal forces in a fixed order (bitwise reproducible); "
                                            "unset: on a GPU, where it is also the faster", optional(boolean()))
    propagation: Optional[str] = setting(None, "step: at most events_per_step fractures a step (the paper's); "
                                         "equilibrium: after each fracture re-solve and re-test until no node "
                                         "exceeds (elastic mode only); unset: equilibrium in elastic mode, step in "
                                         "paper mode", optional(one_of(*PROPAGATION)))
    equilibrium_cap: int = setting(500, "at most this many fractures a step under equilibrium propagation (a step "
                                   "that reaches it says so, and the next goes on)", integer_at_least(1))
    max_nodes: int = setting(4_000_000, "refuse a mesh estimated above this many nodes (the refusal estimates "
                             "its memory)", number(positive=True, integer=True))

    def __post_init__(self):
        super().__post_init__()
        if self.propagation == "equilibrium" and self.mode != "elastic":
            raise InputError("run.propagation = 'equilibrium' needs run.mode = 'elastic' (paper mode applies its load "
                             "once per step, so a step cannot be re-solved at a lower load)")
        if self.criterion == "material" and (self.mode, self.element) != ("elastic", "cst"):
            raise InputError(f"run.criterion = 'material' needs run.mode = 'elastic' and run.element = 'cst' (the "
                             f"near-tip field is that of a linear elastic continuum); got {self.mode!r}, "
                             f"{self.element!r}")
        if self.solver == "cudss" and self.device == "cpu":
            raise InputError("run.solver = 'cudss' runs on a CUDA GPU: set run.device = 'cuda' (or leave it unset "
                             "on a machine with a GPU), or choose a CPU solver")

    @property
    def resolved_propagation(self) -> str:
        """'equilibrium' or 'step': as set, or unset equilibrium in elastic mode and the paper's one
        event per step in paper mode (docs/method.md section 19)."""
        if self.propagation is not None:
            return self.propagation
        return "equilibrium" if self.mode == "elastic" else "step"
