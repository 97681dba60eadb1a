"""Small builders the tests share: a device mesh, an analysis and a linear system from arrays."""

import numpy as np

from warp_paper.fem.device import resolve_device
from warp_paper.fem.device_mesh import DeviceMesh
from warp_paper.fracture.analysis import FractureAnalysis
from warp_paper.solvers import LinearSystem


def device_mesh(device="cpu", dtype="float64") -> DeviceMesh:
    """A DeviceMesh on the device called ``device``."""
    return DeviceMesh(resolve_device(device), dtype)


def analysis(device="cpu", dtype="float64") -> FractureAnalysis:
    """A FractureAnalysis on a new DeviceMesh of ``device``."""
    return FractureAnalysis(device_mesh(device, dtype))


def linear_system(mesh: DeviceMesh, pattern, pos, tri, material, element, rhs=None, load=None, prescribed=None,
                  version=None) -> LinearSystem:
    """The system K_ff u = rhs (a reduced right-hand side: the load at the solved DOFs) or of the
    (N, 2) ``load``, K of the triangles ``tri`` at positions ``pos``."""
    if load is None:
        load = pattern.expand(np.asarray(rhs, dtype=np.float64))
    return LinearSystem(pattern, mesh, pos, tri, material, element, load, prescribed,
                        np.ones(pattern.node_count, dtype=bool), version)
