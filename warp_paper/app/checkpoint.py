"""Checkpoint files (``OUT/checkpoints/step_00000.npz``): their arrays, and their validation.

A checkpoint holds the complete run as plain arrays plus a JSON ``meta`` string (never a pickle).
:func:`load_checkpoint` checks a file as strictly as :func:`~warp_paper.app.config.build` checks a
config, so that a damaged or crafted file is refused by name (InputError, the CLI's exit 2) and
never resumed with its corruption copied into new outputs:

- the file is an .npz archive that reads whole (an empty, truncated, corrupt, text or random
  file is refused as such; an object array, which warp-paper never writes, too);
- every array of :data:`CHECKPOINT_ARRAYS` is there, with its dtype and its shape in the node,
  triangle and crack-edge counts N, M, K of the file;
- floats are finite; indices lie in range (triangle and crack-edge nodes in [0, N), partners in
  [0, K) and paired both ways); the rest mesh passes :func:`~warp_paper.mesh.check_mesh`;
- the curves' regions (:data:`REGION_ARRAYS`, docs/method.md section 23), where the file holds
  them, are segments of nodes in range with finite weights, of regions of known kinds (a
  checkpoint without them resumes without curves);
- every key of :data:`CHECKPOINT_META` is there with its type and range (counts are integers
  >= 0, times finite and >= 0, fracture events name a node in range with a finite normal).
"""

from __future__ import annotations

import json
import math
import numbers
import zipfile
import zlib
from pathlib import Path

import numpy as np

from ..errors import CheckpointError, MeshError
from ..files import read_npz
from ..mesh import check_mesh
from ..model import REGION_KINDS, Control, Model, Region, Regions, State
from .state_files import crack_edge_arrays

__all__ = ["CHECKPOINT_ARRAYS", "CHECKPOINT_META", "REGION_ARRAYS", "checkpoint_arrays", "load_checkpoint",
           "region_arrays", "regions_from_arrays"]

CHECKPOINT_ARRAYS = {
    "node_rest_position": ("float", ("N", 2)),
    "tri_nodes": ("int", ("M", 3)),
    "crack_edge_nodes": ("int", ("K", 2)),
    "crack_edge_partner": ("int", ("K",)),
    "crack_edge_crack": ("int", ("K",)),
    "crack_edge_arc": ("float", ("K", 2)),
    "node_fixed": ("bool", ("N",)),
    "node_load": ("float", ("N", 2)),
    "node_fixed_displacement": ("float", ("N", 2)),
    "load_rate": ("float", ()),
    "node_position": ("float", ("N", 2)),
    "node_displacement": ("float", ("N", 2)),
}
"""name -> (kind, shape in the counts N (nodes), M (triangles), K (crack edges)). Floats are
float64, integers int32 or int64 (held as int32), booleans bool."""

_SIZE_OF = {"N": "node_rest_position", "M": "tri_nodes", "K": "crack_edge_nodes"}
_INDEX_RANGE = {"tri_nodes": "N", "crack_edge_nodes": "N", "crack_edge_partner": "K"}

CHECKPOINT_META = {
    "scenario": "str", "config": "dict", "steps": "steps", "events": "dicts", "sim_events": "sim_events",
    "detached": "detached", "state_time": "time", "state_step": "count", "wall_seconds": "time",
    "options": "options", "topology_version": "count",
}
"""meta key -> the rule its value follows (see _META_RULES); ``stopped`` (bool) is optional."""

REGION_ARRAYS = ("region_offset", "region_node", "region_weight", "region_meta")
"""The control's :class:`~warp_paper.model.Regions`: segment offsets (R + 1,), nodes (S,), weights
(S,) and a JSON string of [name, kind, [x, y]] per region. All or none."""

_ZIP_MAGIC = b"PK\x03\x04"


