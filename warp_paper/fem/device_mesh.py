"""The device copy of a model: what every kernel reads, kept on one Warp device between steps.

:class:`DeviceMesh` holds the triangles, the node-to-corner table (the lists the per-node gathers
walk), the DOF flags of the stiffness pattern, the element parameters and the step's positions,
in one precision. The fracture analysis and the solvers that run on the device (warp-amg) read it
through its public members; a rebuild brings it up to date through :meth:`update_topology`, which
uploads only the rows the rebuild changed.

On the CPU the device arrays wrap the host arrays without a copy; on a GPU they are copied into
buffers that are reused while their sizes fit, so a step allocates nothing once warmed up.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp

from warp_paper.kernels.mesh.scatter import scatter_tri_rows
from warp_paper.kernels.types import linalg, scalar_type

from ..mesh.corners import NodeCorners
from ..model import Material
from .elements import element_params
from .pattern import StiffnessPattern

__all__ = ["DeviceMesh", "DeviceBuffers", "HostMirror"]


def _describe(dtype) -> str:
    """'float64 (2,)' for a Warp vector type, 'float64 (2, 2)' for a matrix, 'float64' for a scalar."""
    scalar = getattr(dtype, "_wp_scalar_type_", None)
    if scalar is None:
        return dtype.__name__
    return f"{scalar.__name__} {tuple(getattr(dtype, '_shape_', ()))}"


@dataclass(eq=False)
class HostMirror:
    """A device copy of the host array ``source``, current while callers pass that same array
    object with the same shape (topology arrays are replaced, never changed, by a rebuild)."""

    source: np.ndarray
    shape: tuple
    array: wp.array

    def mirrors(self, source: np.ndarray) -> bool:
        return self.source is source and self.shape == source.shape


class DeviceBuffers:
    """Named device arrays of one device and precision, reused while their sizes fit.

    dtype: the host precision (float32 or float64) that :meth:`upload` converts to by default.
    """

    def __init__(self, device: wp.Device, dtype: np.dtype):
        self.device, self.dtype = device, dtype
        self._arrays: dict[str, wp.array] = {}
        self._mirrors: dict[str, HostMirror] = {}

    def get(self, name: str, count: int, dtype) -> wp.array:
        """A device array of exactly ``count`` items, reused while the count is unchanged."""
        held = self._arrays.get(name)
        if held is None or held.shape[0] != count:
            held = wp.zeros(count, dtype=dtype, device=self.device)
            self._arrays[name] = held
        return held

    def room(self, name: str, count: int, dtype) -> wp.array:
        """A device array of ``count`` items (contents undefined), a view of a buffer kept with a
        quarter to spare: the counts of a tearing run's steps grow by a few items, and a new
        buffer each time costs the fresh pages of its whole size."""
        held = self._arrays.get(name)
        if held is None or held.shape[0] < count or held.dtype != dtype:
            held = wp.empty(max(16, count * 5 // 4), dtype=dtype, device=self.device)
            self._arrays[name] = held
        return held[:count]

    def upload(self, name: str, array, dtype, host_dtype=None) -> wp.array:
        """``array`` (as ``host_dtype``, default the buffers' dtype) on the device: wrapped without
        a copy on the CPU, copied into a buffer on a GPU. A 1-d device array of ``dtype`` on this
        device (a solver's vectors) is used in place."""
        if isinstance(array, wp.array):
            if array.ndim != 1 or array.dtype != dtype or array.device != self.device:
                raise ValueError(f"{name}: a {array.ndim}-d device array of {_describe(array.dtype)} on "
                                 f"{array.device}, expected a 1-d one of {_describe(dtype)} on {self.device}")
            return array
        array = np.ascontiguousarray(array, dtype=self.dtype if host_dtype is None else host_dtype)
        if self.device.is_cpu:
            return wp.array(array, dtype=dtype, device=self.device, copy=False)  # the array keeps ``array`` alive
        buf = self.get(name, array.shape[0], dtype)
        wp.copy(buf, wp.array(array, dtype=dtype, device="cpu", copy=False))
        return buf

    def mirror(self, name: str, source: np.ndarray, dtype, host_dtype=np.int32) -> wp.array:
        """Device copy of ``source`` (a topology array, by default), refreshed only when the host
        array object changes."""
        held = self._mirrors.get(name)
        if held is not None and held.mirrors(source):
            return held.array
        arr = np.ascontiguousarray(source, dtype=host_dtype)
        dev = wp.array(arr, dtype=dtype, device=self.device, copy=not self.device.is_cpu)
        self._mirrors[name] = HostMirror(source, source.shape, dev)
        return dev

    def has_mirror(self, name: str) -> bool:
        return name in self._mirrors

    def keep(self, name: str, mirror: HostMirror) -> None:
        """Hold ``mirror`` as the device copy of ``name``."""
        self._mirrors[name] = mirror

    def forget(self, name: str) -> None:
        """Drop the device copy of ``name`` (it is made anew when next asked for)."""
        self._mirrors.pop(name, None)

    def host(self, array: wp.array) -> np.ndarray:
        """A host copy the caller may keep: ``numpy()`` already copies from a GPU, while on the CPU
        it is a view of a buffer the next call reuses."""
        host = array.numpy()
        return host.copy() if self.device.is_cpu else host


@dataclass(eq=False)
class _CornerMirror:
    """The node-to-corner table of the triangle array ``tri_nodes`` (with ``node_count`` nodes)."""

    tri_nodes: np.ndarray
    key: tuple
    table: NodeCorners

    def describes(self, tri_nodes: np.ndarray, node_count: int) -> bool:
        return self.tri_nodes is tri_nodes and self.key == (tri_nodes.shape, node_count)


class DeviceMesh:
    """The device copy of a model on ``device`` in precision ``dtype`` ('float32' / 'float64').

    device: the ``wp.Device``. dtype, scalar, vec2, mat22: the precision and its Warp types.
    buffers: the named scratch arrays of the kernels that read this mesh (:class:`DeviceBuffers`).
    """

    def __init__(self, device: wp.Device, dtype="float64"):
        self.device = device
        self.dtype = np.dtype(dtype)
        self.scalar = scalar_type(self.dtype)
        la = linalg(self.scalar)
        self.vec2, self.mat22 = la.vec2, la.mat22
        self.buffers = DeviceBuffers(device, self.dtype)
        self._tri_capacity: wp.array | None = None  # (capacity, 3) device triangles on a GPU
        self._corners: _CornerMirror | None = None
        self._params: dict[tuple, object] = {}

    def positions(self, node_position) -> wp.array:
        """(N,) vec2 device positions of the (N, 2) host ``node_position`` (or a device array of
        them, used in place)."""
        return self.buffers.upload("x", node_position, self.vec2)

    def triangles(self, tri_nodes: np.ndarray) -> wp.array:
        """(M, 3) int32 device triangles of the host ``tri_nodes``."""
        return self.buffers.mirror("tri_nodes", tri_nodes, wp.int32)

    def dof_free(self, pattern: StiffnessPattern) -> wp.array:
        """(2N,) int32 device copy of ``pattern.dof_free`` (the reduced index of each DOF, or -1)."""
        return self.buffers.mirror("dof_free", pattern.dof_free, wp.int32)

    def params(self, material: Material, element: str):
        """The kernels' material parameters of ``material`` for ``element`` in this precision."""
        key = (material, element)
        if key not in self._params:
            self._params[key] = element_params(self.scalar, material, element)
        return self._params[key]

    def corners(self, tri_nodes: np.ndarray, node_count: int) -> NodeCorners:
        """The node-to-corner table of the mesh (corner ids 3 t + k, ascending per node): built
        once, then kept up to date by :meth:`update_topology`. ``.arrays()`` gives the device
        (count (N,), table (N, W)); ``.count`` and ``.table`` the host ones."""
        held = self._corners
        if held is None or not held.describes(tri_nodes, node_count):
            table = NodeCorners(self.device)
            table.build(tri_nodes, node_count)
            held = self._corners = _CornerMirror(tri_nodes, (tri_nodes.shape, node_count), table)
        return held.table

    def update_topology(self, tri_nodes: np.ndarray, changed: np.ndarray, node_count: int,
                        touched_nodes: np.ndarray) -> None:
        """Follow a rebuild that changed (or appended) the triangles ``changed`` and touched the
        nodes ``touched_nodes`` (every node whose triangles changed): on a GPU only those rows
        of the triangles and of the corner table are uploaded while the buffers' capacity lasts;
        on the CPU the host arrays are used in place."""
        self.buffers.forget("dof_free")
        held = self._corners
        if held is not None:
            held.table.update(tri_nodes, node_count, changed, touched_nodes)
            self._corners = _CornerMirror(tri_nodes, (tri_nodes.shape, node_count), held.table)
        if self.device.is_cpu or not self.buffers.has_mirror("tri_nodes"):
            self.buffers.forget("tri_nodes")  # made anew (on the CPU: wrapped) when next asked for
            return
        self._update_triangles(tri_nodes, changed)

    def _update_triangles(self, tri_nodes: np.ndarray, changed: np.ndarray) -> None:
        m = len(tri_nodes)
        if self._tri_capacity is None or self._tri_capacity.shape[0] < m:
            big = wp.zeros((max(m * 3 // 2, 16), 3), dtype=wp.int32, device=self.device)
            big[:m].assign(wp.array(np.ascontiguousarray(tri_nodes, dtype=np.int32), dtype=wp.int32, device="cpu"))
            self._tri_capacity = big
        elif len(changed):
            rows = np.asarray(changed, dtype=np.int32)
            scatter_tri_rows(rows, tri_nodes[rows], self._tri_capacity)
        self.buffers.keep("tri_nodes", HostMirror(tri_nodes, tri_nodes.shape, self._tri_capacity[:m]))
