"""The preset runs whose state files the bitwise test pins, and how a run's outputs are digested.

Each case is one ``warp-paper run`` (or ``resume``) command line, run in-process into a fresh
directory with ``--save-states``. Its digest is the SHA-256 of every array of every state file
and checkpoint (name, dtype, shape and bytes), and of the deterministic parts of summary.json
and of each checkpoint's metadata (events, per-step counts and curves, final counts; never timings,
nor the state files' provenance, which names the commit and the host). The
cases cover every preset (reduced in size, torn several times), both modes, both elements, each
solver, float32, the fixed-order force sums, the scaled criterion, prescribed displacements,
several events per step, a run stopped by ``--until separated``, and checkpoints with a resume;
the material criterion under equilibrium and step propagation, rollers and edge tractions.

The digests are bits of one platform (NumPy/SciPy/Warp/CHOLMOD builds): they prove that a change
of the code did not change a result. Two things of the machine change bits besides: NumPy's
AVX-512 loops of exp, log, tan, arctan, arctan2, power and cbrt round differently from its AVX2
loops, and a factorisation's BLAS sums in another order on another number of threads (the pools'
size follows the cores and OPENBLAS_NUM_THREADS / OMP_NUM_THREADS, which some libraries set in
the process's environment when imported: dask's distributed sets them to 1).
:func:`run_cases_pinned` therefore runs the cases in a fresh interpreter with NumPy's AVX-512
targets switched off (``NPY_DISABLE_CPU_FEATURES``) and the pools at GOLDEN_THREADS threads: every
x86-64 CPU with AVX2 then gives the same digests, made or checked.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

SMALL_EQUILATERAL = ["--set", "mesh.edge_length=0.02", "--set", "run.dt=0.5"]
MATERIAL_TEARS = ["--set", "run.dt=2.0"]
"""A step long enough that the material criterion's presets tear within the cases' steps."""
PAPER = ["--mode", "paper", "--model", "truss", "--set", "run.criterion=\"paper\""]
"""The pull-apart preset as the paper's tearing scene (the preset itself uses the material criterion)."""
PULL_PAPER = ["--scenario", "pull-apart", *PAPER]
PAPER_CRITERION = ["--set", "run.criterion=\"paper\""]
PULL_DISPLACEMENT = ('load.loads=[{edge="top", box=[0.0, 0.0, 0.0999, 0.2], displacement=[-2e-5, 0.0]}, '
                     '{edge="top", box=[0.1001, 0.0, 0.2, 0.2], displacement=[2e-5, 0.0]}]')

CASES = {
    "paper-fig1b": ["--scenario", "paper-fig1b", "--grid", "10", "--steps", "15", "--set", "material.tau=0.6"],
    "paper-fig1b-cst-deterministic": ["--scenario", "paper-fig1b", "--grid", "9", "--steps", "12", "--model", "cst",
                                      "--set", "material.tau=0.6", "--set", "run.deterministic=true"],
    "pull-apart": [*PULL_PAPER, "--grid", "10", "--steps", "15", "--set", "material.tau=1.0",
                   "--checkpoint-every", "5"],
    "pull-apart-alternating-float32": [*PULL_PAPER, "--grid", "10", "--steps", "12", "--dtype",
                                       "float32", "--set", "mesh.kind=\"alternating\"", "--set", "material.tau=1.0"],
    "pull-apart-two-events": [*PULL_PAPER, "--grid", "8", "--steps", "40", "--until", "separated",
                              "--set", "run.events_per_step=2"],
    "pull-apart-elastic-scaled": [*PULL_PAPER, "--grid", "10", "--steps", "15", "--mode", "elastic",
                                  "--set", "run.dt=0.5", "--set", "run.criterion=\"scaled\""],
    "pull-apart-displacement": [*PULL_PAPER, "--grid", "10", "--steps", "15", "--set",
                                PULL_DISPLACEMENT],
    "pull-apart-displacement-elastic": [*PULL_PAPER, "--grid", "10", "--steps", "15", "--mode",
                                        "elastic", "--set", "run.dt=0.5", "--set", PULL_DISPLACEMENT],
    "pull-apart-scipy": [*PULL_PAPER, "--grid", "10", "--steps", "15", "--set", "material.tau=1.0",
                         "--solver", "scipy"],
    "pull-apart-warp-cg": [*PULL_PAPER, "--grid", "8", "--steps", "12", "--set", "material.tau=1.0",
                           "--solver", "warp-cg"],
    "pull-apart-warp-amg": [*PULL_PAPER, "--grid", "8", "--steps", "12", "--set", "material.tau=1.0",
                            "--solver", "warp-amg"],
    "center-crack": ["--scenario", "center-crack", "--steps", "15", *SMALL_EQUILATERAL, *MATERIAL_TEARS],
    "edge-notch-truss-two-events": ["--scenario", "edge-notch", "--steps", "15", "--model", "truss",
                                    "--set", "run.events_per_step=2", "--set", "run.propagation=\"step\"",
                                    *PAPER_CRITERION, *SMALL_EQUILATERAL],
    "edge-notch-warp-amg": ["--scenario", "edge-notch", "--steps", "10", "--solver", "warp-amg",
                            *SMALL_EQUILATERAL, *MATERIAL_TEARS],
    "hole-scaled": ["--scenario", "hole", "--steps", "15", "--set", "run.criterion=\"scaled\"",
                    *SMALL_EQUILATERAL],
    "inclined-crack": ["--scenario", "inclined-crack", "--steps", "15", *SMALL_EQUILATERAL, *MATERIAL_TEARS],
    "inclined-crack-paper": ["--scenario", "inclined-crack", "--steps", "15", "--mode", "paper",
                             "--set", "mesh.edge_length=0.02", *PAPER_CRITERION],
    "pull-apart-material": ["--scenario", "pull-apart", "--grid", "12", "--steps", "12"],
    "center-crack-material-step": ["--scenario", "center-crack", "--steps", "40", "--set", "run.dt=0.5",
                                   "--set", "run.propagation=\"step\"", "--set", "mesh.edge_length=0.016"],
    "pull-apart-rollers-traction": ["--scenario", "pull-apart", "--grid", "10", "--steps", "12", "--set",
                                    'boundary.fixed=[{edge="bottom", dofs="y"}, {box=[0.0, 0.0, 0.0, 0.0], dofs="x"}]',
                                    "--set", "run.criterion=\"paper\"", "--set", "material.tau=0.02"],
}
"""case name -> the options of ``warp-paper run`` (``--out``, ``--save-states`` and ``--quiet`` are added)."""