def checkpoint_arrays(model: Model, control: Control, state: State) -> dict:
    """The arrays of a checkpoint of ``model``, ``control`` and ``state``."""
    return {
        "node_rest_position": model.node_rest_position, "tri_nodes": model.tri_nodes,
        **crack_edge_arrays(model.crack_edges), "node_fixed": control.node_fixed, "node_load": control.node_load,
        "node_fixed_displacement": control.node_fixed_displacement, "load_rate": np.array(control.load_rate),
        "node_position": state.node_position, "node_displacement": state.node_displacement,
        **region_arrays(control.regions),
    }


def region_arrays(regions: Regions | None) -> dict:
    """The arrays a checkpoint holds for ``regions`` (none when there are none)."""
    if regions is None:
        return {}
    return {"region_offset": regions.offset, "region_node": regions.node, "region_weight": regions.weight,
            "region_meta": np.array(json.dumps([[r.name, r.kind, list(r.vector)] for r in regions.regions]))}


def regions_from_arrays(arrays: dict, node_count: int) -> Regions | None:
    """The :class:`~warp_paper.model.Regions` of a checkpoint's arrays, None when it holds none (one
    written before curves were recorded); a CheckpointError says what is wrong with bad ones."""
    present = [k for k in REGION_ARRAYS if k in arrays]
    if not present:
        return None
    if len(present) != len(REGION_ARRAYS):
        missing = ", ".join(k for k in REGION_ARRAYS if k not in present)
        raise CheckpointError(f"holds {', '.join(present)} but not {missing}")
    offset, node, weight = (np.asarray(arrays[k]) for k in REGION_ARRAYS[:3])
    regions = _region_meta(arrays["region_meta"])
    ok = (offset.shape == (len(regions) + 1,) and offset.dtype.kind == "i" and node.ndim == 1
          and node.dtype.kind == "i" and weight.shape == node.shape and weight.dtype == np.float64
          and offset[0] == 0 and offset[-1] == len(node) and np.all(np.diff(offset) >= 0))
    if not ok:
        raise CheckpointError("region_offset, region_node and region_weight do not describe segments of the regions")
    if node.size and (node.min() < 0 or node.max() >= node_count):
        raise CheckpointError(f"region_node holds indices outside [0, {node_count})")
    if not (np.isfinite(weight).all() and (weight >= 0).all()):
        raise CheckpointError("region_weight holds a negative or non-finite weight")
    return Regions(regions, node_count, offset.astype(np.int64), node.astype(np.int64), weight)


def _region_meta(raw: np.ndarray) -> tuple:
    """The Regions' Region tuple from its JSON string."""
    try:
        regions = tuple(Region(str(name), kind, (float(v[0]), float(v[1]))) for name, kind, v in
                        json.loads(str(raw)))
    except (ValueError, TypeError, IndexError, OverflowError):
        raise CheckpointError("region_meta is not a list of [name, kind, [x, y]]") from None
    if any(r.kind not in REGION_KINDS for r in regions) or not all(np.isfinite(r.vector).all() for r in regions):
        raise CheckpointError(f"region_meta names a kind other than {', '.join(REGION_KINDS)} or a vector that "
                              "is not finite")
    return regions


def load_checkpoint(path: Path) -> dict:
    """A checkpoint's arrays and its decoded ``meta``, validated (module docstring); raises
    CheckpointError (an InputError) naming the file and what is wrong with it."""
    path = Path(path)
    where = f"checkpoint {str(path)!r}"
    try:
        out = _read(path)
        _check_arrays(out)
        out["meta"] = _check_meta(out["meta"], len(out["node_rest_position"]))
        out["regions"] = regions_from_arrays(out, len(out["node_rest_position"]))
    except CheckpointError as exc:
        raise CheckpointError(f"{where}: {exc}") from None
    return out


