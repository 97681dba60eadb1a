"""Small builders the tests share: a preset scenario with overrides (the ``scenario`` fixture of
conftest.py), a device mesh, an analysis and a linear system from arrays."""

from pathlib import Path

import numpy as np

from warp_paper.app.config import Scenario, apply_overrides, build, load_config
from warp_paper.app.config_text import toml_value
from warp_paper.fem.device import resolve_device
from warp_paper.fem.device_mesh import DeviceMesh
from warp_paper.fracture.analysis import FractureAnalysis
from warp_paper.solvers import LinearSystem

ROOT = Path(__file__).resolve().parent.parent
"""The repository's root."""

PAPER_PULL_APART = ('run.mode="paper"', 'run.element="truss"', 'run.criterion="paper"')
"""Overrides that make the pull-apart preset the paper's tearing scene (truss, paper mode, the
separation-tensor criterion): the data-path and solver tests need a scene that tears at once and
every step, and the presets moved to the material criterion, which tears later and all at once."""

PULL_APART_TOTAL_FORCE = ('load.loads=[{edge="top", box=[0.0, 0.0, 0.0999, 0.2], total_force=[-8.0, 0.0]}, '
                          '{edge="top", box=[0.1001, 0.0, 0.2, 0.2], total_force=[8.0, 0.0]}]')
"""The pull-apart preset's loads before it pulled by tractions: 8 N shared by the nodes of each half
of the top edge (each node in one region, so a region's nodes carry exactly its load)."""

PAPER_PULL_APART_FLAGS = ("--mode", "paper", "--model", "truss", "--set", "run.criterion=paper")
"""The same as command-line flags."""

PAPER_CRITERION = ('run.criterion="paper"', 'run.propagation="step"')
"""The other presets under the paper's criterion, one event per step (the scenes the solver tests
were written for)."""

CENTER_CRACK_PAPER = (*PAPER_CRITERION, "run.dt=0.02")
"""The center-crack preset as it was before the material criterion: the paper's criterion, one
event per step, 0.02 s steps (the scene the curve tests were written for, torn step by step)."""

CENTER_CRACK_PAPER_FLAGS = tuple(flag for s in CENTER_CRACK_PAPER for flag in ("--set", s))
"""The same as command-line flags."""


def make_scenario(name: str, *sets: str, **keys) -> Scenario:
    """The preset ``name`` built with overrides, as ``--set`` gives them: each of ``sets`` a
    'table.key=value' (a TOML value), each keyword ``table_key=value`` a Python value for
    table.key (the table is the name up to the first underscore: mesh_grid=8, run_device="cpu",
    solver_amg_sweeps=2)."""
    overrides = list(sets)
    for keyword, value in keys.items():
        table, key = keyword.split("_", 1)
        overrides.append(f"{table}.{key}={toml_value(value)}")
    preset, config = load_config(name)
    return build(preset, apply_overrides(config, overrides))


def device_mesh(device="cpu", dtype="float64") -> DeviceMesh:
    """A DeviceMesh on the device called ``device``."""
    return DeviceMesh(resolve_device(device), dtype)


def analysis(device="cpu", dtype="float64") -> FractureAnalysis:
    """A FractureAnalysis on a new DeviceMesh of ``device``."""
    return FractureAnalysis(device_mesh(device, dtype))


def linear_system(mesh: DeviceMesh, pattern, pos, tri, material, element, rhs=None, load=None, prescribed=None,
                  version=None) -> LinearSystem:
    """The system K_ff u = rhs (a reduced right-hand side: the load at the solved DOFs) or of the
    (N, 2) ``load``, K of the triangles ``tri`` at positions ``pos``."""
    if load is None:
        load = pattern.expand(np.asarray(rhs, dtype=np.float64))
    return LinearSystem(pattern, mesh, pos, tri, material, element, load, prescribed,
                        np.ones(pattern.node_count, dtype=bool), version)


class ScipyChecked:
    """A solver that also solves each system with scipy's spsolve. ``steps``: per solve, (its
    reduced solution, scipy's, its relative residual ||K x - b|| / ||b||, the DOFs, whether it
    factored, its CG iterations, whether it assembled the whole K (the system's COO values)),
    read from the inner solver's stats."""

    name = "checked"

    def __init__(self, inner):
        self.inner, self.stats, self.steps = inner, inner.stats, []

    def notify_topology_changed(self, node_map, touched_nodes):
        self.inner.notify_topology_changed(node_map, touched_nodes)

    def solve(self, system):
        from warp_paper.solvers import ScipySolver

        result = self.inner.solve(system)
        assembled = "values" in system.__dict__  # the cached property, before scipy reads it
        pattern = system.pattern
        x = pattern.reduce(result.node_displacement)
        expected = pattern.reduce(ScipySolver(resolve_device("cpu")).solve(system).node_displacement)
        rhs = system.rhs
        residual = np.linalg.norm(system.matrix() @ x - rhs) / (np.linalg.norm(rhs) or 1.0) if rhs.size else 0.0
        stats = self.inner.stats
        self.steps.append((x, expected, residual, pattern.free_count, stats.last_factored, stats.last_iterations,
                           assembled))
        return result
