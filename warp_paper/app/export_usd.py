"""USD export: one stage per run (``OUT/export/run.usdc``, or ``run.usda`` for small runs), for
usdview, Omniverse, Blender and every tool that reads Pixar's Universal Scene Description.

The stage holds, under the default prim ``/World``:

- ``/World/Sheet``, a ``UsdGeom.Mesh``: ``points`` (the analysed configuration plus the solved
  displacement, z = 0, [m]), ``faceVertexCounts`` and ``faceVertexIndices``, all time-sampled at
  every saved step, because a tear changes the topology; ``extent`` per sample; per face
  (``uniform``) the primvars ``stress_principal`` (largest principal stress), ``stress_xx``,
  ``stress_yy``, ``stress_xy`` [Pa]; per vertex ``separation``, the largest eigenvalue of the
  separation tensor [N] (docs/method.md section 6).
- ``/World/Cracks``, linear ``UsdGeom.BasisCurves``: one two-point curve per crack edge (an
  edge on each side of a crack), time-sampled, with the crack id per curve (``crack_id``).

Time code = step index; ``timeCodesPerSecond`` (and ``framesPerSecond``) = 1 / run.dt, so a time
code read as seconds is the simulated time; start and end time codes are the first and last
saved steps (a resumed run's stage holds the steps it ran, from its checkpoint on).
``metersPerUnit`` = 1 (the model is in metres) and ``upAxis`` = Y (the sheet lies in the XY
plane, y up as in the figures).

Format rule (``--export usd``): text (``.usda``) when the saved steps times the triangles at the
start are at most :data:`USDA_MAX_TRIANGLE_STEPS` (a file small enough to read and diff), binary
crate (``.usdc``) otherwise; ``--export usda`` or ``usdc`` forces one. Memory: a crate stage is
saved to its temporary file whenever :data:`FLUSH_BYTES` of samples are pending; crate saves
append, and saved samples are read back from the file on demand, so the memory the export holds
does not grow with the length of the run. A text stage is built in memory and saved once, which the rule
keeps small. The stage is written to a temporary file in the export folder and renamed over the
final name when the run ends, so a reader never sees a half-written stage.

warp.render.UsdRenderer is not used: it has no per-face or per-vertex data primvars, sets no
metersPerUnit, draws lines as point-instanced capsules rather than curves, and writes its stage
straight to the final path.
"""

from __future__ import annotations

import os
import secrets
from pathlib import Path
from typing import Optional

import numpy as np

__all__ = ["USD_FORMATS", "USDA_MAX_TRIANGLE_STEPS", "FLUSH_BYTES", "stage_format", "saved_step_count",
           "largest_eigenvalue", "UsdStageWriter"]

USD_FORMATS = ("usd", "usda", "usdc")
"""--export formats that write the run's USD stage: ``usd`` chooses by size, the others force one."""

USDA_MAX_TRIANGLE_STEPS = 100_000
"""``--export usd`` writes text (.usda) up to this many triangle-steps (saved steps x triangles at
the start; about 100 bytes of text each), binary crate (.usdc) above."""

FLUSH_BYTES = 64 << 20
"""A crate stage is saved to disk once this many bytes of samples are pending."""

STAGE_NAME = "run"
SHEET_PATH, CRACKS_PATH = "/World/Sheet", "/World/Cracks"
PAPER_COLOR = (0.93, 0.91, 0.85)
CRACK_COLOR = (0.8, 0.1, 0.05)
CRACK_WIDTH_FRACTION = 0.004
"""Drawn width of the crack curves, as a fraction of the sheet's diagonal."""

FACE_PRIMVARS = ("stress_principal", "stress_xx", "stress_yy", "stress_xy")
VERTEX_PRIMVARS = ("separation",)


def stage_format(requested: str, saved_steps: int, tri_count: int) -> str:
    """'usda' or 'usdc' for an ``--export`` format of :data:`USD_FORMATS` (see the module rule)."""
    if requested != "usd":
        return requested
    return "usda" if saved_steps * tri_count <= USDA_MAX_TRIANGLE_STEPS else "usdc"


def saved_step_count(first_step: int, step_count: int, save_every: int) -> int:
    """How many steps in [first_step, step_count) are saved (multiples of ``save_every``)."""
    if step_count <= first_step:
        return 0
    return (step_count - 1) // save_every - (first_step - 1) // save_every


