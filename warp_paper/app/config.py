"""Scenario configuration: TOML files with the tables [mesh], [material], [boundary], [load],
[run] and [solver], each a dataclass of the configuration tree (:data:`TABLES`).

Every preset is such a file shipped in ``warp_paper/app/scenarios/``; ``--set table.key=value``
overrides any key. The tree's fields are the one source of every key's default, meaning and
check (warp_paper.settings): :func:`build` checks the whole configuration before any work starts
and raises :class:`~warp_paper.errors.InputError` naming the key and the bad value; the schema,
the "did you mean" hints and ``warp-paper scenarios --show`` (:func:`show_config`) are read from
the same fields.
"""

from __future__ import annotations

import copy
import dataclasses
import sys
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from ..errors import InputError
from ..model import Control, Material, Model
from ..settings import suggest
from ..simulation import RunConfig
from ..solvers import SolverConfig
from .mesh_config import MeshConfig
from .regions import BoundaryConfig, LoadConfig, build_control

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["Scenario", "ScenarioConfig", "TABLES", "DEFAULT_SCENARIO", "list_presets", "load_config",
           "parse_override", "apply_overrides", "validate_keys", "build", "dump_config"]

DEFAULT_SCENARIO = "paper-fig1b"
"""The scenario of a command given none (and of ``warp-paper demo``)."""

TABLES = {"mesh": MeshConfig, "material": Material, "boundary": BoundaryConfig, "load": LoadConfig,
          "run": RunConfig, "solver": SolverConfig}
"""The tables of a scenario file, each the dataclass of its keys."""

TOP_LEVEL = {"description"}


@dataclass(frozen=True)
class ScenarioConfig:
    """A whole scenario file, checked: one dataclass per table (:data:`TABLES`)."""

    mesh: MeshConfig = dataclasses.field(default_factory=MeshConfig)
    material: Material = dataclasses.field(default_factory=Material)
    boundary: BoundaryConfig = dataclasses.field(default_factory=BoundaryConfig)
    load: LoadConfig = dataclasses.field(default_factory=LoadConfig)
    run: RunConfig = dataclasses.field(default_factory=RunConfig)
    solver: SolverConfig = dataclasses.field(default_factory=SolverConfig)
    description: str = ""

    @classmethod
    def from_dict(cls, config: dict) -> "ScenarioConfig":
        """The tree of a file's ``config``: its tables and keys, then every value."""
        validate_keys(config)
        tables = {name: table.from_table(config.get(name, {})) for name, table in TABLES.items()}
        return cls(**tables, description=str(config.get("description", "")))


@dataclass
class Scenario:
    """A built scenario: its model and control, its checked configuration (``settings``) and the
    file's configuration as given (``config``, which summaries and checkpoints record)."""

    name: str
    model: Model
    control: Control
    settings: ScenarioConfig
    config: dict

    @property
    def run(self) -> RunConfig:
        return self.settings.run

    @property
    def steps(self) -> int:
        return self.settings.run.steps

    @property
    def until(self) -> str:
        return self.settings.run.until

    @property
    def seed(self) -> int:
        return self.settings.run.seed

    def simulator(self):
        """A :class:`~warp_paper.simulation.Simulator` of this scenario's model, control and settings."""
        from ..simulation import Simulator

        return Simulator(self.model, self.control, self.settings.run, self.settings.solver)

    @classmethod
    def load(cls, name_or_path: str | Path = DEFAULT_SCENARIO, **tables) -> "Scenario":
        """A preset by name, or a TOML file (a Path, or a str ending in .toml or holding a /), with
        keys replaced per table: ``Scenario.load("pull-apart", mesh={"grid": 12},
        run={"mode": "elastic"})``. Every key is checked as ``--set`` checks it and the whole
        configuration as :func:`build` does; an InputError names what is wrong."""
        text = str(name_or_path)
        as_file = isinstance(name_or_path, Path) or text.endswith(".toml") or "/" in text
        name, config = load_config(None, name_or_path) if as_file else load_config(text)
        config = copy.deepcopy(config)
        for table, keys in tables.items():
            _check_key(table)
            if not isinstance(keys, dict):
                raise InputError(f"Scenario.load({table}=...) takes a dict of keys, e.g. {{'grid': 12}}; got {keys!r}")
            for key, value in keys.items():
                _check_key(table, key)
                config.setdefault(table, {})[key] = value
        return build(name, config)

    def __repr__(self) -> str:
        run = self.settings.run
        return (f"Scenario({self.name!r}: {self.model.node_count} nodes, {self.model.tri_count} triangles, "
                f"{run.element} {run.mode} mode, {run.steps} steps until {run.until})")


