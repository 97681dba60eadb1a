"""The command line's scenario options (shared by run, view and sweep), and the scenario they describe."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ..errors import InputError
from ..fem.elements import ELEMENTS
from ..simulation import UNTIL, RunConfig
from ..simulation.modes import MODES
from ..solvers import SOLVERS
from .config import DEFAULT_SCENARIO

__all__ = ["add_scenario_options", "scenario_from_args"]


def add_scenario_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", help=f"preset name (see 'warp-paper scenarios'); default {DEFAULT_SCENARIO}")
    p.add_argument("--config", type=Path, help="a scenario TOML file (the 'custom' scenario)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override a config key, e.g. --set material.tau=2.5 (repeatable)")
    p.add_argument("--grid", type=int, help="nodes per side of the grid mesh (mesh.grid)")
    p.add_argument("--steps", type=int, help="number of steps (run.steps)")
    p.add_argument("--model", choices=list(ELEMENTS), help="element model (run.element)")
    p.add_argument("--mode", choices=list(MODES), help="paper: accumulate u per step; elastic: ramp loads")
    p.add_argument("--device", help="Warp device: cpu or cuda (default: the GPU when present)")
    p.add_argument("--dtype", choices=["float32", "float64"], help="kernel precision (run.dtype)")
    p.add_argument("--solver", choices=list(SOLVERS), help="linear solver (run.solver)")
    p.add_argument("--until", choices=list(UNTIL), help="stop condition (run.until)")
    p.add_argument("--seed", type=int, help="seed of the torn-edge noise (run.seed)")
    p.add_argument("--max-nodes", type=int, help="refuse a mesh estimated above this many nodes (run.max_nodes, "
                                                 f"default {RunConfig().max_nodes})")


def scenario_from_args(args):
    """Build the scenario the options describe (validates everything; writes nothing)."""
    from .config import apply_overrides, build, load_config

    if args.config is not None and args.scenario not in (None, "custom"):
        raise InputError("give either --scenario or --config, not both")
    if args.scenario == "custom" and args.config is None:
        raise InputError("--scenario custom needs --config FILE (copy a preset's TOML and edit it)")
    name, config = load_config(None if args.scenario == "custom" else args.scenario, args.config)
    flags = {"mesh.grid": args.grid, "run.steps": args.steps, "run.element": args.model, "run.mode": args.mode,
             "run.device": args.device, "run.dtype": args.dtype, "run.solver": args.solver,
             "run.until": args.until, "run.seed": args.seed, "run.max_nodes": args.max_nodes}
    overrides = list(args.overrides) + [f"{k}={json.dumps(v)}" for k, v in flags.items() if v is not None]
    return build(name, apply_overrides(config, overrides))