def _read(path: Path) -> dict:
    if not path.is_file():
        raise CheckpointError("no such file")
    try:
        with open(path, "rb") as f:
            head = f.read(4)
    except OSError as exc:
        raise CheckpointError(f"cannot read it ({exc.strerror})") from None
    if not head:
        raise CheckpointError("the file is empty")
    if head != _ZIP_MAGIC:
        raise CheckpointError("not a warp-paper checkpoint (not an .npz archive)")
    try:
        return read_npz(path)
    except ValueError as exc:
        if "pickle" in str(exc):
            raise CheckpointError("holds an object array; a warp-paper checkpoint holds plain arrays only") from None
        raise CheckpointError(f"corrupt or truncated ({_short(exc)})") from None
    except (OSError, EOFError, KeyError, zipfile.BadZipFile, zlib.error, RuntimeError) as exc:
        raise CheckpointError(f"corrupt or truncated ({type(exc).__name__}: {_short(exc)})") from None


def _short(exc: BaseException, limit: int = 120) -> str:
    text = " ".join(str(exc).split())
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _check_arrays(out: dict) -> None:
    missing = sorted(set(CHECKPOINT_ARRAYS) - set(out)) + ([] if "meta" in out else ["meta"])
    if missing:
        raise CheckpointError(f"not a warp-paper checkpoint (missing {', '.join(missing)})")
    sizes = {}
    for symbol, name in _SIZE_OF.items():
        if out[name].ndim < 1:
            raise CheckpointError(f"{name} has shape {out[name].shape}, expected {CHECKPOINT_ARRAYS[name][1]}")
        sizes[symbol] = out[name].shape[0]
    if sizes["M"] == 0:
        raise CheckpointError("tri_nodes holds no triangle")
    for name, (kind, shape) in CHECKPOINT_ARRAYS.items():
        out[name] = _checked_array(name, out[name], kind, tuple(sizes.get(d, d) for d in shape))
    for name, symbol in _INDEX_RANGE.items():
        a = out[name]
        if a.size and (a.min() < 0 or a.max() >= sizes[symbol]):
            raise CheckpointError(f"{name} holds indices outside [0, {sizes[symbol]}) (min {a.min()}, max {a.max()})")
    partner = out["crack_edge_partner"]
    own = np.arange(partner.size)
    if partner.size and not (np.all(partner[partner] == own) and np.all(partner != own)):
        raise CheckpointError("crack_edge_partner does not pair the crack edges (each edge's partner must name it "
                              "back)")
    if out["crack_edge_crack"].size and out["crack_edge_crack"].min() < 0:
        raise CheckpointError("crack_edge_crack holds a negative crack id")
    if not float(out["load_rate"]) > 0:
        raise CheckpointError(f"load_rate must be positive, got {float(out['load_rate'])}")
    try:
        check_mesh(out["node_rest_position"], out["tri_nodes"])
    except MeshError as exc:
        raise CheckpointError(f"its rest mesh is invalid: {exc}") from None


def _checked_array(name: str, a: np.ndarray, kind: str, shape: tuple) -> np.ndarray:
    if a.shape != shape:
        raise CheckpointError(f"{name} has shape {a.shape}, expected {shape}")
    ok = {"float": a.dtype == np.float64, "int": a.dtype in (np.int32, np.int64), "bool": a.dtype == np.bool_}[kind]
    if not ok:
        expected = {"float": "float64", "int": "int32 or int64", "bool": "bool"}[kind]
        raise CheckpointError(f"{name} has dtype {a.dtype}, expected {expected}")
    if kind == "float" and not np.isfinite(a).all():
        raise CheckpointError(f"{name} holds a non-finite value (NaN or inf)")
    if kind == "int":
        if a.size and (a.min() < np.iinfo(np.int32).min or a.max() > np.iinfo(np.int32).max):
            raise CheckpointError(f"{name} holds indices beyond int32")
        return a.astype(np.int32, copy=False)
    return a


