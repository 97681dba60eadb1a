"""Every exception warp-paper raises on purpose, in one hierarchy.

:class:`WarpPaperError` is the root. Below it, by who is at fault:

- bad input, found before any work starts (the CLI's exit 2, one line): :class:`InputError`
  (an option, a config key or value, a load), :class:`MeshError` (a mesh that cannot be
  simulated, naming the generator argument at fault) and :class:`CheckpointError` (a checkpoint
  file that fails its checks, an InputError);
- a run that started and cannot go on (the CLI's exit 1): :class:`SimulationError` (an
  inverted triangle, a result that is not finite) and its kind :class:`SingularSystemError`
  (a stiffness system that cannot be solved);
- a broken invariant of the crack-following rebuild: :class:`RebuildError`;
- an optional back end that is not there: :class:`OpenCLUnavailable` (the noise kernels fall
  back to NumPy) and :class:`GLUnavailable` (no OpenGL context for the viewer or PNG frames).

Each also derives from the built-in exception it has always been (ValueError, RuntimeError), so
that code catching those keeps working.
"""

from __future__ import annotations

__all__ = ["WarpPaperError", "InputError", "MeshError", "CheckpointError", "SimulationError",
           "SingularSystemError", "RebuildError", "OpenCLUnavailable", "GLUnavailable"]


class WarpPaperError(Exception):
    """The root of warp-paper's exceptions."""


class InputError(WarpPaperError, ValueError):
    """Bad user input (an option, a load, a material value): the message names the field and value."""


class MeshError(WarpPaperError, ValueError):
    """A mesh that cannot be simulated: degenerate, inverted, non-manifold or malformed.

    field: the generator argument at fault ('outline', 'holes[1]', 'slits[0]', 'width'), named
    first in the message, or None for a fault of the mesh itself."""

    def __init__(self, message: str, field: str | None = None):
        super().__init__(message)
        self.field = field


class CheckpointError(InputError):
    """A checkpoint file that is damaged, crafted or not a checkpoint: what is wrong with it
    (warp_paper.app.checkpoint.load_checkpoint names the file)."""


class SimulationError(WarpPaperError, RuntimeError):
    """The simulation cannot go on (an inverted element, a non-finite result, a singular system)."""


class SingularSystemError(SimulationError, ValueError):
    """The stiffness system cannot be solved (a piece is not held, or K is not positive definite)."""


class RebuildError(WarpPaperError, ValueError):
    """A model, event or rebuilt mesh that breaks a rebuild invariant; the message names it."""


class OpenCLUnavailable(WarpPaperError, RuntimeError):
    """No usable OpenCL: pyopencl missing, no platform or device, or the program failed to build."""


class GLUnavailable(WarpPaperError, RuntimeError):
    """No OpenGL 3.3 context could be made (no EGL, no display, or a driver too old)."""