TUNED = {
    "pull-apart-cholmod-low-rank": ([*PULL_PAPER, "--grid", "10", "--steps", "15",
                                     "--set", "material.tau=1.0"],
                                    {"refactor_below": 0, "refactor_after_rebuild_below": 0}),
    "edge-notch-cholmod-low-rank": (["--scenario", "edge-notch", "--steps", "15", *SMALL_EQUILATERAL,
                                     *MATERIAL_TEARS],
                                    {"refactor_below": 0, "refactor_after_rebuild_below": 0}),
}
"""case name -> (the options of ``warp-paper run``, CHOLMOD's options): runs through the solver's
low-rank update of a kept factor, which the default thresholds keep for large sheets."""

RESUMES = {"pull-apart-resumed": ("pull-apart", "checkpoints/step_00005.npz")}
"""case name -> (the case whose checkpoint it resumes, the checkpoint in that case's directory)."""


HERE = Path(__file__).resolve().parent


def numpy_avx512_targets(enabled_only: bool = True) -> list[str]:
    """NumPy's dispatched AVX-512 targets (X86_V4, AVX512_*) that this CPU has and, with
    ``enabled_only``, that are not switched off in this process."""
    try:
        from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__
    except ImportError:  # NumPy 1.x
        from numpy.core._multiarray_umath import __cpu_dispatch__, __cpu_features__
    avx512 = [t for t in __cpu_dispatch__ if t == "X86_V4" or t.startswith("AVX512")]
    return [t for t in avx512 if __cpu_features__.get(t)] if enabled_only else avx512


GOLDEN_THREADS = 2
"""The BLAS and OpenMP pools' threads in the cases' runs (those presets.json was made with)."""

THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def pinned_environ() -> dict[str, str]:
    """This process's environment for a child with NumPy's AVX-512 targets switched off and the
    thread pools at GOLDEN_THREADS."""
    env = dict(os.environ)
    off = env.get("NPY_DISABLE_CPU_FEATURES", "").split() + numpy_avx512_targets(enabled_only=False)
    env["NPY_DISABLE_CPU_FEATURES"] = " ".join(dict.fromkeys(off))
    env.update({name: str(GOLDEN_THREADS) for name in THREAD_VARIABLES})
    return env


def is_pinned() -> bool:
    """Whether this process runs as :func:`pinned_environ` sets up."""
    return not numpy_avx512_targets() and all(os.environ.get(v) == str(GOLDEN_THREADS) for v in THREAD_VARIABLES)


def run_cases_pinned(root: Path) -> dict:
    """:func:`run_cases` in a fresh interpreter (tests/golden/make_preset_golden.py --digests)
    whose NumPy runs its AVX2 loops and whose pools run GOLDEN_THREADS threads, whatever the
    machine; returns case name -> digest."""
    out = root / "digests.json"
    done = subprocess.run([sys.executable, str(HERE / "make_preset_golden.py"), "--root", str(root),
                           "--digests", str(out)], env=pinned_environ(), capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"the preset cases' run exited {done.returncode}:\n{done.stdout}\n{done.stderr}")
    return json.loads(out.read_text())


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
