"""Per-step state files (.npz of plain arrays, no pickle), written atomically.

State file schema (``OUT/states/step_00000.npz``), one per analysed step:

| array | shape, dtype | meaning |
| --- | --- | --- |
| node_position | (N, 2) f8 | configuration K was assembled on [m] |
| node_rest_position | (N, 2) f8 | material coordinates [m] |
| tri_nodes | (M, 3) i4 | counter-clockwise triangles |
| node_fixed | (N,) bool | fixed nodes |
| node_load | (N, 2) f8 | load applied in this step [N] |
| node_displacement | (N, 2) f8 | solved displacement [m] |
| tri_stress, tri_stress_tensile, tri_stress_compressive | (M, 2, 2) | stress and its split [Pa] |
| node_force_tensile, node_force_compressive | (N, 2) | nodal f+ and f- [N] |
| node_separation | (N, 2, 2) | separation tensor [N] |
| fracture_node | (k,) i8 | nodes fractured in this step |
| fracture_normal | (k, 2) f8 | their crack normals |
| crack_edge_nodes, crack_edge_partner, crack_edge_crack, crack_edge_arc | | crack edges of the model analysed |
| params | () str | JSON: E, A, t, nu, tau, model, mode, step, time, load_factor |
| provenance | () str | JSON: versions, git commit, device and solver (warp_paper/app/provenance.py) |
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..files import read_npz, write_npz
from ..model import CrackEdges, Model
from ..simulation import StepRecord

__all__ = ["STATE_ARRAYS", "write_state", "read_state", "crack_edge_arrays", "crack_edges_from_arrays"]

STATE_ARRAYS = (
    "node_position", "node_rest_position", "tri_nodes", "node_fixed", "node_load", "node_displacement",
    "tri_stress", "tri_stress_tensile", "tri_stress_compressive", "node_force_tensile",
    "node_force_compressive", "node_separation", "fracture_node", "fracture_normal", "params", "provenance",
)


def crack_edge_arrays(crack: CrackEdges) -> dict:
    """The ``crack_edge_*`` arrays of a file (state or checkpoint) holding ``crack``."""
    return {"crack_edge_nodes": crack.nodes, "crack_edge_partner": crack.partner, "crack_edge_crack": crack.crack,
            "crack_edge_arc": crack.arc}


def crack_edges_from_arrays(arrays: dict) -> CrackEdges:
    """The :class:`CrackEdges` of a file's ``crack_edge_*`` arrays (see :func:`crack_edge_arrays`)."""
    return CrackEdges(arrays["crack_edge_nodes"], arrays["crack_edge_partner"], arrays["crack_edge_crack"],
                      arrays["crack_edge_arc"])


def state_arrays(record: StepRecord, model: Model, params: dict, provenance: dict) -> dict:
    """The arrays of one state file (see the module docstring); ``provenance`` as
    :func:`~warp_paper.app.provenance.provenance` gives it for the run."""
    s = record.state
    f8 = lambda a: np.asarray(a, dtype=np.float64)  # noqa: E731  (float32 runs too: the schema is f8)
    return {
        "node_position": s.node_position, "node_rest_position": model.node_rest_position,
        "tri_nodes": model.tri_nodes.astype(np.int32), "node_fixed": record.node_fixed,
        "node_load": record.node_load, "node_displacement": s.node_displacement,
        "tri_stress": f8(s.tri_stress), "tri_stress_tensile": f8(s.tri_stress_tensile),
        "tri_stress_compressive": f8(s.tri_stress_compressive), "node_force_tensile": f8(s.node_force_tensile),
        "node_force_compressive": f8(s.node_force_compressive), "node_separation": f8(s.node_separation),
        "fracture_node": np.array([e.node for e in record.events], dtype=np.int64),
        "fracture_normal": np.array([e.normal for e in record.events], dtype=np.float64).reshape(-1, 2),
        **crack_edge_arrays(model.crack_edges),
        "params": np.array(json.dumps(dict(params, step=record.step, time=record.time,
                                           load_factor=record.load_factor))),
        "provenance": np.array(json.dumps(provenance)),
    }


def write_state(path: Path, record: StepRecord, model: Model, params: dict, provenance: dict) -> None:
    """Write one step's state file atomically. ``model`` is the model that step analysed."""
    write_npz(path, state_arrays(record, model, params, provenance))


def read_state(path: Path) -> dict:
    """A state file as a dict of arrays (``params`` and ``provenance`` decoded from JSON; a file
    written before provenance was recorded has none); never unpickles."""
    out = read_npz(path)
    for key in ("params", "provenance"):
        if key in out:
            out[key] = json.loads(str(out[key]))
    return out

