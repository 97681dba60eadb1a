"""Finiteness of one analysis: the first row of each analysed field that holds a NaN or an inf.

A material or a load out of range (E = 1e308, a force of 1e300) overflows the stress or the nodal
forces while the displacement stays finite, so the step checks every field. On a GPU one kernel
checks them all in one pass (a thread per triangle or node, an atomic only where a value is bad)
and one integer per field is read back; on the CPU, where the device arrays are host memory,
NumPy's vectorised test over them in place is faster than Warp's serial CPU loop, and the first
bad row is looked for only in a field that failed.
"""


import functools

import numpy as np
import warp as wp

from ..types import linalg

__all__ = ["FIELDS", "NONE", "first_nonfinite_rows", "first_nonfinite_row"]

FIELDS = ("tri_stress", "tri_stress_tensile", "tri_stress_compressive", "node_force_tensile",
          "node_force_compressive", "node_separation", "node_separation_value", "node_separation_normal")
"""The fields checked, in the order the analysis computes them (and the kernel takes them)."""

NONE = np.iinfo(np.int32).max
"""The row reported for a field with no bad value."""


@functools.lru_cache(maxsize=None)
def _kernel(scalar):
    la = linalg(scalar)
    vec2, mat22 = la.vec2, la.mat22

    @wp.kernel(module="unique")
    def first_nonfinite_rows_kernel(tri_stress: wp.array(dtype=mat22), tri_stress_tensile: wp.array(dtype=mat22),
                                    tri_stress_compressive: wp.array(dtype=mat22),
                                    node_force_tensile: wp.array(dtype=vec2),
                                    node_force_compressive: wp.array(dtype=vec2),
                                    node_separation: wp.array(dtype=mat22),
                                    node_separation_value: wp.array(dtype=scalar),
                                    node_separation_normal: wp.array(dtype=vec2),
                                    tri_count: int, node_count: int, first: wp.array(dtype=wp.int32)):
        i = wp.tid()
        if i < tri_count:
            if not wp.isfinite(tri_stress[i]):
                wp.atomic_min(first, 0, i)
            if not wp.isfinite(tri_stress_tensile[i]):
                wp.atomic_min(first, 1, i)
            if not wp.isfinite(tri_stress_compressive[i]):
                wp.atomic_min(first, 2, i)
        if i < node_count:
            if not wp.isfinite(node_force_tensile[i]):
                wp.atomic_min(first, 3, i)
            if not wp.isfinite(node_force_compressive[i]):
                wp.atomic_min(first, 4, i)
            if not wp.isfinite(node_separation[i]):
                wp.atomic_min(first, 5, i)
            if not wp.isfinite(node_separation_value[i]):
                wp.atomic_min(first, 6, i)
            if not wp.isfinite(node_separation_normal[i]):
                wp.atomic_min(first, 7, i)

    return first_nonfinite_rows_kernel


def first_nonfinite_rows(fields: dict, device, kernel: bool | None = None) -> np.ndarray:
    """(8,) int32: for each name of :data:`FIELDS` (a device array in ``fields``, on ``device``),
    the lowest row holding a NaN or an inf, or :data:`NONE`. kernel: check with the Warp kernel
    (True) or NumPy on host copies (False; in place on the CPU); None: the kernel on a GPU, NumPy on the CPU."""
    if kernel is None:
        kernel = not wp.get_device(device).is_cpu
    if not kernel:
        return _host_rows([fields[name].numpy() for name in FIELDS])
    arrays = [fields[name] for name in FIELDS]
    tri_count, node_count = arrays[0].shape[0], arrays[3].shape[0]
    first = wp.full(len(FIELDS), int(NONE), dtype=wp.int32, device=device)
    wp.launch(_kernel(arrays[6].dtype), dim=max(tri_count, node_count), device=device,
              inputs=[*arrays, tri_count, node_count, first])
    return first.numpy()


@functools.lru_cache(maxsize=None)
def _one_kernel(dtype):
    @wp.kernel(module="unique")
    def first_nonfinite_row_kernel(values: wp.array(dtype=dtype), first: wp.array(dtype=wp.int32)):
        i = wp.tid()
        if not wp.isfinite(values[i]):
            wp.atomic_min(first, 0, i)

    return first_nonfinite_row_kernel


def first_nonfinite_row(values: wp.array, kernel: bool | None = None) -> int:
    """The lowest row of the device array ``values`` (of vectors or scalars) holding a NaN or an
    inf, or :data:`NONE`. kernel: as :func:`first_nonfinite_rows`'s (on a GPU one kernel and one
    integer read back, no host copy of the array; on the CPU NumPy's test in place)."""
    if not (not values.device.is_cpu if kernel is None else kernel):
        return int(_host_rows([values.numpy()])[0])
    first = wp.full(1, int(NONE), dtype=wp.int32, device=values.device)
    wp.launch(_one_kernel(values.dtype), dim=values.shape[0], device=values.device, inputs=[values, first])
    return int(first.numpy()[0])


def _host_rows(arrays: list) -> np.ndarray:
    rows = np.full(len(arrays), NONE, dtype=np.int32)
    for k, a in enumerate(arrays):
        if not np.isfinite(a).all():
            rows[k] = np.flatnonzero(~np.isfinite(a.reshape(a.shape[0], -1)).all(axis=1))[0]
    return rows
