"""Scenario configuration: TOML files with sections [mesh], [material], [boundary], [load], [run].

Every preset is such a file shipped in ``warp_paper/app/scenarios/``; ``--set section.key=value``
overrides any key. :func:`build` validates the whole configuration before any work starts and
raises :class:`~warp_paper.errors.InputError` naming the field and the bad value.
"""

from __future__ import annotations

import contextlib
import copy
import difflib
import io
import sys
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from ..mesh import Mesh
from ..mesh.generators import (as_polygon, as_slit, check_span, equilateral_mesh, equilateral_node_count, grid_mesh,
                              grid_node_count, polygon_area, polygon_mesh, polygon_node_count)
from ..errors import InputError, MeshError
from ..model import UNTIL, Control, Material, Model
from ..simulation import SimConfig

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["Scenario", "list_presets", "load_config", "parse_override", "apply_overrides", "build",
           "dump_config"]

MESH_KEYS = {
    "grid": {"width", "height", "grid", "nx", "ny"},
    "alternating": {"width", "height", "grid", "nx", "ny"},
    "equilateral": {"width", "height", "edge_length", "slits"},
    "polygon": {"outline", "edge_length", "holes", "slits"},
    "file": {"file"},
}
"""The [mesh] keys each mesh kind takes (besides ``kind``); any other key is an error."""

DEFAULT_MAX_NODES = 4_000_000
"""Largest mesh, in nodes, that :func:`build` makes unless run.max_nodes (--max-nodes) says
otherwise: a guard against a size typed wrong, which would otherwise exhaust the memory."""

BYTES_PER_NODE = 8000
"""Memory a node takes in a run on the CPU with CHOLMOD, for the estimate in a refusal: the peak
resident memory of the largest grid in bench/results/step_cpu.json over its node count."""

SCHEMA = {
    "mesh": {"kind"}.union(*MESH_KEYS.values()),
    "material": {"E", "A", "t", "nu", "tau"},
    "boundary": {"fixed"},
    "load": {"loads", "rate"},
    "run": {"mode", "element", "steps", "seed", "events_per_step", "criterion", "h_ref", "dt", "detached",
            "until", "dtype", "solver", "device", "deterministic", "max_nodes"},
}
TOP_LEVEL = {"description"}
REGION_KEYS = {"edge", "box", "circle", "nodes", "force", "total_force", "displacement"}


@dataclass
class Scenario:
    """A built scenario: what a Simulator needs, plus the run length and the resolved config."""

    name: str
    model: Model
    control: Control
    sim_config: SimConfig
    steps: int
    until: str
    seed: int
    config: dict

    def simulator(self):
        """A :class:`~warp_paper.simulation.Simulator` of this scenario's model, control and config."""
        from ..simulation import Simulator

        return Simulator(self.model, self.control, self.sim_config)


def _preset_dir():
    return resources.files("warp_paper.app.scenarios")


def list_presets() -> dict[str, str]:
    """Preset name -> its one-line description."""
    out = {}
    for entry in sorted(_preset_dir().iterdir(), key=lambda p: p.name):
        if entry.name.endswith(".toml"):
            out[entry.name[:-5]] = tomllib.loads(entry.read_text()).get("description", "")
    return out