def _preset_dir():
    return resources.files("warp_paper.app.scenarios")


def list_presets() -> dict[str, str]:
    """Preset name -> its one-line description."""
    out = {}
    for entry in sorted(_preset_dir().iterdir(), key=lambda p: p.name):
        if entry.name.endswith(".toml"):
            out[entry.name[:-5]] = tomllib.loads(entry.read_text()).get("description", "")
    return out


def load_config(scenario: str | None = None, path: str | Path | None = None) -> tuple[str, dict]:
    """The configuration of a preset (by name) or of a TOML file, as (name, dict)."""
    if path is not None:
        p = Path(path)
        if not p.is_file():
            raise InputError(f"--config {str(p)!r}: {'is a directory' if p.is_dir() else 'no such file'}")
        try:
            return p.stem, tomllib.loads(p.read_bytes().decode("utf-8"))
        except OSError as exc:
            raise InputError(f"--config {str(p)!r}: cannot read it ({exc.strerror})") from None
        except UnicodeDecodeError as exc:
            raise InputError(f"--config {str(p)!r}: not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at "
                             f"offset {exc.start}); TOML files are UTF-8") from None
        except tomllib.TOMLDecodeError as exc:
            raise InputError(f"--config {str(p)!r}: not valid TOML ({exc})") from None
    presets = list_presets()
    name = scenario or DEFAULT_SCENARIO
    if name == "custom":
        raise InputError("scenario 'custom' needs --config FILE (copy a preset's TOML and edit it)")
    if name not in presets:
        raise InputError(f"unknown scenario {name!r}{suggest(name, presets)}; "
                         f"known: {', '.join(presets)}, custom")
    return name, tomllib.loads((_preset_dir() / f"{name}.toml").read_text())


def parse_override(text: str) -> tuple[str, str, object]:
    """'section.key=value' -> (section, key, value); the value is parsed as TOML, else a string."""
    if "=" not in text or "." not in text.split("=", 1)[0]:
        raise InputError(f"--set {text!r}: expected section.key=value, e.g. material.tau=2.5")
    lhs, rhs = text.split("=", 1)
    section, key = lhs.strip().split(".", 1)
    try:
        value = tomllib.loads(f"v = {rhs.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = rhs.strip()
    return section, key, value


def apply_overrides(config: dict, overrides) -> dict:
    """A copy of ``config`` with each 'table.key=value' override applied (keys checked)."""
    out = copy.deepcopy(config)
    for text in overrides:
        section, key, value = parse_override(text)
        _check_key(section, key)
        out.setdefault(section, {})[key] = value
    return out


def _check_key(section: str, key: str | None = None) -> None:
    if section not in TABLES:
        raise InputError(f"unknown config section [{section}]{suggest(section, TABLES)}; "
                         f"sections: {', '.join(TABLES)}")
    if key is not None:
        TABLES[section].check_key(key)


def validate_keys(config: dict) -> None:
    """Refuse an unknown table or key of ``config`` (a file's dict), or a table that is not one."""
    for section, body in config.items():
        if section in TOP_LEVEL:
            continue
        _check_key(section)
        if not isinstance(body, dict):
            raise InputError(f"[{section}] must be a table, got {body!r}")
        for key in body:
            _check_key(section, key)


def dump_config(config: dict) -> str:
    """The configuration as TOML text (round-trips through :func:`load_config`)."""
    import tomli_w

    return tomli_w.dumps(config)


def build(name: str, config: dict) -> Scenario:
    """Check ``config`` (a file's dict) and build its model and control."""
    settings = ScenarioConfig.from_dict(config)
    mesh = settings.mesh.build(settings.run.max_nodes)
    control = build_control(settings.boundary, settings.load, mesh)
    return Scenario(name, Model.from_mesh(mesh, settings.material), control, settings, config)
