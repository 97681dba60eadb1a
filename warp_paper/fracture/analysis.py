"""The fracture analysis on a Warp device: stiffness values, element stress, its tensile /
compressive split, nodal forces and the separation tensor (docs/method.md sections 2-6).

:class:`FractureAnalysis` owns the device buffers and keeps them between calls (they are reused
while the sizes fit), so a step allocates nothing once warmed up. On the CPU NumPy inputs are
wrapped without copies.
"""

from __future__ import annotations

import threading
import weakref

import numpy as np
import warp as wp

from warp_paper.kernels.fracture import forces, separation, selection, split
from warp_paper.kernels.fem import stiffness, stress
from warp_paper.kernels.fem.material import make_material_params
from warp_paper.kernels.types import linalg, scalar_type

from ..fem.pattern import StiffnessPattern
from ..errors import InputError
from ..model import Material

__all__ = ["AnalysisResult", "FractureAnalysis", "default_device"]


@wp.kernel
def _scatter_rows(rows: wp.array(dtype=wp.int32), values: wp.array2d(dtype=wp.int32), out: wp.array2d(dtype=wp.int32)):
    i = wp.tid()
    for k in range(3):
        out[rows[i], k] = values[i, k]


def default_device() -> str:
    """'cuda' when Warp sees a GPU, else 'cpu'."""
    wp.init()
    return "cuda" if wp.is_cuda_available() else "cpu"


