"""The [mesh] table: which sheet to mesh (docs/method.md section 2), and the mesh it makes.

:class:`MeshConfig` checks every value when it is built; :meth:`MeshConfig.build` then estimates
the mesh's size and refuses one above run.max_nodes before any of it is made, and runs the
generator (warp_paper.mesh.generators), whose geometric checks of outlines, holes and slits name
the key at fault.
"""

from __future__ import annotations

import contextlib
import io
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from ..errors import InputError, MeshError
from ..mesh import Mesh
from ..mesh.generators import (
    as_polygon,
    as_slit,
    check_span,
    equilateral_mesh,
    equilateral_node_count,
    grid_mesh,
    grid_node_count,
    polygon_area,
    polygon_mesh,
    polygon_node_count,
)
from ..settings import Table, is_finite, number, one_of, optional, setting
from .regions import floats

__all__ = ["MeshConfig", "MESH_KEYS", "BYTES_PER_NODE"]

MESH_KEYS = {
    "grid": {"width", "height", "grid", "nx", "ny"},
    "alternating": {"width", "height", "grid", "nx", "ny"},
    "equilateral": {"width", "height", "edge_length", "slits"},
    "polygon": {"outline", "edge_length", "holes", "slits"},
    "file": {"file"},
}
"""The [mesh] keys each mesh kind takes (besides ``kind``); any other key given is an error."""

BYTES_PER_NODE = 8000
"""Memory a node takes in a run on the CPU with CHOLMOD, for the estimate in a refusal: the peak
resident memory of the largest grid in bench/results/step_cpu.json over its node count."""


def _a_list(where, value):
    if not isinstance(value, list):
        raise InputError(f"{where} must be a list, got {value!r}")
    return value


@dataclass(frozen=True)
class MeshConfig(Table):
    """The sheet's mesh (the [mesh] table); each kind takes its own keys (MESH_KEYS)."""

    TABLE = "mesh"

    kind: str = setting("grid", "grid (the paper's one-diagonal grid), alternating (alternating diagonals), "
                        "equilateral (a triangular lattice), polygon (a quality mesh of an outline, by Triangle) "
                        "or file (read by meshio)", one_of(*MESH_KEYS))
    width: float = setting(0.2, "width of a rectangular sheet", number(positive=True), "m")
    height: float = setting(0.2, "height of a rectangular sheet", number(positive=True), "m")
    grid: int = setting(24, "nodes per side of a grid (--grid)", number(integer=True))
    nx: Optional[int] = setting(None, "nodes along x of a grid (unset: grid)", number(integer=True))
    ny: Optional[int] = setting(None, "nodes along y of a grid (unset: grid)", number(integer=True))
    edge_length: Optional[float] = setting(None, "target edge length of an equilateral or polygon mesh",
                                           number(positive=True), "m")
    outline: Optional[list] = setting(None, "the polygon's vertices, [[x, y], ...]", optional(_a_list), "m")
    holes: list = setting(None, "holes in a polygon: polygons [[x, y], ...] or circles [cx, cy, r]", _a_list, "m",
                          default_factory=list)
    slits: list = setting(None, "pre-cut slits [[x0, y0], [x1, y1]] (on an equilateral mesh along a lattice "
                          "line)", _a_list, "m", default_factory=list)
    file: Optional[str] = setting(None, "a mesh file meshio reads (its triangles)")

    @classmethod
    def from_table(cls, body: dict) -> "MeshConfig":
        """The [mesh] table of a file: its keys, its values, then the keys its kind takes."""
        config = super().from_table(body)
        _check_kind_keys(body, config.kind)
        return config

    def build(self, max_nodes: int) -> Mesh:
        """The sheet mesh; its size is estimated first and a mesh of more than ``max_nodes``
        nodes refused."""
        try:
            if self.kind == "file":
                return _mesh_from_file(self.file, max_nodes)
            if self.kind == "polygon":
                return self._polygon(max_nodes)
            check_span(self.width, self.height)
            if self.kind == "equilateral":
                h = self._edge_length()
                _check_size(equilateral_node_count(self.width, self.height, h), max_nodes,
                            f"mesh.edge_length = {h:g} on {self.width:g} x {self.height:g} m")
                return equilateral_mesh(self.width, self.height, h, slits=self.slits)
            return self._grid(max_nodes)
        except MeshError as exc:
            raise InputError(f"mesh.{exc}" if exc.field else f"mesh: {exc}") from None

    def _edge_length(self) -> float:
        if self.edge_length is None:
            raise InputError("mesh.edge_length is required")
        return self.edge_length

    def _grid(self, max_nodes: int) -> Mesh:
        nx = self.grid if self.nx is None else self.nx
        ny = self.grid if self.ny is None else self.ny
        if nx < 2 or ny < 2:
            raise InputError(f"mesh.grid (nx, ny) must be at least 2, got {nx} x {ny}")
        _check_size(grid_node_count(nx, ny), max_nodes, f"mesh.grid = {nx} x {ny}")
        return grid_mesh(self.width, self.height, nx, ny, "one" if self.kind == "grid" else "alternating")

    def _polygon(self, max_nodes: int) -> Mesh:
        """A polygon mesh: its outline parsed and its size estimated before the holes are traced."""
        h = self._edge_length()
        outline = as_polygon(() if self.outline is None else self.outline, "outline")
        slits = [as_slit(s, k) for k, s in enumerate(self.slits)]
        slit_length = sum(float(np.linalg.norm(s[1] - s[0])) for s in slits)
        _check_size(polygon_node_count(outline, h, slit_length), max_nodes,
                    f"mesh.edge_length = {h:g} on an outline of {abs(polygon_area(outline)):.3g} m^2")
        holes = [_hole_polygon(hole, h, k, outline) for k, hole in enumerate(self.holes)]
        return polygon_mesh(outline, h, holes=holes, slits=slits)


def _check_kind_keys(given, kind: str) -> None:
    """Reject each given [mesh] key that the kind does not take (MESH_KEYS), by name."""
    unused = sorted(set(given) - MESH_KEYS[kind] - {"kind"})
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
        nodes = is_finite(nodes) and float(nodes) or float("inf")
        raise InputError(f"{what} gives about {nodes:.3g} nodes, about {_bytes(nodes * BYTES_PER_NODE)} "
                         f"of memory to simulate; the limit is run.max_nodes = {max_nodes} "
                         "(raise it with --max-nodes N if this machine has the memory)")


def _bytes(count: float) -> str:
    for unit in ("B", "kB", "MB", "GB", "TB", "PB"):
        if count < 1000 or unit == "PB":
            return f"{count:.3g} {unit}"
        count /= 1000
    return f"{count:.3g} PB"  # pragma: no cover


def _hole_polygon(hole, h: float, k: int, outline: np.ndarray):
    """A hole is a polygon (a list of points) or a circle [cx, cy, r], traced at edge length h; a
    circle must fit in the outline's bounding box (so tracing it is bounded by the sheet's size)."""
    if isinstance(hole, (list, tuple)) and len(hole) == 3 and not any(isinstance(v, (list, tuple)) for v in hole):
        cx, cy, r = floats(hole, 3, f"mesh.holes[{k}]")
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


def _mesh_from_file(file, max_nodes: int) -> Mesh:
    path = Path(str(file or ""))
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


