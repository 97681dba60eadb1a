"""Which software and which machine produced a result.

:func:`provenance` is recorded under ``"provenance"`` in every run's ``summary.json`` and in every
state file it writes (a JSON string), and read back by the sweep's table
(``warp_paper/app/sweep.py``), so every number can be traced to the versions, the commit, the
device and the solver that made it. Versions come from the installed
distributions' metadata (no package is imported to ask); a package that is not installed gives
None. The git commit is known only when warp-paper runs from a git checkout of itself.
"""

from __future__ import annotations

import functools
import platform
import subprocess
from importlib import metadata
from pathlib import Path
from typing import Optional

__all__ = ["provenance", "git_commit", "run_git", "device_name", "DISTRIBUTIONS"]

DISTRIBUTIONS = {"numpy": "numpy", "scipy": "scipy", "warp": "warp-lang", "cholespy": "cholespy", "pyamg": "pyamg"}
"""Key in the provenance -> the distribution (PyPI) name whose version it records."""

GIT_TIMEOUT_S = 5.0
"""A git call slower than this (a hung network file system) gives no commit rather than a stall."""


def provenance(device=None, solver: Optional[str] = None) -> dict:
    """warp-paper's version and git commit, Python's and each dependency's version (None when not
    installed), ``device`` (a ``wp.Device``; None when not given) by its alias ('cpu', 'cuda:0')
    and the name of its hardware, and the linear solver the run chose (None when not given)."""
    from ..version import __version__

    commit, dirty = git_commit()
    out = {"warp_paper": __version__, "git_commit": commit, "git_dirty": dirty,
           "python": platform.python_version()}
    out.update({key: _version(dist) for key, dist in DISTRIBUTIONS.items()})
    out.update({"device": device.alias if device else None, "device_name": device_name(device) if device else None,
                "host": platform.node() or None, "solver": solver})
    return out


def _version(dist: str) -> Optional[str]:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


@functools.lru_cache(maxsize=1)
def git_commit() -> tuple[Optional[str], Optional[bool]]:
    """(commit, dirty) of the git checkout holding this package, or (None, None) where the package
    is not a tracked file of a git checkout (an installed wheel) or git is missing. ``dirty``:
    tracked files differ from the commit."""
    package = Path(__file__).resolve().parents[1]  # warp_paper/
    tracked = run_git(package, "ls-files", "--error-unmatch", "__init__.py")
    commit = run_git(package, "rev-parse", "HEAD") if tracked is not None else None
    if commit is None:
        return None, None
    status = run_git(package, "status", "--porcelain", "--untracked-files=no")
    return commit, (bool(status) if status is not None else None)


def run_git(cwd: Path, *args: str) -> Optional[str]:
    """git's stripped output, or None when git is missing, fails or times out."""
    try:
        done = subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True, timeout=GIT_TIMEOUT_S)
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip() if done.returncode == 0 else None


def device_name(device) -> str:
    """The hardware behind a ``wp.Device``: the CPU model for the CPU (from /proc/cpuinfo where
    there is one), the GPU's name for a CUDA device."""
    return _cpu_model() if device.is_cpu else device.name


@functools.lru_cache(maxsize=1)
def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "cpu"