def _suggest(name: str, choices) -> str:
    close = difflib.get_close_matches(name, list(choices), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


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
    name = scenario or "paper-fig1b"
    if name == "custom":
        raise InputError("scenario 'custom' needs --config FILE (copy a preset's TOML and edit it)")
    if name not in presets:
        raise InputError(f"unknown scenario {name!r}{_suggest(name, presets)}; "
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
    """A copy of ``config`` with each 'section.key=value' override applied (keys checked)."""
    out = copy.deepcopy(config)
    for text in overrides:
        section, key, value = parse_override(text)
        _check_key(section, key)
        out.setdefault(section, {})[key] = value
    return out


def _check_key(section: str, key: str | None = None) -> None:
    if section not in SCHEMA:
        raise InputError(f"unknown config section [{section}]{_suggest(section, SCHEMA)}; "
                         f"sections: {', '.join(SCHEMA)}")
    if key is not None and key not in SCHEMA[section]:
        raise InputError(f"unknown key {section}.{key}{_suggest(key, SCHEMA[section])}")


def validate_keys(config: dict) -> None:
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


def _finite(value) -> bool:
    """Whether a TOML number is finite as a float (an integer too large for one is not)."""
    try:
        return bool(np.isfinite(float(value)))
    except OverflowError:
        return False


def _number(section: str, body: dict, key: str, default=None, positive=False, integer=False):
    value = body.get(key, default)
    if value is None:
        raise InputError(f"{section}.{key} is required")
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not _finite(value):
        raise InputError(f"{section}.{key} must be a finite number, got {value!r}")
    if integer and int(value) != value:
        raise InputError(f"{section}.{key} must be an integer, got {value!r}")
    if positive and value <= 0:
        raise InputError(f"{section}.{key} must be positive, got {value!r}")
    return int(value) if integer else float(value)


def build_mesh(body: dict, max_nodes: int = DEFAULT_MAX_NODES) -> Mesh:
    """The sheet mesh of a [mesh] section; its size is estimated first and a mesh of more than
    ``max_nodes`` nodes refused."""
    kind = body.get("kind", "grid")
    kinds = tuple(MESH_KEYS)
    if kind not in kinds:
        raise InputError(f"mesh.kind must be one of {', '.join(kinds)}; got {kind!r}{_suggest(str(kind), kinds)}")
    _check_mesh_keys(body, kind)
    try:
        if kind == "file":
            return _mesh_from_file(body, max_nodes)
        if kind == "polygon":
            return _polygon(body, max_nodes)
        width = _number("mesh", body, "width", 0.2, positive=True)
        height = _number("mesh", body, "height", 0.2, positive=True)
        check_span(width, height)
        if kind == "equilateral":
            h = _number("mesh", body, "edge_length", positive=True)
            _check_size(equilateral_node_count(width, height, h), max_nodes,
                        f"mesh.edge_length = {h:g} on {width:g} x {height:g} m")
            return equilateral_mesh(width, height, h, slits=_list(body, "slits"))
        grid = _number("mesh", body, "grid", 24, integer=True)  # named as itself, not as the nx it sets
        nx = _number("mesh", body, "nx", grid, integer=True)
        ny = _number("mesh", body, "ny", grid, integer=True)
        if nx < 2 or ny < 2:
            raise InputError(f"mesh.grid (nx, ny) must be at least 2, got {nx} x {ny}")
        _check_size(grid_node_count(nx, ny), max_nodes, f"mesh.grid = {nx} x {ny}")
        return grid_mesh(width, height, nx, ny, "one" if kind == "grid" else "alternating")
    except MeshError as exc:
        raise InputError(f"mesh.{exc}" if exc.field else f"mesh: {exc}") from None


def _check_mesh_keys(body: dict, kind: str) -> None:
    """Reject each [mesh] key that the kind does not take (MESH_KEYS), by name."""
    unused = sorted(set(body) - MESH_KEYS[kind] - {"kind"})
    if not unused:
        return
    key = unused[0]
    if key in ("grid", "nx", "ny"):
        raise InputError(f"mesh.{key} (--grid) applies to grid meshes; a mesh of kind {kind!r} is sized by "
                         "mesh.edge_length (e.g. --set mesh.edge_length=0.01)")
    takers = [k for k, keys in MESH_KEYS.items() if key in keys]
    raise InputError(f"mesh.{key} does not apply to a mesh of kind {kind!r} (it takes "
                     f"{', '.join(sorted(MESH_KEYS[kind]))}); mesh.{key} is for kind {' or '.join(takers)}")


def _check_size(nodes: float, max_nodes: int, what: str) -> None:
    """Refuse a mesh estimated at more than ``max_nodes`` nodes, before any of it is made."""
    if nodes > max_nodes:
        nodes = _finite(nodes) and float(nodes) or float("inf")
        raise InputError(f"{what} gives about {nodes:.3g} nodes, about {_bytes(nodes * BYTES_PER_NODE)} "
                         f"of memory to simulate; the limit is run.max_nodes = {max_nodes} "
                         "(raise it with --max-nodes N if this machine has the memory)")


def _bytes(count: float) -> str:
    for unit in ("B", "kB", "MB", "GB", "TB", "PB"):
        if count < 1000 or unit == "PB":
            return f"{count:.3g} {unit}"
        count /= 1000
    return f"{count:.3g} PB"  # pragma: no cover


def _polygon(body: dict, max_nodes: int) -> Mesh:
    """A polygon mesh: its outline parsed and its size estimated before the holes are traced."""
    h = _number("mesh", body, "edge_length", positive=True)
    outline = as_polygon(body.get("outline", ()), "outline")
    slits = [as_slit(s, k) for k, s in enumerate(_list(body, "slits"))]
    slit_length = sum(float(np.linalg.norm(s[1] - s[0])) for s in slits)
    _check_size(polygon_node_count(outline, h, slit_length), max_nodes,
                f"mesh.edge_length = {h:g} on an outline of {abs(polygon_area(outline)):.3g} m^2")
    holes = [_hole_polygon(hole, h, k, outline) for k, hole in enumerate(_list(body, "holes"))]
    return polygon_mesh(outline, h, holes=holes, slits=slits)


def _list(body: dict, key: str) -> list:
    value = body.get(key, [])
    if not isinstance(value, list):
        raise InputError(f"mesh.{key} must be a list, got {value!r}")
    return value


def _hole_polygon(hole, h: float, k: int, outline: np.ndarray):
    """A hole is a polygon (a list of points) or a circle [cx, cy, r], traced at edge length h; a
    circle must fit in the outline's bounding box (so tracing it is bounded by the sheet's size)."""
    if isinstance(hole, (list, tuple)) and len(hole) == 3 and not any(isinstance(v, (list, tuple)) for v in hole):
        cx, cy, r = _floats(hole, 3, f"mesh.holes[{k}]")
        if r <= 0:
            raise InputError(f"mesh.holes[{k}]: circle radius must be positive, got {r}")
        lo, hi = outline.min(axis=0), outline.max(axis=0)
        if cx - r <= lo[0] or cy - r <= lo[1] or cx + r >= hi[0] or cy + r >= hi[1]:
            raise InputError(f"mesh.holes[{k}] (circle at ({cx:g}, {cy:g}), radius {r:g}) is not inside the "
                             "outline (a hole must lie within the sheet without touching its edge)")
        n = max(12, int(np.ceil(2 * np.pi * r / h)))
        a = 2 * np.pi * np.arange(n) / n
        return np.column_stack([cx + r * np.cos(a), cy + r * np.sin(a)])
    return hole


def _mesh_from_file(body: dict, max_nodes: int) -> Mesh:
    path = Path(str(body.get("file", "")))
    if not path.is_file():
        raise InputError(f"mesh.file: no such file {str(path)!r}")
    try:
        import meshio
    except ImportError:
        raise InputError("mesh.file needs meshio (pip install 'warp-paper[export]')") from None
    m = _read_mesh_file(meshio, path)
    tri = [c.data for c in m.cells if c.type == "triangle"]
    if not tri:
        raise InputError(f"mesh.file {str(path)!r}: has no triangle cells")
    _check_size(len(m.points), max_nodes, f"mesh.file {str(path)!r}")
    try:
        return Mesh(m.points[:, :2], np.concatenate(tri))
    except MeshError as exc:
        raise InputError(f"mesh.file {str(path)!r}: {exc}") from None


def _read_mesh_file(meshio, path: Path):
    """meshio.read, quiet: meshio prints its errors and calls sys.exit on a file it cannot read."""
    said = io.StringIO()
    try:
        with contextlib.redirect_stdout(said), contextlib.redirect_stderr(said):
            return meshio.read(path)
    except (Exception, SystemExit) as exc:  # meshio raises many types, and SystemExit, for unreadable files
        detail = " ".join(said.getvalue().split()) or str(exc) or type(exc).__name__
        raise InputError(f"mesh.file {str(path)!r}: cannot read it as a mesh ({detail[:200]})") from None


def select_region(region: dict, position: np.ndarray, boundary: np.ndarray, where: str) -> np.ndarray:
    """Node indices selected by a region table: edge = 'bottom'|'top'|'left'|'right'|'boundary',
    box = [x0, y0, x1, y1], circle = [cx, cy, r], nodes = [i, ...]; several keys intersect."""
    if not isinstance(region, dict):
        raise InputError(f"{where} must be a table like {{ edge = \"bottom\" }}, got {region!r}")
    unknown = set(region) - REGION_KEYS
    if unknown:
        key = sorted(unknown)[0]
        raise InputError(f"{where}: unknown key {key!r}{_suggest(key, REGION_KEYS)}")
    mask = np.ones(len(position), dtype=bool)
    lo, hi = position.min(axis=0), position.max(axis=0)
    tol = 1e-9 * max(1.0, float(np.max(hi - lo)))
    if "edge" in region:
        edges = {"bottom": position[:, 1] <= lo[1] + tol, "top": position[:, 1] >= hi[1] - tol,
                 "left": position[:, 0] <= lo[0] + tol, "right": position[:, 0] >= hi[0] - tol}
        name = region["edge"]
        if name == "boundary":
            on = np.zeros(len(position), bool)
            on[boundary] = True
            mask &= on
        elif name in edges:
            mask &= edges[name]
        else:
            raise InputError(f"{where}.edge must be bottom, top, left, right or boundary; got {name!r}")
    if "box" in region:
        box = _floats(region["box"], 4, f"{where}.box")
        mask &= ((position[:, 0] >= box[0] - tol) & (position[:, 0] <= box[2] + tol)
                 & (position[:, 1] >= box[1] - tol) & (position[:, 1] <= box[3] + tol))
    if "circle" in region:
        cx, cy, r = _floats(region["circle"], 3, f"{where}.circle")
        if r <= 0:
            raise InputError(f"{where}.circle: the radius must be positive, got {r:g}")
        mask &= np.hypot(position[:, 0] - cx, position[:, 1] - cy) <= r + tol
    if "nodes" in region:
        idx = np.asarray(region["nodes"])
        if idx.ndim != 1 or not np.issubdtype(idx.dtype, np.integer) or (idx < 0).any() or (idx >= len(position)).any():
            raise InputError(f"{where}.nodes must be node indices in [0, {len(position)}), got {region['nodes']!r}")
        pick = np.zeros(len(position), bool)
        pick[idx] = True
        mask &= pick
    if not ({"edge", "box", "circle", "nodes"} & set(region)):
        raise InputError(f"{where} selects nothing: give edge, box, circle or nodes")
    nodes = np.flatnonzero(mask)
    if nodes.size == 0:
        raise InputError(f"{where} = {region!r} selects no node")
    return nodes


def _floats(value, count: int, where: str) -> np.ndarray:
    try:
        out = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError, OverflowError):
        raise InputError(f"{where} must be {count} numbers, got {value!r}") from None
    booleans = any(isinstance(v, bool) for v in np.asarray(value, dtype=object).reshape(-1))
    if out.size != count or not np.isfinite(out).all() or booleans:
        raise InputError(f"{where} must be {count} finite numbers, got {value!r}")
    return out


def build_control(config: dict, m: Mesh) -> Control:
    """Fixed nodes and loads from [boundary] and [load]."""
    pos, boundary = m.node_position, m.boundary_nodes()
    n = m.node_count
    fixed = np.zeros(n, bool)
    fixed_disp = np.zeros((n, 2))
    load = np.zeros((n, 2))
    regions = config.get("boundary", {}).get("fixed", [])
    if not isinstance(regions, list):
        raise InputError(f"boundary.fixed must be a list of regions, e.g. fixed = [{{ edge = \"bottom\" }}]; "
                         f"got {regions!r}")
    if not regions:
        raise InputError("boundary.fixed is empty: fix at least one region, e.g. fixed = [{ edge = \"bottom\" }]")
    for k, region in enumerate(regions):
        for key in ("force", "total_force", "displacement"):
            if isinstance(region, dict) and key in region:
                raise InputError(f"boundary.fixed[{k}].{key}: fixed regions take no {key}; put it under [load]")
        fixed[select_region(region, pos, boundary, f"boundary.fixed[{k}]")] = True
    loads = config.get("load", {}).get("loads", [])
    if not isinstance(loads, list):
        raise InputError(f"load.loads must be a list of regions with a force, e.g. loads = [{{ edge = \"top\", "
                         f"total_force = [0.0, 10.0] }}]; got {loads!r}")
    for k, region in enumerate(loads):
        where = f"load.loads[{k}]"
        nodes = select_region(region, pos, boundary, where)
        given = [key for key in ("force", "total_force", "displacement") if key in region]
        if len(given) != 1:
            raise InputError(f"{where} needs exactly one of force, total_force, displacement; got {given or 'none'}")
        vec = _floats(region[given[0]], 2, f"{where}.{given[0]}")
        if given[0] == "displacement":
            fixed[nodes] = True
            fixed_disp[nodes] = vec
        elif given[0] == "total_force":
            load[nodes] += vec * _traction_weights(m, nodes)[:, None]
        else:
            load[nodes] += vec
    rate = _number("load", config.get("load", {}), "rate", 1.0, positive=True)
    if fixed.sum() < 2:
        raise InputError(f"boundary.fixed selects {int(fixed.sum())} node(s); at least two are needed to hold "
                         "the sheet (one fixed node lets it rotate)")
    return Control(node_fixed=fixed, node_load=load, node_fixed_displacement=fixed_disp, load_rate=rate)


def _traction_weights(m: Mesh, nodes: np.ndarray) -> np.ndarray:
    """Shares of a total force among ``nodes`` (sum 1): a uniform traction along the boundary
    edges joining them (each edge gives half its length to each end), so the ends of a loaded
    edge are not overloaded; equal shares when the nodes share no boundary edge."""
    a, b = m.boundary_edges()
    selected = np.zeros(m.node_count, bool)
    selected[nodes] = True
    use = selected[a] & selected[b]
    a, b = a[use], b[use]
    length = np.linalg.norm(m.node_position[a] - m.node_position[b], axis=1)
    weight = np.bincount(a, length / 2, m.node_count) + np.bincount(b, length / 2, m.node_count)
    w = weight[nodes]
    return w / w.sum() if w.sum() > 0 else np.full(len(nodes), 1.0 / len(nodes))


def build(name: str, config: dict) -> Scenario:
    """Validate ``config`` and build its model, control and simulation settings."""
    validate_keys(config)
    run = dict(config.get("run", {}))
    max_nodes = _number("run", run, "max_nodes", DEFAULT_MAX_NODES, positive=True, integer=True)
    m = build_mesh(config.get("mesh", {}), max_nodes)
    mat_body = config.get("material", {})
    material = Material(**{key: _number("material", mat_body, key) for key in mat_body})
    control = build_control(config, m)
    steps = _number("run", run, "steps", 100, integer=True)
    if steps < 0:
        raise InputError(f"run.steps must be >= 0, got {steps}")
    seed = _number("run", run, "seed", 0, integer=True)
    until = run.get("until", "steps")
    if until not in UNTIL:
        raise InputError(f"run.until must be steps, separated or events; got {until!r}")
    sim_keys = {k: v for k, v in run.items() if k not in ("steps", "seed", "until", "max_nodes")}
    for key in {"dt", "h_ref"} & set(sim_keys):
        sim_keys[key] = _number("run", run, key, positive=True)
    sim_config = SimConfig(**sim_keys)
    return Scenario(name, Model.from_mesh(m, material), control, sim_config, steps, until, seed, config)
