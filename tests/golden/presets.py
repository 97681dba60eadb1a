"""The preset runs whose state files the bitwise test pins, and how a run's outputs are digested.

Each case is one ``warp-paper run`` (or ``resume``) command line, run in-process into a fresh
directory with ``--save-states``. Its digest is the SHA-256 of every array of every state file
and checkpoint (name, dtype, shape and bytes), and of the deterministic parts of summary.json
and of each checkpoint's metadata (events, per-step counts and curves, final counts; never timings,
nor the state files' provenance, which names the commit and the host). The
cases cover every preset (reduced in size, torn several times), both modes, both elements, each
solver, float32, the fixed-order force sums, the scaled criterion, prescribed displacements,
several events per step, a run stopped by ``--until separated``, and checkpoints with a resume.

The digests are bits of one platform (CPU, BLAS, NumPy/SciPy/Warp/CHOLMOD builds): they prove
that a change of the code did not change a result, on the machine that made them.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
from pathlib import Path

import numpy as np

SMALL_EQUILATERAL = ["--set", "mesh.edge_length=0.02", "--set", "run.dt=0.5"]
PULL_DISPLACEMENT = ('load.loads=[{edge="top", box=[0.0, 0.0, 0.0999, 0.2], displacement=[-2e-5, 0.0]}, '
                     '{edge="top", box=[0.1001, 0.0, 0.2, 0.2], displacement=[2e-5, 0.0]}]')

CASES = {
    "paper-fig1b": ["--scenario", "paper-fig1b", "--grid", "10", "--steps", "15", "--set", "material.tau=0.6"],
    "paper-fig1b-cst-deterministic": ["--scenario", "paper-fig1b", "--grid", "9", "--steps", "12", "--model", "cst",
                                      "--set", "material.tau=0.6", "--set", "run.deterministic=true"],
    "pull-apart": ["--scenario", "pull-apart", "--grid", "10", "--steps", "15", "--set", "material.tau=1.0",
                   "--checkpoint-every", "5"],
    "pull-apart-alternating-float32": ["--scenario", "pull-apart", "--grid", "10", "--steps", "12", "--dtype",
                                       "float32", "--set", "mesh.kind=\"alternating\"", "--set", "material.tau=1.0"],
    "pull-apart-two-events": ["--scenario", "pull-apart", "--grid", "8", "--steps", "40", "--until", "separated",
                              "--set", "run.events_per_step=2"],
    "pull-apart-elastic-scaled": ["--scenario", "pull-apart", "--grid", "10", "--steps", "15", "--mode", "elastic",
                                  "--set", "run.dt=0.5", "--set", "run.criterion=\"scaled\""],
    "pull-apart-displacement": ["--scenario", "pull-apart", "--grid", "10", "--steps", "15", "--set",
                                PULL_DISPLACEMENT],
    "pull-apart-displacement-elastic": ["--scenario", "pull-apart", "--grid", "10", "--steps", "15", "--mode",
                                        "elastic", "--set", "run.dt=0.5", "--set", PULL_DISPLACEMENT],
    "pull-apart-scipy": ["--scenario", "pull-apart", "--grid", "10", "--steps", "15", "--set", "material.tau=1.0",
                         "--solver", "scipy"],
    "pull-apart-warp-cg": ["--scenario", "pull-apart", "--grid", "8", "--steps", "12", "--set", "material.tau=1.0",
                           "--solver", "warp-cg"],
    "pull-apart-warp-amg": ["--scenario", "pull-apart", "--grid", "8", "--steps", "12", "--set", "material.tau=1.0",
                            "--solver", "warp-amg"],
    "center-crack": ["--scenario", "center-crack", "--steps", "15", *SMALL_EQUILATERAL],
    "edge-notch-truss-two-events": ["--scenario", "edge-notch", "--steps", "15", "--model", "truss",
                                    "--set", "run.events_per_step=2", *SMALL_EQUILATERAL],
    "edge-notch-warp-amg": ["--scenario", "edge-notch", "--steps", "10", "--solver", "warp-amg",
                            *SMALL_EQUILATERAL],
    "hole-scaled": ["--scenario", "hole", "--steps", "15", "--set", "run.criterion=\"scaled\"",
                    *SMALL_EQUILATERAL],
    "inclined-crack": ["--scenario", "inclined-crack", "--steps", "15", *SMALL_EQUILATERAL],
    "inclined-crack-paper": ["--scenario", "inclined-crack", "--steps", "15", "--mode", "paper",
                             "--set", "mesh.edge_length=0.02"],
}
"""case name -> the options of ``warp-paper run`` (``--out``, ``--save-states`` and ``--quiet`` are added)."""

TUNED = {
    "pull-apart-cholmod-low-rank": (["--scenario", "pull-apart", "--grid", "10", "--steps", "15",
                                     "--set", "material.tau=1.0"],
                                    {"refactor_below": 0, "refactor_after_rebuild_below": 0}),
    "edge-notch-cholmod-low-rank": (["--scenario", "edge-notch", "--steps", "15", *SMALL_EQUILATERAL],
                                    {"refactor_below": 0, "refactor_after_rebuild_below": 0}),
}
"""case name -> (the options of ``warp-paper run``, CHOLMOD's options): runs through the solver's
low-rank update of a kept factor, which the default thresholds keep for large sheets."""

RESUMES = {"pull-apart-resumed": ("pull-apart", "checkpoints/step_00005.npz")}
"""case name -> (the case whose checkpoint it resumes, the checkpoint in that case's directory)."""


def run_cases(root: Path, main, cholmod_options) -> dict:
    """Run every case into ``root``/<case> through ``main`` (the CLI's, in-process); returns
    case name -> digest. ``cholmod_options(options)``: (a context, more command-line options) in
    which CHOLMOD runs with ``options`` (each version of the code says how). NumPy's global
    generator is seeded per case (PyAMG's set-up draws from it)."""
    digests = {}
    runs = [(name, argv, None) for name, argv in CASES.items()]
    runs += [(name, argv, options) for name, (argv, options) in TUNED.items()]
    for name, argv, options in runs:
        np.random.seed(0)
        argv = ["run", *argv, "--out", str(root / name), "--save-states", "--quiet"]
        context, more = (contextlib.nullcontext(), []) if options is None else cholmod_options(options)
        with context:
            code = main(argv + more)
        if code != 0:
            raise RuntimeError(f"case {name}: warp-paper run exited {code}")
        digests[name] = digest(root / name)
    for name, (source, checkpoint) in RESUMES.items():
        np.random.seed(0)
        code = main(["resume", str(root / source / checkpoint), "--out", str(root / name), "--quiet"])
        if code != 0:
            raise RuntimeError(f"case {name}: warp-paper resume exited {code}")
        digests[name] = digest(root / name)
    return digests


VOLATILE_ARRAYS = ("provenance",)
"""Arrays of a state file that name the machine and the commit that made it, not a result."""


def array_digest(name: str, array: np.ndarray) -> str:
    h = hashlib.sha256()
    h.update(f"{name}|{array.dtype.str}|{array.shape}|".encode())
    h.update(np.ascontiguousarray(array).tobytes())
    return h.hexdigest()


def _json_digest(value) -> str:
    return hashlib.sha256(json.dumps(value, sort_keys=True).encode()).hexdigest()


def _npz_digest(path: Path) -> dict:
    out = {}
    with np.load(path, allow_pickle=False) as data:
        for key in sorted(data.files):
            if key in VOLATILE_ARRAYS:
                continue
            if key == "meta":
                meta = json.loads(str(data[key]))
                out["meta"] = _json_digest({k: meta[k] for k in ("sim_events", "detached", "state_time",
                                                                  "state_step", "topology_version", "events")}
                                           | {"steps": [_counts(s) for s in meta["steps"]]})
            else:
                out[key] = array_digest(key, data[key])
    return out


def _counts(step: dict) -> dict:
    return {k: v for k, v in step.items() if k != "timings"}


def digest(out: Path) -> dict:
    """file (relative to ``out``) -> array name -> SHA-256; summary.json -> part -> SHA-256."""
    files = {}
    for path in sorted(out.glob("states/step_*.npz")) + sorted(out.glob("checkpoints/step_*.npz")):
        files[str(path.relative_to(out))] = _npz_digest(path)
    summary = json.loads((out / "summary.json").read_text())
    files["summary.json"] = {"events": _json_digest(summary["events"]),
                             "steps": _json_digest([_counts(s) for s in summary["steps"]]),
                             "final": _json_digest(summary["final"]),
                             "detached_pieces": _json_digest(summary["detached_pieces"]),
                             "params": _json_digest(summary["params"])}
    return files