class UsdStageWriter:
    """Builds a run's stage from its saved steps (:meth:`add`), then :meth:`close` renames it into
    place; :meth:`discard` removes the temporary file instead."""

    def __init__(self, path: Path, dt: float, sheet_size: float, layer_data: Optional[dict] = None):
        from pxr import Usd, UsdGeom

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.temp_path = self.path.with_name(f".{self.path.stem}.{secrets.token_hex(4)}.tmp{self.path.suffix}")
        self.stage = Usd.Stage.CreateNew(str(self.temp_path))
        self.crate = self.path.suffix == ".usdc"
        self.pending_bytes = 0
        self.saves = 0  # saves of the stage before close (crate stages only)
        self.time_codes: list[float] = []
        stage = self.stage
        UsdGeom.SetStageMetersPerUnit(stage, 1.0)
        UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
        stage.SetTimeCodesPerSecond(1.0 / dt)
        stage.SetFramesPerSecond(1.0 / dt)
        world = UsdGeom.Xform.Define(stage, "/World")
        stage.SetDefaultPrim(world.GetPrim())
        stage.GetRootLayer().documentation = "warp-paper run: the torn sheet per saved step (time code = step)"
        if layer_data:
            stage.GetRootLayer().customLayerData = {"warp_paper": layer_data}
        self.sheet = self._define_sheet()
        self.cracks = self._define_cracks(CRACK_WIDTH_FRACTION * sheet_size)

    @classmethod
    def for_run(cls, run) -> "UsdStageWriter":
        """The writer for a :class:`~warp_paper.app.runner.Run` about to execute: its format from the
        steps still to run (see :func:`stage_format`), its stage in ``OUT/export/``."""
        sim, options = run.simulator, run.options
        requested = next(f for f in options.export if f in USD_FORMATS)
        saved = saved_step_count(sim.state.step, run.scenario.steps, options.save_every)
        fmt = stage_format(requested, saved, sim.model.tri_count)
        rest = sim.model.node_rest_position
        size = float(np.linalg.norm(rest.max(axis=0) - rest.min(axis=0))) if len(rest) else 1.0
        dt = run.scenario.run.dt
        data = {"scenario": run.scenario.name, "dt": dt, "save_every": options.save_every,
                "time_code": "step index", "units": {"points": "m", "stress": "Pa", "separation": "N"}}
        return cls(Path(options.out_dir) / "export" / f"{STAGE_NAME}.{fmt}", dt, size, data)

    def _define_sheet(self):
        from pxr import Sdf, UsdGeom

        sheet = UsdGeom.Mesh.Define(self.stage, SHEET_PATH)
        sheet.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        sheet.CreateOrientationAttr(UsdGeom.Tokens.rightHanded)  # counter-clockwise triangles, normal +z
        sheet.CreateDoubleSidedAttr(True)
        sheet.CreateDisplayColorPrimvar(UsdGeom.Tokens.constant).Set([PAPER_COLOR])
        primvars = UsdGeom.PrimvarsAPI(sheet)
        for name in FACE_PRIMVARS:
            primvars.CreatePrimvar(name, Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.uniform)
        for name in VERTEX_PRIMVARS:
            primvars.CreatePrimvar(name, Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.vertex)
        return sheet

    def _define_cracks(self, width: float):
        from pxr import Sdf, UsdGeom

        cracks = UsdGeom.BasisCurves.Define(self.stage, CRACKS_PATH)
        cracks.CreateTypeAttr(UsdGeom.Tokens.linear)
        cracks.CreateWidthsAttr([width])
        cracks.SetWidthsInterpolation(UsdGeom.Tokens.constant)
        cracks.CreateDisplayColorPrimvar(UsdGeom.Tokens.constant).Set([CRACK_COLOR])
        UsdGeom.PrimvarsAPI(cracks).CreatePrimvar("crack_id", Sdf.ValueTypeNames.IntArray, UsdGeom.Tokens.uniform)
        return cracks

    def add(self, rec, model) -> None:
        """Add the step of ``rec`` (a StepRecord) on ``model``, the model that step analysed, as the
        time samples at time code ``rec.step``."""
        from pxr import Vt

        s = rec.state
        points = np.zeros((len(s.node_position), 3), np.float32)
        points[:, :2] = s.node_position + s.node_displacement
        tri = np.ascontiguousarray(model.tri_nodes, dtype=np.int32)
        stress = np.asarray(s.tri_stress, dtype=np.float64)
        face = {"stress_principal": largest_eigenvalue(stress), "stress_xx": stress[:, 0, 0],
                "stress_yy": stress[:, 1, 1], "stress_xy": stress[:, 0, 1]}
        vertex = {"separation": largest_eigenvalue(np.asarray(s.node_separation, dtype=np.float64))}
        t = float(rec.step)
        self._set(self.sheet.GetPointsAttr(), Vt.Vec3fArray, points, t)
        self._set(self.sheet.GetExtentAttr(), Vt.Vec3fArray, _extent(points), t)
        self._set(self.sheet.GetFaceVertexCountsAttr(), Vt.IntArray, np.full(len(tri), 3, np.int32), t)
        self._set(self.sheet.GetFaceVertexIndicesAttr(), Vt.IntArray, tri.reshape(-1), t)
        primvars = self.sheet.GetPrim()
        for name, values in {**face, **vertex}.items():
            self._set(primvars.GetAttribute(f"primvars:{name}"), Vt.FloatArray, values.astype(np.float32), t)
        self._add_cracks(points, model.crack_edges, t)
        self._advance(t)

    def _add_cracks(self, points: np.ndarray, crack, t: float) -> None:
        from pxr import Vt

        ends = np.ascontiguousarray(points[crack.nodes.reshape(-1)].reshape(-1, 3), dtype=np.float32)
        self._set(self.cracks.GetPointsAttr(), Vt.Vec3fArray, ends, t)
        self._set(self.cracks.GetExtentAttr(), Vt.Vec3fArray, _extent(ends), t)
        self._set(self.cracks.GetCurveVertexCountsAttr(), Vt.IntArray, np.full(crack.count, 2, np.int32), t)
        self._set(self.cracks.GetPrim().GetAttribute("primvars:crack_id"), Vt.IntArray,
                  np.asarray(crack.crack, dtype=np.int32), t)

    def _set(self, attr, array_type, values: np.ndarray, t: float) -> None:
        attr.Set(array_type.FromNumpy(np.ascontiguousarray(values)), t)
        self.pending_bytes += values.nbytes

    def _advance(self, t: float) -> None:
        self.time_codes.append(t)  # steps come in increasing order
        self.stage.SetStartTimeCode(self.time_codes[0])
        self.stage.SetEndTimeCode(t)
        if self.crate and self.pending_bytes >= FLUSH_BYTES:
            self.stage.GetRootLayer().Save()
            self.pending_bytes = 0
            self.saves += 1

    def close(self) -> Path:
        """Save the stage and rename it to its final name; returns that path."""
        if not self.time_codes:
            self.stage.SetStartTimeCode(0.0)
            self.stage.SetEndTimeCode(0.0)
        self.stage.GetRootLayer().Save()
        self.stage = self.sheet = self.cracks = None  # release the layer before the rename
        with open(self.temp_path, "rb") as f:
            os.fsync(f.fileno())
        os.replace(self.temp_path, self.path)
        return self.path

    def discard(self) -> None:
        """Drop the stage and its temporary file (a run that did not end)."""
        self.stage = self.sheet = self.cracks = None
        self.temp_path.unlink(missing_ok=True)


def largest_eigenvalue(m: np.ndarray) -> np.ndarray:
    """(k,) largest eigenvalue of each symmetric 2x2 matrix of ``m`` (k, 2, 2), in closed form:
    the mean of the diagonal plus the radius of Mohr's circle."""
    a, d, b = m[:, 0, 0], m[:, 1, 1], 0.5 * (m[:, 0, 1] + m[:, 1, 0])
    return 0.5 * (a + d) + np.hypot(0.5 * (a - d), b)


def _extent(points: np.ndarray) -> np.ndarray:
    """(2, 3) float32 bounds of ``points`` (zeros when there are none)."""
    if not len(points):
        return np.zeros((2, 3), np.float32)
    return np.stack([points.min(axis=0), points.max(axis=0)]).astype(np.float32)
