"""A tearing run with its outputs: state files, summary.json, checkpoints and exports.

Checkpoints (``OUT/checkpoints/step_00000.npz``) hold the complete run (model, control, state,
counters, events, the summary so far and the resolved config) as plain arrays plus JSON, written
atomically; :func:`resume` continues one to the configured step count. The solver's kept factor is
dropped at every checkpoint, in the uninterrupted run too, so a resumed run on the CPU repeats the
uninterrupted one bit for bit.
"""

from __future__ import annotations

import functools
import importlib.util
import json
import platform
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Optional

import numpy as np

from ..errors import InputError, SimulationError
from ..files import atomic_write_text, write_npz
from ..model import Control, FractureEvent, Model, State
from ..simulation import Simulator, SimulatorSnapshot, StepRecord
from ..simulation.curves import record_curves
from ..version import __version__
from .checkpoint import checkpoint_arrays, load_checkpoint
from .config import Scenario, build
from .export_usd import USD_FORMATS
from .log import LOGGER, log_run_start, log_step
from .provenance import provenance
from .state_files import crack_edges_from_arrays, write_state

if TYPE_CHECKING:  # made only when exporting (the viewer and pxr are optional)
    from ..viewer.frames import FrameWriter
    from .export_usd import UsdStageWriter

__all__ = ["RunOptions", "Run", "resume", "resume_options", "load_checkpoint", "EXPORT_FORMATS"]

MESH_FORMATS = ("obj", "ply", "vtu")
EXPORT_FORMATS = MESH_FORMATS + ("png",) + USD_FORMATS


@dataclass
class RunOptions:
    """Output options: out_dir, save_states (every k-th step with save_every), checkpoint_every
    (0 = never), export formats (subset of obj, ply, vtu, png, usd, usda, usdc; png also joins the
    frames into run.mp4, or run.gif without ffmpeg; usd writes one stage, export_usd.py), overwrite
    an existing out_dir."""

    out_dir: Optional[Path] = None
    save_states: bool = False
    save_every: int = 1
    checkpoint_every: int = 0
    export: tuple = ()
    overwrite: bool = False

    def __post_init__(self):
        if self.save_every < 1:
            raise InputError(f"--save-every must be >= 1, got {self.save_every}")
        if self.checkpoint_every < 0:
            raise InputError(f"--checkpoint-every must be >= 0, got {self.checkpoint_every}")
        bad = [f for f in self.export if f not in EXPORT_FORMATS]
        if bad:
            raise InputError(f"--export: unknown format {bad[0]!r}; choose from {', '.join(EXPORT_FORMATS)}")
        needs = [("meshio", "export", set(self.export) & {"obj", "ply", "vtu"}),
                 ("moderngl", "viewer", set(self.export) & {"png"}),
                 ("pxr", "usd", set(self.export) & set(USD_FORMATS))]
        for module, extra, formats in needs:
            if formats and importlib.util.find_spec(module) is None:
                raise InputError(f"--export {','.join(sorted(formats))} needs {module}: "
                                 f"pip install 'warp-paper[{extra}]'")
        if (self.save_states or self.checkpoint_every or self.export) and self.out_dir is None:
            raise InputError("--save-states, --checkpoint-every and --export need --out DIR")


