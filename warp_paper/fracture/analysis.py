"""The fracture analysis on a :class:`~warp_paper.fem.device_mesh.DeviceMesh`: element stress,
its tensile / compressive split, nodal forces, the separation tensor and the fracture scores
(docs/method.md sections 3-6).

:class:`FractureAnalysis` draws its device arrays from the mesh's buffers, which are reused while
the sizes fit, so a step allocates nothing once warmed up. On the CPU NumPy inputs are wrapped
without copies. An evaluation is two launches of the fused analysis (kernels/fracture/fused.py):
one per triangle (stress, split, inversion check and, with atomics, the corner forces), one per
node (the separation tensor, after the fixed-order force sums when deterministic).
"""

from __future__ import annotations

import threading
import weakref

import numpy as np
import warp as wp

from warp_paper.kernels import parallel
from warp_paper.kernels.fracture import fused, selection, separation

from ..fem.device_mesh import DeviceMesh
from ..model import Material

__all__ = ["AnalysisResult", "FractureAnalysis"]


class AnalysisResult:
    """One analysis, in the analysis dtype, fetched from the device field by field on first access.

    tri_stress, tri_stress_tensile, tri_stress_compressive: (M, 2, 2) [Pa].
    node_force_tensile, node_force_compressive: (N, 2) [N], sums over each node's triangles.
    node_separation: (N, 2, 2) [N]; node_separation_value: (N,) its largest eigenvalue [N];
    node_separation_normal: (N, 2) the unit eigenvector (the crack normal).
    first_inverted: the lowest triangle whose signed area at position + displacement is not
    positive, -1 when none is (the nodes moved by the solved u in paper mode).

    A step needs only the separation values and normals on the host; the stresses and forces
    (most of an analysis' bytes) are copied only when read. The arrays read are host copies the
    caller may keep. The device buffers belong to the mesh the analysis runs on; the
    :class:`FractureAnalysis` fetches
    every field not read yet (:meth:`materialize`) before its next evaluation overwrites them, if
    this result is still referenced then; a result dropped before that costs no copy at all.
    """

    FIELDS = ("tri_stress", "tri_stress_tensile", "tri_stress_compressive", "node_force_tensile",
              "node_force_compressive", "node_separation", "node_separation_value", "node_separation_normal")

    def __init__(self, arrays: dict, first_inverted: int = -1, copy: bool = True):
        missing = set(self.FIELDS) - set(arrays)
        if missing:
            raise ValueError(f"AnalysisResult needs {', '.join(sorted(missing))}")
        self.first_inverted = int(first_inverted)
        self._device = dict(arrays)  # name -> wp.array not fetched yet (or a host array)
        self._host: dict = {}
        self._copy = copy  # the CPU device's numpy() is a view of a reused buffer: copy it
        self._lock = threading.Lock()  # the viewer reads records on its simulation thread

    def _get(self, name: str) -> np.ndarray:
        with self._lock:
            held = self._host.get(name)
            if held is None:
                array = self._device.pop(name)
                held = array.numpy() if isinstance(array, wp.array) else np.asarray(array)
                if self._copy and isinstance(array, wp.array):
                    held = held.copy()
                self._host[name] = held
            return held

    def at(self, name: str, index: int):
        """Row ``index`` of field ``name`` (a scalar or a small array): read alone from the device
        while the field has not been fetched, so picking a few nodes copies a few values."""
        with self._lock:
            held = self._host.get(name)
            array = self._device.get(name) if held is None else None
        if held is not None or not isinstance(array, wp.array):
            return self._get(name)[index]
        if not 0 <= index < array.shape[0]:
            raise IndexError(f"{name}: row {index} of {array.shape[0]}")
        return array[index:index + 1].numpy()[0]

    def device_array(self, name: str):
        """The device array of ``name`` while it has not been fetched, else None."""
        array = self._device.get(name)
        return array if isinstance(array, wp.array) else None

    def materialize(self) -> "AnalysisResult":
        """Fetch every field not read yet, so the result no longer depends on device buffers."""
        for name in self.FIELDS:
            self._get(name)
        return self

    @property
    def on_device(self) -> tuple:
        """The fields not fetched yet."""
        return tuple(n for n in self.FIELDS if n in self._device)

    @property
    def tri_stress(self) -> np.ndarray:
        return self._get("tri_stress")

    @property
    def tri_stress_tensile(self) -> np.ndarray:
        return self._get("tri_stress_tensile")

    @property
    def tri_stress_compressive(self) -> np.ndarray:
        return self._get("tri_stress_compressive")

    @property
    def node_force_tensile(self) -> np.ndarray:
        return self._get("node_force_tensile")

    @property
    def node_force_compressive(self) -> np.ndarray:
        return self._get("node_force_compressive")

    @property
    def node_separation(self) -> np.ndarray:
        return self._get("node_separation")

    @property
    def node_separation_value(self) -> np.ndarray:
        return self._get("node_separation_value")

    @property
    def node_separation_normal(self) -> np.ndarray:
        return self._get("node_separation_normal")


