"""Mesh exports through meshio: OBJ, PLY and VTU per saved step, and a ParaView series (.pvd).

VTU files carry the data: per node the displacement, the largest separation eigenvalue and the
fixed flag; per triangle the stress (xx, yy, xy) and its largest principal value; the crack edges
as a second block of line cells with their crack id.
"""

from __future__ import annotations

from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from ..files import atomic_write_text
from ..model import Model
from ..simulation import StepRecord

__all__ = ["write_step", "write_series"]


def _points(position: np.ndarray) -> np.ndarray:
    return np.column_stack([position, np.zeros(len(position))])


def write_step(out_dir: Path, rec: StepRecord, model: Model, formats) -> list[Path]:
    """Write the analysed mesh of ``rec`` in each format; returns the written paths."""
    import meshio

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    s = rec.state
    points = _points(s.node_position + s.node_displacement)
    tri = model.tri_nodes.astype(np.int64)
    written = []
    for fmt in formats:
        path = out_dir / f"step_{rec.step:05d}.{fmt}"
        if fmt == "vtu":
            mesh = _vtu_mesh(points, tri, rec, model)
        else:  # PLY indices are 32-bit: given 64-bit ones, meshio casts them and warns on every file
            mesh = meshio.Mesh(points, [("triangle", tri.astype(np.int32) if fmt == "ply" else tri)])
        tmp = path.with_name(f".{path.name}.tmp{path.suffix}")
        meshio.write(tmp, mesh, file_format={"obj": "obj", "ply": "ply", "vtu": "vtu"}[fmt])
        tmp.replace(path)
        written.append(path)
    return written


def _vtu_mesh(points, tri, rec: StepRecord, model: Model):
    import meshio

    s = rec.state
    sep_value = np.linalg.eigvalsh(s.node_separation)[:, 1]
    stress = s.tri_stress
    principal = np.linalg.eigvalsh(stress)[:, 1]
    crack = model.crack_edges
    cells = [("triangle", tri)]
    cell_data = {"stress": [np.column_stack([stress[:, 0, 0], stress[:, 1, 1], stress[:, 0, 1]])],
                 "principal_stress": [principal], "crack_id": [np.full(len(tri), -1)]}
    if crack.count:
        cells.append(("line", crack.nodes.astype(np.int64)))
        cell_data["stress"].append(np.zeros((crack.count, 3)))
        cell_data["principal_stress"].append(np.zeros(crack.count))
        cell_data["crack_id"].append(crack.crack.astype(np.int64))
    point_data = {"displacement": _points(s.node_displacement), "separation": sep_value,
                  "fixed": rec.node_fixed.astype(np.int8)}
    return meshio.Mesh(points, cells, point_data=point_data, cell_data=cell_data)


def write_series(export_dir: Path) -> Path | None:
    """``run.pvd`` listing the VTU files of ``export_dir`` in step order (None without VTUs)."""
    export_dir = Path(export_dir)
    files = sorted(export_dir.glob("step_*.vtu"))
    if not files:
        return None
    entries = "\n".join(f'    <DataSet timestep="{int(f.stem.split("_")[1])}" file={quoteattr(f.name)}/>'
                        for f in files)
    text = ('<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n  <Collection>\n'
            f"{entries}\n  </Collection>\n</VTKFile>\n")
    path = export_dir / "run.pvd"
    atomic_write_text(path, text)
    return path