@dataclass
class Run:
    """A scenario being simulated, with its outputs."""

    scenario: Scenario
    options: RunOptions
    simulator: Optional[Simulator] = None
    steps: list = field(default_factory=list)
    events: list = field(default_factory=list)
    wall_seconds: float = 0.0
    frames: Optional[FrameWriter] = None  # the viewer's FrameWriter while PNG frames are exported
    usd: Optional[UsdStageWriter] = None  # the UsdStageWriter while a USD stage is exported
    stopped: bool = False  # the until-condition ended the run
    interrupted: Optional[str] = None  # the signal that stopped the run early (SIGINT, SIGTERM)
    step_dropped: bool = False  # a second signal dropped the step in progress

    def __post_init__(self):
        if self.simulator is None:
            self.simulator = self.scenario.simulator()
        if "png" in self.options.export:
            _check_gl()

    @functools.cached_property
    def provenance(self) -> dict:
        """The versions, commit, device and solver of this run (summary.json and every state file)."""
        return provenance(self.simulator.device, self.simulator.solver.name)

    @property
    def params(self) -> dict:
        m = self.simulator.model.material
        cfg = self.scenario.run
        return {"E": m.E, "A": m.A, "t": m.t, "nu": m.nu, "tau": m.tau, "model": cfg.element, "mode": cfg.mode}

    def execute(self, progress: Optional[Callable] = None) -> dict:
        """Step to the configured count (or the until condition, or :meth:`interrupt`); returns
        the summary. A KeyboardInterrupt during a step (a second Ctrl-C) drops that step: the
        summary, marked interrupted, holds the steps done before it. A run that cannot go on, or
        an output that cannot be written (a full disk), raises after writing a summary that says
        so where it can."""
        try:
            return self._execute(progress)
        except KeyboardInterrupt:
            self.interrupted, self.step_dropped = self.interrupted or "SIGINT", True
            return self._finish()
        except (SimulationError, OSError) as exc:
            if self.options.out_dir is not None:  # keep what was done: the summary says where it stopped
                try:
                    self._write_summary(dict(self.summary(), error=str(exc), **self._close_usd()))
                except OSError:
                    pass  # the disk that failed the write above: the error itself is what the caller reports
            raise
        finally:
            if self.usd is not None:  # anything else stopped it: no stage rather than a partial one
                self.usd.discard()
                self.usd = None

    def interrupt(self, signal_name: str) -> None:
        """Stop after the step in progress (a signal handler calls this)."""
        self.interrupted = signal_name

    def _execute(self, progress: Optional[Callable]) -> dict:
        sim, sc, opt = self.simulator, self.scenario, self.options
        self._open_frames()
        if set(opt.export) & set(USD_FORMATS) and self.usd is None:
            from .export_usd import UsdStageWriter

            self.usd = UsdStageWriter.for_run(self)
        log_run_start(self)
        t_start = time.perf_counter()
        try:
            while sim.state.step < sc.steps and not self.stopped and self.interrupted is None:
                step_index = sim.state.step
                save = opt.save_states and step_index % opt.save_every == 0
                rec = sim.step(keep_model=save or bool(opt.export and step_index % opt.save_every == 0))
                self._log(rec)
                if rec.model is not None:
                    self._write_step(rec)
                self.stopped = sim.stops(rec, sc.until)
                del rec  # a record dropped before the next step never copies its stresses to the host
                if opt.checkpoint_every and sim.state.step % opt.checkpoint_every == 0:
                    sim.drop_solver_cache()
                    self.write_checkpoint()
                if progress is not None:
                    progress(self)
        finally:
            self.wall_seconds += time.perf_counter() - t_start
        return self._finish()

    def _finish(self) -> dict:
        """Close the frames (joining the video), write summary.json and the export series."""
        opt = self.options
        frames, self.frames = self.frames, None
        video = frames.close() if frames is not None else None
        summary = dict(self.summary(), **self._close_usd())
        if video is not None:
            summary["video"] = str(video)
        if opt.out_dir is not None:
            self._write_summary(summary)
            if set(opt.export) & {"obj", "ply", "vtu"}:
                from .export import write_series

                write_series(Path(opt.out_dir) / "export")
        return summary

    def _close_usd(self) -> dict:
        """Write the USD stage (when one is exported); returns the summary's entry naming it."""
        if self.usd is None:
            return {}
        path, self.usd = self.usd.close(), None
        return {"usd": str(path)}

    def _write_summary(self, summary: dict) -> None:
        path = Path(self.options.out_dir) / "summary.json"
        atomic_write_text(path, json.dumps(summary, indent=1))
        LOGGER.info("wrote %s (%d steps, %d fracture events)", path, summary["steps_run"], len(summary["events"]))

    def _open_frames(self) -> None:
        """The PNG frame writer (an EGL context), opened before the first step so that a machine
        without OpenGL fails at once."""
        if "png" not in self.options.export or self.frames is not None:
            return
        try:
            from warp_paper.viewer.frames import FrameWriter

            self.frames = FrameWriter(Path(self.options.out_dir) / "frames", seed=self.scenario.seed)
        except Exception as exc:  # moderngl/EGL raise several types when no context can be made
            raise InputError(f"--export png: cannot create an OpenGL context ({exc})") from None

    def _log(self, rec: StepRecord) -> None:
        log_step(rec)
        # Existing nodes keep their index and rest position through a rebuild.
        rest = self.simulator.model.node_rest_position
        for e in rec.events:
            self.events.append({"step": rec.step, "node": e.node, "normal": list(e.normal),
                                "eigenvalue": e.eigenvalue, "position": rec.state.node_position[e.node].tolist(),
                                "rest_position": rest[e.node].tolist()})
        self.steps.append({"step": rec.step, "time": rec.time, "load_factor": rec.load_factor,
                           "nodes": rec.node_count, "triangles": rec.tri_count, "events": len(rec.events),
                           "detached": rec.detached_pieces, "pieces": self.simulator.piece_count(),
                           "timings": rec.timings, **record_curves(rec, rest)})

    def _write_step(self, rec: StepRecord) -> None:
        opt = self.options
        out = Path(opt.out_dir)
        if opt.save_states:
            write_state(out / "states" / f"step_{rec.step:05d}.npz", rec, rec.model, self.params, self.provenance)
        meshes = [f for f in opt.export if f in MESH_FORMATS]
        if meshes:
            from .export import write_step

            write_step(out / "export", rec, rec.model, meshes)
        if self.frames is not None:
            self.frames.write(rec, rec.model)
        if self.usd is not None:
            self.usd.add(rec, rec.model)

    def summary(self) -> dict:
        sim = self.simulator
        phases = {}
        for s in self.steps:
            for k, v in s["timings"].items():
                phases.setdefault(k, []).append(v)
        return {
            "scenario": self.scenario.name,
            "config": self.scenario.config,
            "params": self.params,
            "device": sim.device.alias,
            "solver": sim.solver.name,
            "steps_run": len(self.steps),
            "final": {"step": sim.state.step, "time": sim.state.time, "nodes": sim.model.node_count,
                      "triangles": sim.model.tri_count, "pieces": sim.piece_count(),
                      "crack_edges": sim.model.crack_edges.count},
            "regions": [] if sim.control.regions is None else sim.control.regions.describe(),
            "events": self.events,
            "detached_pieces": sim.detached,
            "steps": self.steps,
            "timings_median": {k: float(np.median(v)) for k, v in phases.items()},
            "timings_total": {k: float(np.sum(v)) for k, v in phases.items()},
            "wall_seconds": self.wall_seconds,
            "interrupted": self.interrupted is not None,
            **({"signal": self.interrupted, "step_dropped": self.step_dropped} if self.interrupted else {}),
            "versions": {"warp_paper": __version__, "python": platform.python_version(), "numpy": np.__version__},
            "provenance": self.provenance,
        }

    # -- checkpoints -------------------------------------------------------------------------
    def write_checkpoint(self) -> Path:
        snap = self.simulator.snapshot()
        arrays = checkpoint_arrays(snap.model, snap.control, snap.state)
        meta = {"scenario": self.scenario.name, "config": self.scenario.config, "steps": self.steps,
                "events": self.events, "sim_events": [(s, asdict(e)) for s, e in snap.events],
                "detached": list(snap.detached), "state_time": snap.state.time, "state_step": snap.state.step,
                "wall_seconds": self.wall_seconds, "options": {
                    "save_states": self.options.save_states, "save_every": self.options.save_every,
                    "checkpoint_every": self.options.checkpoint_every, "export": list(self.options.export)},
                "topology_version": snap.topology_version, "stopped": self.stopped}
        arrays["meta"] = np.array(json.dumps(meta))
        path = Path(self.options.out_dir) / "checkpoints" / f"step_{snap.state.step:05d}.npz"
        write_npz(path, arrays)
        LOGGER.info("step %d: checkpoint %s", snap.state.step, path)
        return path


