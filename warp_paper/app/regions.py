"""The [boundary] and [load] tables: regions of the sheet's nodes, what holds them and what pulls
them, and the :class:`~warp_paper.model.Control` they give on a mesh.

A region is a table: ``{ edge = "bottom" }`` (bottom, top, left, right, boundary),
``{ box = [x0, y0, x1, y1] }``, ``{ circle = [cx, cy, r] }``, ``{ nodes = [...] }``; several keys
intersect. A region that selects no node is an error.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..mesh import Mesh
from ..model import DEFAULT_LOAD_RATE, Control, Region, Regions
from ..settings import Table, number, setting, suggest

__all__ = ["BoundaryConfig", "LoadConfig", "REGION_KEYS", "select_region", "build_control", "floats"]

LOAD_KEYS = ("force", "total_force", "displacement")
"""What a load region gives: a force on each node, a total force shared along the edge, or a
prescribed displacement."""

REGION_KEYS = {"edge", "box", "circle", "nodes", *LOAD_KEYS}


def _fixed_regions(where, regions):
    if not isinstance(regions, list):
        raise InputError(f"{where} must be a list of regions, e.g. fixed = [{{ edge = \"bottom\" }}]; got {regions!r}")
    if not regions:
        raise InputError(f"{where} is empty: fix at least one region, e.g. fixed = [{{ edge = \"bottom\" }}]")
    for k, region in enumerate(regions):
        for key in LOAD_KEYS:
            if isinstance(region, dict) and key in region:
                raise InputError(f"{where}[{k}].{key}: fixed regions take no {key}; put it under [load]")
    return regions


def _load_regions(where, regions):
    if not isinstance(regions, list):
        raise InputError(f"{where} must be a list of regions with a force, e.g. loads = [{{ edge = \"top\", "
                         f"total_force = [0.0, 10.0] }}]; got {regions!r}")
    return regions


@dataclass(frozen=True)
class BoundaryConfig(Table):
    """What holds the sheet (the [boundary] table)."""

    TABLE = "boundary"

    fixed: list = setting(None, "regions of fixed nodes, their displacement 0 (at least one)", _fixed_regions,
                          default_factory=list)


@dataclass(frozen=True)
class LoadConfig(Table):
    """What pulls the sheet (the [load] table)."""

    TABLE = "load"

    loads: list = setting(None, "regions with a force per node or a total_force shared along the edge [N], or a "
                          "prescribed displacement [m]", _load_regions, default_factory=list)
    rate: float = setting(DEFAULT_LOAD_RATE, "elastic mode: growth of the load factor per simulated second",
                          number(positive=True), "1/s")


def select_region(region: dict, position: np.ndarray, boundary: np.ndarray, where: str) -> np.ndarray:
    """Node indices selected by a region table: edge = 'bottom'|'top'|'left'|'right'|'boundary',
    box = [x0, y0, x1, y1], circle = [cx, cy, r], nodes = [i, ...]; several keys intersect."""
    if not isinstance(region, dict):
        raise InputError(f"{where} must be a table like {{ edge = \"bottom\" }}, got {region!r}")
    unknown = set(region) - REGION_KEYS
    if unknown:
        key = sorted(unknown)[0]
        raise InputError(f"{where}: unknown key {key!r}{suggest(key, REGION_KEYS)}")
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
        box = floats(region["box"], 4, f"{where}.box")
        mask &= ((position[:, 0] >= box[0] - tol) & (position[:, 0] <= box[2] + tol)
                 & (position[:, 1] >= box[1] - tol) & (position[:, 1] <= box[3] + tol))
    if "circle" in region:
        cx, cy, r = floats(region["circle"], 3, f"{where}.circle")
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


def floats(value, count: int, where: str) -> np.ndarray:
    """``value`` as ``count`` finite float64 numbers (no booleans), else InputError naming ``where``."""
    try:
        out = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError, OverflowError):
        raise InputError(f"{where} must be {count} numbers, got {value!r}") from None
    booleans = any(isinstance(v, bool) for v in np.asarray(value, dtype=object).reshape(-1))
    if out.size != count or not np.isfinite(out).all() or booleans:
        raise InputError(f"{where} must be {count} finite numbers, got {value!r}")
    return out


def build_control(boundary: BoundaryConfig, loads: LoadConfig, m: Mesh) -> Control:
    """Fixed nodes and loads of the mesh ``m`` from the [boundary] and [load] tables."""
    pos, edge_nodes = m.node_position, m.boundary_nodes()
    n = m.node_count
    fixed = np.zeros(n, bool)
    fixed_disp = np.zeros((n, 2))
    load = np.zeros((n, 2))
    selected = []  # (Region, its nodes) of every region, for the curves (docs/method.md section 23)
    for k, region in enumerate(boundary.fixed):
        nodes = select_region(region, pos, edge_nodes, f"boundary.fixed[{k}]")
        fixed[nodes] = True
        selected.append((Region(f"boundary.fixed[{k}]", "fixed"), nodes))
    for k, region in enumerate(loads.loads):
        where = f"load.loads[{k}]"
        nodes = select_region(region, pos, edge_nodes, where)
        given = [key for key in LOAD_KEYS if key in region]
        if len(given) != 1:
            raise InputError(f"{where} needs exactly one of force, total_force, displacement; got {given or 'none'}")
        vec = floats(region[given[0]], 2, f"{where}.{given[0]}")
        if given[0] == "displacement":
            fixed[nodes] = True
            fixed_disp[nodes] = vec
        elif given[0] == "total_force":
            load[nodes] += vec * _traction_weights(m, nodes)[:, None]
        else:
            load[nodes] += vec
        total = vec * len(nodes) if given[0] == "force" else vec  # a force per node: the region's sum
        selected.append((Region(where, "displacement" if given[0] == "displacement" else "force",
                                tuple(total.tolist())), nodes))
    if fixed.sum() < 2:
        raise InputError(f"boundary.fixed selects {int(fixed.sum())} node(s); at least two are needed to hold "
                         "the sheet (one fixed node lets it rotate)")
    return Control(node_fixed=fixed, node_load=load, node_fixed_displacement=fixed_disp, load_rate=loads.rate,
                   regions=Regions.of(selected, n))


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


