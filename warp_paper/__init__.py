"""warp-paper: paper tearing by FEM, a separation tensor and a crack-following mesh rebuild.

The public API (docs/method.md describes what it computes):

- scenarios: :class:`Scenario` (a built preset or TOML file: ``Scenario.load``),
  :class:`ScenarioConfig` (its tables), :func:`load_config`, :func:`build`, :func:`list_presets`;
- runs with the CLI's outputs: :class:`Run`, :class:`RunOptions`;
- simulation: :class:`Simulator` (steps a model), :class:`RunConfig` (the [run] table),
  :class:`SolverConfig` (the [solver] table), :class:`StepRecord`;
- data: :class:`Model`, :class:`Control`, :class:`State`, :class:`Material`,
  :class:`CrackEdges`, :class:`NodeMap`, :class:`FractureEvent`;
- meshes: :class:`Mesh`, :func:`grid_mesh`, :func:`equilateral_mesh`, :func:`polygon_mesh`;
- errors: :class:`WarpPaperError` and its kinds (:mod:`warp_paper.errors`).

The packages, each above the ones it imports: ``model`` (with ``errors``, ``geometry``,
``files``), ``mesh``, ``fem``, then ``solvers``, ``fracture`` and ``texture``, ``simulation``,
and ``app`` (configuration, runs, outputs, the CLI). The Warp kernels live in
``warp_paper.kernels`` and the display in ``warp_paper.viewer``; the core never imports the viewer,
moderngl or glfw. In Jupyter a Simulator and a StepRecord show themselves as a picture
(warp_paper/app/notebook.py, which draws with the viewer only when asked).
"""

from .app import notebook
from .app.config import Scenario, ScenarioConfig, build, list_presets, load_config
from .app.runner import Run, RunOptions
from .errors import InputError, MeshError, SimulationError, SingularSystemError, WarpPaperError
from .mesh import Mesh, equilateral_mesh, grid_mesh, polygon_mesh
from .model import Control, CrackEdges, FractureEvent, Material, Model, NodeMap, State
from .simulation import RunConfig, Simulator, StepRecord
from .solvers import SolverConfig
from .version import __version__

notebook.register()

__all__ = [
    "__version__",
    "Scenario", "ScenarioConfig", "build", "load_config", "list_presets", "Run", "RunOptions",
    "Simulator", "RunConfig", "SolverConfig", "StepRecord",
    "Model", "Control", "State", "Material", "CrackEdges", "NodeMap", "FractureEvent",
    "Mesh", "grid_mesh", "equilateral_mesh", "polygon_mesh",
    "WarpPaperError", "InputError", "MeshError", "SimulationError", "SingularSystemError",
]