def _check_gl() -> None:
    """Fail before any work when PNG frames are asked for but no OpenGL (EGL) context can be made."""
    try:
        from warp_paper.viewer.gpu import headless_context

        headless_context().release()
    except Exception as exc:  # moderngl/EGL raise several types when no context can be made
        raise InputError(f"--export png: cannot create an OpenGL context ({exc})") from None


def resume_options(checkpoint: dict, out_dir: Path, overrides: dict) -> RunOptions:
    """The run's own output options from its checkpoint (as :func:`load_checkpoint` returns it),
    with the given ones (not None) replacing them."""
    merged = dict(checkpoint["meta"]["options"])
    merged.update({k: v for k, v in overrides.items() if v is not None})
    merged["export"] = tuple(merged.get("export", ()))
    return RunOptions(out_dir=out_dir, **merged)


def resume(checkpoint: dict, options: RunOptions) -> Run:
    """A Run continuing from a checkpoint (as :func:`load_checkpoint` returns it), its outputs going
    to ``options.out_dir``."""
    meta = checkpoint["meta"]
    try:
        scenario = build(meta["scenario"], meta["config"])
    except InputError as exc:
        raise InputError(f"the checkpoint's config is invalid: {exc}") from None
    model = Model(checkpoint["node_rest_position"], checkpoint["tri_nodes"], scenario.model.material,
                  crack_edges_from_arrays(checkpoint))
    control = Control(checkpoint["node_fixed"], checkpoint["node_load"], checkpoint["node_fixed_displacement"],
                      float(checkpoint["load_rate"]), checkpoint["regions"])
    state = State(checkpoint["node_position"], checkpoint["node_displacement"], time=meta["state_time"],
                  step=meta["state_step"])
    events = tuple((s, FractureEvent(e["node"], tuple(e["normal"]), e["eigenvalue"])) for s, e in meta["sim_events"])
    run = Run(scenario, options)
    run.simulator.restore(SimulatorSnapshot(model, control, state, events, tuple(meta["detached"]),
                                            meta["topology_version"]))
    run.steps, run.events, run.wall_seconds = meta["steps"], meta["events"], meta["wall_seconds"]
    run.stopped = bool(meta.get("stopped", False))
    return run