class FractureAnalysis:
    """Launches the analysis kernels on ``mesh``, the device copy of the model (its device and
    precision)."""

    def __init__(self, mesh: DeviceMesh):
        self.mesh = mesh
        self._pending = None  # weakref to the last AnalysisResult, whose fields live in the mesh's buffers

    def evaluate(self, node_position: np.ndarray, tri_nodes: np.ndarray, node_displacement: np.ndarray,
                 material: Material, element: str, deterministic: bool = False) -> AnalysisResult:
        """Stress, split, nodal forces and separation tensor for one solved configuration.

        deterministic: sum each node's forces in a fixed order (bitwise reproducible on a GPU)
        instead of with atomics. node_position and node_displacement: (N, 2) host arrays, or
        (N,) vec2 arrays of this analysis' dtype already on its device (read in place)."""
        n, m = node_position.shape[0], len(tri_nodes)
        if node_displacement.shape[0] != n:
            raise ValueError(f"evaluate: {n} node positions but {node_displacement.shape[0]} displacements")
        mesh, buffers = self.mesh, self.mesh.buffers
        previous = self._pending() if self._pending is not None else None
        if previous is not None:  # still referenced: fetch it before its buffers are overwritten
            previous.materialize()
        x = mesh.positions(node_position)
        u = buffers.upload("u", node_displacement, mesh.vec2)
        tri = mesh.triangles(tri_nodes)
        params = mesh.params(material, element)
        s = buffers.room("tri_stress", m, mesh.mat22)
        sp = buffers.room("tri_stress_tensile", m, mesh.mat22)
        sm = buffers.room("tri_stress_compressive", m, mesh.mat22)
        fp = buffers.room("node_force_tensile", n, mesh.vec2)
        fm = buffers.room("node_force_compressive", n, mesh.vec2)
        zeta = buffers.room("node_separation", n, mesh.mat22)
        value = buffers.room("node_separation_value", n, mesh.scalar)
        normal = buffers.room("node_separation_normal", n, mesh.vec2)
        first = buffers.get("first_inverted", 1, wp.int32)
        first.fill_(m)
        extra = len(parallel.ranges(mesh.device, m)) - 1  # the CPU's ranges past the first, each with its own sums
        scratch = (buffers.room("first_inverted_parts", extra, wp.int32),) if extra else None
        if deterministic:
            fused.eval_tri_analysis(x, tri, u, params, s, sp, sm, first, scratch=scratch)
            offset, corner = mesh.corners(tri_nodes, n).arrays()
            fused.gather_node_separation(x, tri, params, sp, sm, offset, corner, fp, fm, zeta, value, normal)
        else:
            sums = (fp, fm, buffers.room("node_tensile_outer", n, mesh.mat22),
                    buffers.room("node_compressive_outer", n, mesh.mat22))
            for buf in sums:
                buf.zero_()
            if extra:
                scratch += tuple(buffers.room(f"{name}_parts", extra * n, a.dtype) for name, a in
                                 zip(("node_force_tensile", "node_force_compressive", "node_tensile_outer",
                                      "node_compressive_outer"), sums))
            fused.eval_tri_analysis(x, tri, u, params, s, sp, sm, first, node_sums=sums, scratch=scratch)
            separation.eval_node_separation(*sums, zeta, value, normal)
        inverted = int(first.numpy()[0])
        arrays = dict(zip(AnalysisResult.FIELDS, (s, sp, sm, fp, fm, zeta, value, normal)))
        result = AnalysisResult(arrays, inverted if inverted < m else -1, copy=mesh.device.is_cpu)
        self._pending = weakref.ref(result)
        return result

    def score(self, node_separation_value, node_toughness: np.ndarray, node_eligible: np.ndarray) -> np.ndarray:
        """v / tau per node where eligible, else 0 (the fracture criterion's score), (N,).

        node_separation_value: (N,) host array, or a device array of this analysis (an
        :meth:`AnalysisResult.device_array`, used in place). node_toughness is uploaded only
        when its array object changes."""
        mesh, buffers = self.mesh, self.mesh.buffers
        value = buffers.upload("score_value", node_separation_value, mesh.scalar)
        n = value.shape[0]
        if len(node_toughness) != n or len(node_eligible) != n:
            raise ValueError(f"score: {n} values, {len(node_toughness)} toughnesses, {len(node_eligible)} flags")
        tau = buffers.mirror("score_tau", node_toughness, mesh.scalar, mesh.dtype)
        eligible = buffers.upload("score_eligible", node_eligible, wp.int32, np.int32)
        out = buffers.room("node_score", n, mesh.scalar)
        selection.score_fracture_nodes(value, tau, eligible, out)
        return buffers.host(out)