class AnalysisResult:
    """One analysis, in the analysis dtype, fetched from the device field by field on first access.

    tri_stress, tri_stress_tensile, tri_stress_compressive: (M, 2, 2) [Pa].
    node_force_tensile, node_force_compressive: (N, 2) [N], sums over each node's triangles.
    node_separation: (N, 2, 2) [N]; node_separation_value: (N,) its largest eigenvalue [N];
    node_separation_normal: (N, 2) the unit eigenvector (the crack normal).
    first_inverted: the lowest triangle whose signed area at position + displacement is not
    positive, -1 when none is (the nodes moved by the solved u in paper mode).

    A step needs only the separation values and normals on the host; the stresses and forces
    (about 140 MB at 1e6 triangles) are copied only when read. The arrays read are host copies the
    caller may keep. The device buffers belong to the :class:`FractureAnalysis`, which fetches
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


for _name in AnalysisResult.FIELDS:
    setattr(AnalysisResult, _name, property(lambda self, _n=_name: self._get(_n), doc=f"(see the class) {_name}"))
del _name


def _describe(dtype) -> str:
    """'float64 (2,)' for a Warp vector type, 'float64 (2, 2)' for a matrix, 'float64' for a scalar."""
    scalar = getattr(dtype, "_wp_scalar_type_", None)
    if scalar is None:
        return dtype.__name__
    return f"{scalar.__name__} {tuple(getattr(dtype, '_shape_', ()))}"


class FractureAnalysis:
    """Launches the analysis kernels on ``device`` in precision ``dtype`` ('float32'/'float64')."""

    def __init__(self, device: str | None = None, dtype: str = "float64"):
        wp.init()
        self.device = device or default_device()
        if self.device.startswith("cuda") and not wp.is_cuda_available():
            raise InputError(f"run.device = {self.device!r}, but Warp sees no CUDA device here; use 'cpu'")
        self.dtype = np.dtype(dtype)
        self.scalar = scalar_type(self.dtype)
        la = linalg(self.scalar)
        self.vec2, self.mat22 = la.vec2, la.mat22
        self._buffers: dict = {}
        self._pending = None  # weakref to the last AnalysisResult, whose fields live in our buffers

    # -- buffers ---------------------------------------------------------------------------
    def _buffer(self, name: str, count: int, dtype) -> wp.array:
        """A device array of exactly ``count`` items, reused while the count is unchanged."""
        held = self._buffers.get(name)
        if held is None or held.shape[0] != count:
            held = wp.zeros(count, dtype=dtype, device=self.device)
            self._buffers[name] = held
        return held

    def _upload(self, name: str, array: np.ndarray, dtype, host_dtype=None) -> wp.array:
        """``array`` (as ``host_dtype``, default the analysis dtype) on the device: wrapped without
        a copy on the CPU, copied into a buffer on a GPU."""
        if isinstance(array, wp.array):  # already on the device (a solver's vectors): used in place
            if array.ndim != 1 or array.dtype != dtype or str(array.device) != str(wp.get_device(self.device)):
                raise ValueError(f"{name}: a {array.ndim}-d device array of {_describe(array.dtype)} on "
                                 f"{array.device}, expected a 1-d one of {_describe(dtype)} on {self.device}")
            return array
        array = np.ascontiguousarray(array, dtype=self.dtype if host_dtype is None else host_dtype)
        if self.device == "cpu":
            return wp.array(array, dtype=dtype, device="cpu", copy=False)  # the array keeps ``array`` alive
        buf = self._buffer(name, array.shape[0], dtype)
        wp.copy(buf, wp.array(array, dtype=dtype, device="cpu", copy=False))
        return buf

    def _host(self, array: wp.array) -> np.ndarray:
        """A host copy the caller may keep: ``numpy()`` already copies from a GPU, while on the CPU
        it is a view of a buffer the next call reuses."""
        host = array.numpy()
        return host.copy() if self.device == "cpu" else host

    def _cached(self, name: str, source: np.ndarray, dtype, host_dtype=np.int32) -> wp.array:
        """Device copy of ``source`` (a topology array, by default), refreshed only when the host
        array object changes."""
        held = self._buffers.get(name)
        if held is not None and held[0] is source and held[1] == source.shape:
            return held[2]
        arr = np.ascontiguousarray(source, dtype=host_dtype)
        dev = wp.array(arr, dtype=dtype, device=self.device, copy=self.device != "cpu")
        self._buffers[name] = (source, source.shape, dev)
        return dev

    def update_topology(self, tri_nodes: np.ndarray, changed: np.ndarray, node_count: int | None = None,
                        touched_nodes: np.ndarray | None = None) -> None:
        """Bring the device triangles up to date after a rebuild that changed (or appended) the
        triangles ``changed``: on a GPU only those rows are uploaded while the buffer's capacity
        lasts; on the CPU the host array is used in place. With ``node_count`` and
        ``touched_nodes`` (every node whose triangles changed) the node-to-corner table is updated
        in the same way; without them it is rebuilt when next needed."""
        self._buffers.pop("dof_free", None)
        corners = self._buffers.get("node_corners")
        if corners is not None and node_count is not None and touched_nodes is not None:
            corners[1].update(tri_nodes, node_count, changed, touched_nodes)
            self._buffers["node_corners"] = ((tri_nodes, (tri_nodes.shape, node_count)), corners[1])
        else:
            self._buffers.pop("node_corners", None)
        held = self._buffers.get("tri_nodes")
        if self.device == "cpu" or held is None:
            self._buffers.pop("tri_nodes", None)
            return
        capacity = self._buffers.get("tri_capacity")
        m = len(tri_nodes)
        if capacity is None or capacity.shape[0] < m:
            self._buffers.pop("tri_nodes", None)
            big = wp.zeros((max(m * 3 // 2, 16), 3), dtype=wp.int32, device=self.device)
            big[:m].assign(wp.array(np.ascontiguousarray(tri_nodes, dtype=np.int32), dtype=wp.int32, device="cpu"))
            self._buffers["tri_capacity"] = big
        elif len(changed):
            rows = np.asarray(changed, dtype=np.int32)
            wp.launch(_scatter_rows, dim=len(rows), device=self.device,
                      inputs=[wp.array(rows, dtype=wp.int32, device=self.device),
                              wp.array(np.ascontiguousarray(tri_nodes[rows], dtype=np.int32), dtype=wp.int32,
                                       device=self.device), self._buffers["tri_capacity"]])
        view = self._buffers["tri_capacity"][:m]
        self._buffers["tri_nodes"] = (tri_nodes, tri_nodes.shape, view, None)

    def _tri_nodes(self, tri_nodes: np.ndarray) -> wp.array:
        return self._cached("tri_nodes", tri_nodes, wp.int32)

    def params(self, material: Material, element: str):
        key = ("params", material, element)
        if key not in self._buffers:
            self._buffers[key] = make_material_params(self.scalar, material.E, material.A, material.t, material.nu,
                                                      element)
        return self._buffers[key]

    # -- kernels ---------------------------------------------------------------------------
    def stiffness_values(self, node_position: np.ndarray, tri_nodes: np.ndarray, material: Material,
                         element: str, pattern: StiffnessPattern) -> np.ndarray:
        """The reduced COO values of K at ``node_position``, float64 (nnz,) [N/m]."""
        x = self._upload("x", node_position, self.vec2)
        tri = self._tri_nodes(tri_nodes)
        dof_free = self._cached("dof_free", pattern.dof_free, wp.int32)
        values = self._buffer("k_values", pattern.nnz, self.scalar)
        stiffness.eval_tri_stiffness(x, tri, self.params(material, element), dof_free, values)
        return values.numpy().astype(np.float64)  # a copy: the device buffer is reused next call

    def apply_stiffness(self, node_position: np.ndarray, tri_nodes: np.ndarray, material: Material, element: str,
                        node_vector: np.ndarray) -> np.ndarray:
        """K u for the full (N, 2) vector ``node_vector`` (reactions, prescribed displacements)."""
        x = self._upload("x", node_position, self.vec2)
        tri = self._tri_nodes(tri_nodes)
        u = self._upload("u_apply", node_vector, self.vec2)
        out = self._buffer("k_times_u", len(node_position), self.vec2)
        out.zero_()
        stiffness.apply_stiffness(x, tri, self.params(material, element), u, out)
        return out.numpy().astype(np.float64)  # a copy (astype copies): the buffer is reused

    def corner_table(self, tri_nodes: np.ndarray, node_count: int):
        """The host :class:`~warp_paper.mesh.corners.NodeCorners` of the mesh (built if needed)."""
        self._node_corners(tri_nodes, node_count)
        return self._buffers["node_corners"][1]

    def _node_corners(self, tri_nodes: np.ndarray, node_count: int):
        """Device (count (N,), table (N, W)) of each node's triangle corners (ids 3 t + k,
        ascending): built once, then kept up to date by :meth:`update_topology`."""
        held = self._buffers.get("node_corners")
        if held is None or held[0][0] is not tri_nodes or held[0][1] != (tri_nodes.shape, node_count):
            from ..mesh.corners import NodeCorners

            table = NodeCorners(self.device)
            table.build(tri_nodes, node_count)
            held = self._buffers["node_corners"] = ((tri_nodes, (tri_nodes.shape, node_count)), table)
        return held[1].arrays()

    def evaluate(self, node_position: np.ndarray, tri_nodes: np.ndarray, node_displacement: np.ndarray,
                 material: Material, element: str, deterministic: bool = False) -> AnalysisResult:
        """Stress, split, nodal forces and separation tensor for one solved configuration.

        deterministic: sum each node's forces in a fixed order (bitwise reproducible on a GPU)
        instead of with atomics. node_position and node_displacement: (N, 2) host arrays, or
        (N,) vec2 arrays of this analysis' dtype already on its device (read in place)."""
        n, m = node_position.shape[0], len(tri_nodes)
        if node_displacement.shape[0] != n:
            raise ValueError(f"evaluate: {n} node positions but {node_displacement.shape[0]} displacements")
        previous = self._pending() if self._pending is not None else None
        if previous is not None:  # still referenced: fetch it before its buffers are overwritten
            previous.materialize()
        x = self._upload("x", node_position, self.vec2)
        u = self._upload("u", node_displacement, self.vec2)
        tri = self._tri_nodes(tri_nodes)
        params = self.params(material, element)
        s = self._buffer("tri_stress", m, self.mat22)
        sp = self._buffer("tri_stress_tensile", m, self.mat22)
        sm = self._buffer("tri_stress_compressive", m, self.mat22)
        stress.eval_tri_stress(x, tri, u, params, s)
        split.split_tri_stress(s, sp, sm)
        fp = self._buffer("node_force_tensile", n, self.vec2)
        fm = self._buffer("node_force_compressive", n, self.vec2)
        op = self._buffer("node_tensile_outer", n, self.mat22)
        om = self._buffer("node_compressive_outer", n, self.mat22)
        if deterministic:
            offset, corner = self._node_corners(tri_nodes, n)
            forces.gather_node_forces(x, tri, params, sp, sm, offset, corner, fp, fm, op, om)
        else:
            for buf in (fp, fm, op, om):
                buf.zero_()
            forces.accumulate_node_forces(x, tri, params, sp, sm, fp, fm, op, om)
        zeta = self._buffer("node_separation", n, self.mat22)
        value = self._buffer("node_separation_value", n, self.scalar)
        normal = self._buffer("node_separation_normal", n, self.vec2)
        separation.eval_node_separation(fp, fm, op, om, zeta, value, normal)
        first = self._buffer("first_inverted", 1, wp.int32)
        first.fill_(m)
        stress.first_inverted_triangle(x, tri, u, first)
        inverted = int(first.numpy()[0])
        arrays = dict(zip(AnalysisResult.FIELDS, (s, sp, sm, fp, fm, zeta, value, normal)))
        result = AnalysisResult(arrays, inverted if inverted < m else -1, copy=self.device == "cpu")
        self._pending = weakref.ref(result)
        return result

    def score(self, node_separation_value, node_toughness: np.ndarray, node_eligible: np.ndarray) -> np.ndarray:
        """v / tau per node where eligible, else 0 (the fracture criterion's score), (N,).

        node_separation_value: (N,) host array, or a device array of this analysis (an
        :meth:`AnalysisResult.device_array`, used in place). node_toughness is uploaded only
        when its array object changes."""
        value = self._upload("score_value", node_separation_value, self.scalar)
        n = value.shape[0]
        if len(node_toughness) != n or len(node_eligible) != n:
            raise ValueError(f"score: {n} values, {len(node_toughness)} toughnesses, {len(node_eligible)} flags")
        tau = self._cached("score_tau", node_toughness, self.scalar, self.dtype)
        eligible = self._upload("score_eligible", node_eligible, wp.int32, np.int32)
        out = self._buffer("node_score", n, self.scalar)
        selection.score_fracture_nodes(value, tau, eligible, out)
        return self._host(out)
