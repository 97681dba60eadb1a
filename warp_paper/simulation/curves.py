"""Load-displacement curves: each step's reactions at the supported regions and the mean
displacement of each load region (docs/method.md section 23), which a run records in summary.json.

The regions are the control's (:class:`~warp_paper.model.Regions`: the configuration's
``boundary.fixed[k]`` and ``load.loads[k]``, remapped by every rebuild with the control). Per step,
with f_i = f+_i + f-_i the internal force at node i and F_i the step's applied load there, the
reaction of the supports at a fixed node is R_i = -f_i - F_i, and:

- reaction of a supported region (fixed, or a prescribed displacement): the sum of R_i over its
  nodes [N];
- displacement of a region: sum_i w_i (x_i + u_i - X_i), the weighted mean displacement of its
  nodes from rest after the step [m];
- load of a force region: its total force times the step's load factor [N];
- reaction_total: the sum of R_i over every fixed node, each once; load_total: the sum of the force
  regions' loads. They balance (reaction_total = -load_total) while every loaded node is in a held
  piece: the load on a detached piece is not solved for, and nothing balances it.

The cost is a gather of the supported regions' rows of f (a kernel on a GPU, an index into the host
buffer on the CPU) and segmented sums over the regions' nodes, which lie on the sheet's edges: no
pass over the sheet.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import warp as wp

from warp_paper.kernels.fracture.gather import gather_node_force

from ..fracture.analysis import AnalysisResult
from ..model import Regions

if TYPE_CHECKING:
    from .simulator import StepRecord

__all__ = ["node_force", "step_curves", "record_curves"]


def node_force(analysis: AnalysisResult, nodes: np.ndarray) -> np.ndarray:
    """(K, 2) float64 f+ + f- at ``nodes`` [N], summed in the analysis' precision: only those rows,
    from the device while the fields are there."""
    fp, fm = analysis.device_array("node_force_tensile"), analysis.device_array("node_force_compressive")
    if fp is None or fm is None:  # fetched to the host already
        return (analysis.node_force_tensile[nodes] + analysis.node_force_compressive[nodes]).astype(np.float64)
    if fp.device.is_cpu:
        return (fp.numpy()[nodes] + fm.numpy()[nodes]).astype(np.float64)
    index = wp.array(nodes.astype(np.int32), dtype=wp.int32, device=fp.device)
    out = wp.empty(len(nodes), dtype=fp.dtype, device=fp.device)
    gather_node_force(fp, fm, index, out)
    return out.numpy().astype(np.float64)


def step_curves(regions: Regions, analysis: AnalysisResult, node_position: np.ndarray,
                node_displacement: np.ndarray, node_rest_position: np.ndarray, node_load: np.ndarray,
                load_factor: float) -> dict:
    """One step's entry (the module docstring): ``reaction_total``, ``load_total`` and, per region
    name, its ``reaction`` (supported), ``load`` (force) and ``displacement`` (not a clamped one).

    node_position, node_displacement: the analysed configuration and the solved displacement
    (N, 2) [m]; node_rest_position (N, 2) [m]; node_load: the step's applied load (N, 2) [N]; all
    on the numbering ``regions`` refers to.
    """
    entries, entry_region, fixed_nodes = regions.support
    count = len(regions.regions)
    reaction_node = -node_force(analysis, fixed_nodes) - node_load[fixed_nodes]  # each fixed node once
    reaction = _segment_sums(entry_region, reaction_node[np.searchsorted(fixed_nodes, regions.node[entries])], count)
    n = regions.node
    moved = node_position[n] + node_displacement[n] - node_rest_position[n]
    displacement = _segment_sums(regions.entry_region, regions.weight[:, None] * moved, count)
    out = {}
    load_total = np.zeros(2)
    for k, region in enumerate(regions.regions):
        entry = {}
        if region.supported:
            entry["reaction"] = reaction[k].tolist()
        else:
            load = load_factor * np.asarray(region.vector, dtype=np.float64)
            load_total += load
            entry["load"] = load.tolist()
        if region.kind != "fixed":
            entry["displacement"] = displacement[k].tolist()
        out[region.name] = entry
    return {"reaction_total": reaction_node.sum(axis=0).tolist(), "load_total": load_total.tolist(), "regions": out}


def record_curves(record: StepRecord, node_rest_position: np.ndarray) -> dict:
    """:func:`step_curves` of a StepRecord, {} when its control has no regions.
    node_rest_position: the rest positions of the analysed nodes, or of a later numbering (a
    rebuild keeps every existing node's index and rest position)."""
    if record.regions is None:
        return {}
    s = record.state
    return step_curves(record.regions, s.analysis, s.node_position, s.node_displacement,
                       node_rest_position[:record.node_count], record.node_load, record.load_factor)


def _segment_sums(segment: np.ndarray, values: np.ndarray, count: int) -> np.ndarray:
    """(count, 2) sums of the (S, 2) ``values`` per segment id."""
    return np.stack([np.bincount(segment, values[:, c], minlength=count) for c in range(2)], axis=1)
