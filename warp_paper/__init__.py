"""warp-paper: paper tearing by FEM, a separation tensor and a crack-following mesh rebuild.

The core (this package) never imports moderngl or glfw; the Warp kernels live in
``warp_paper.kernels`` and the display in ``warp_paper.viewer``.
"""

from importlib.metadata import PackageNotFoundError, version

from .errors import InputError, MeshError
from .mesh import Mesh, equilateral_mesh, grid_mesh, polygon_mesh
from .model import Control, CrackEdges, FractureEvent, Material, Model, NodeMap, State

try:
    __version__ = version("warp-paper")  # the one version: pyproject.toml's, as installed
except PackageNotFoundError:  # the sources without an installation
    __version__ = "unknown"

__all__ = [
    "Mesh", "MeshError", "grid_mesh", "equilateral_mesh", "polygon_mesh",
    "Model", "Control", "State", "Material", "CrackEdges", "NodeMap", "FractureEvent", "InputError",
]