def _check_meta(raw: np.ndarray, node_count: int) -> dict:
    if raw.shape != () or raw.dtype.kind != "U":
        raise CheckpointError(f"meta must be one JSON string, got an array of shape {raw.shape} and dtype {raw.dtype}")
    try:
        meta = json.loads(str(raw))
    except ValueError:
        raise CheckpointError("meta is not valid JSON") from None
    if not isinstance(meta, dict):
        raise CheckpointError(f"meta must be a JSON object, got {type(meta).__name__}")
    missing = sorted(set(CHECKPOINT_META) - set(meta))
    if missing:
        raise CheckpointError(f"not a warp-paper checkpoint (missing {', '.join(missing)})")
    for key, rule in CHECKPOINT_META.items():
        problem = _META_RULES[rule](meta[key], node_count)
        if problem:
            raise CheckpointError(f"meta.{key} {problem}")
    if not isinstance(meta.get("stopped", False), bool):
        raise CheckpointError(f"meta.stopped must be true or false, got {meta['stopped']!r}")
    return meta


def _is_int(v) -> bool:
    return isinstance(v, numbers.Integral) and not isinstance(v, bool)


def _is_number(v) -> bool:
    if not isinstance(v, numbers.Real) or isinstance(v, bool):
        return False
    try:
        return math.isfinite(v)
    except OverflowError:  # an integer too large for a float
        return False


def _count(v, n=None):
    return None if _is_int(v) and v >= 0 else f"must be an integer >= 0, got {_repr(v)}"


def _time(v, n=None):
    return None if _is_number(v) and v >= 0 else f"must be a finite number >= 0, got {_repr(v)}"


def _repr(v) -> str:
    text = repr(v)
    return text if len(text) <= 60 else text[:57] + "..."


def _typed(kind):
    return lambda v, n=None: None if isinstance(v, kind) else f"must be a {kind.__name__}, got {_repr(v)}"


def _dicts(v, n=None):
    if not isinstance(v, list) or not all(isinstance(e, dict) for e in v):
        return f"must be a list of tables, got {_repr(v)}"
    return None


def _steps(v, n=None):
    if _dicts(v):
        return _dicts(v)
    for k, s in enumerate(v):
        timings = s.get("timings")
        if not (_is_int(s.get("step")) and isinstance(timings, dict) and all(_is_number(t) for t in timings.values())):
            return f"[{k}] must hold an integer step and finite timings, got {_repr(s)}"
    return None


def _sim_events(v, n):
    if not isinstance(v, list):
        return f"must be a list, got {_repr(v)}"
    for k, item in enumerate(v):
        ok = isinstance(item, list) and len(item) == 2 and _count(item[0]) is None and isinstance(item[1], dict)
        e = item[1] if ok else {}
        normal = e.get("normal")
        ok = (ok and _is_int(e.get("node")) and 0 <= e["node"] < n and isinstance(normal, list) and len(normal) == 2
              and all(_is_number(c) for c in normal) and _is_number(e.get("eigenvalue", 0.0)))
        if not ok:
            return f"[{k}] must be [step, {{node in [0, {n}), normal [x, y], eigenvalue}}], got {_repr(item)}"
    return None


def _detached(v, n=None):
    if _dicts(v):
        return _dicts(v)
    for k, d in enumerate(v):
        if not all(_count(d.get(key)) is None for key in ("first_node", "node_count", "fixed_nodes", "step")):
            return f"[{k}] must hold integer first_node, node_count, fixed_nodes and step, got {_repr(d)}"
    return None


def _options(v, n=None):
    if not isinstance(v, dict):
        return f"must be a table, got {_repr(v)}"
    rules = {"save_states": lambda x: isinstance(x, bool), "save_every": lambda x: _is_int(x) and x >= 1,
             "checkpoint_every": lambda x: _is_int(x) and x >= 0,
             "export": lambda x: isinstance(x, list) and all(isinstance(f, str) for f in x)}
    for key, ok in rules.items():
        if key in v and not ok(v[key]):
            return f".{key} is invalid: {_repr(v[key])}"
    unknown = sorted(set(v) - set(rules))
    return f"has unknown keys {unknown}" if unknown else None


_META_RULES = {"str": _typed(str), "dict": _typed(dict), "dicts": _dicts, "steps": _steps, "sim_events": _sim_events,
               "detached": _detached, "time": _time, "count": _count, "options": _options}
