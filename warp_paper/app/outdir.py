"""Output directories: warp-paper writes into a directory it marked, and deletes only its own files.

Every command that writes ``--out`` (run, resume, demo, view --headless, figure, validate) claims
it with :func:`claim`, which applies one rule:

- A directory warp-paper creates, or an empty one it is given, gets a marker file
  ``.warp-paper`` (JSON: the command, its command line, the version, the creation time).
- An existing directory that is not empty is used only
  - with ``--overwrite``, when it carries the marker: warp-paper then removes the files and
    folders it writes there (:data:`OWNED_FILES`, :data:`OWNED_DIRS`, its temporary files) and
    nothing else; a file of anyone else's, also inside those folders, stays;
  - by ``demo``, which replaces its own marked output (a marker written by ``demo``) unasked;
  - by ``figure``, in a directory another figure marked: figures share a directory, and each
    replaces only its own files (with ``--overwrite``) and refuses to write over them otherwise;
  - by ``resume`` when ``--out`` is the run directory holding the checkpoint: the run goes on
    in place, and nothing is removed.
  Any other non-empty directory is refused.
- Refused always: ``/``, the home directory, the current directory or any ancestor of it; a
  symbolic link with ``--overwrite`` (a removal must not follow it); a path under a file.
- While a command writes it holds an exclusive lock: ``fcntl.flock`` on ``.warp-paper.lock``,
  which names the holder (pid, host, command, start time). A second command into the same
  directory is refused naming the holder. Holding the lock, the command removes the stale
  temporary files (``.NAME.*.tmp`` of a NAME warp-paper writes there) that a writer killed
  mid-write left.

Every refusal raises :class:`~warp_paper.errors.InputError` (the CLI's exit 2, one line) before
anything is written; directories created for a claim that then fails are removed again.
"""

from __future__ import annotations

import errno
import fcntl
import fnmatch
import json
import os
import re
import socket
import stat
import time
from pathlib import Path
from typing import Optional, Sequence

from ..errors import InputError
from ..version import __version__

__all__ = ["MARKER", "LOCK", "OWNED_FILES", "OWNED_DIRS", "OutDir", "claim", "is_temporary"]

MARKER = ".warp-paper"
"""The marker file: its presence makes a directory warp-paper's."""
LOCK = ".warp-paper.lock"
"""The lock file, flock-ed for the whole command; it holds the holder's JSON."""

OWNED_FILES = ("summary.json", "run.mp4", "run.gif", "frame_*.png", "noise.png", "noise_*.png",
               "prescribed_cut.png", "prescribed_cut.json", "validate.md", "validate.json", "validate_*.png")
"""Files warp-paper writes at the top of an output directory (glob patterns)."""
OWNED_DIRS = {
    "states": ("step_*.npz",),
    "checkpoints": ("step_*.npz",),
    "export": ("step_*.obj", "step_*.ply", "step_*.vtu", "run.pvd"),
    "frames": ("step_*.png", "run.mp4", "run.gif"),
}
"""Folders warp-paper writes, and the files it writes in each (glob patterns)."""

_TEMPORARY = re.compile(r"^\.(?P<name>.+?)\.(?:[A-Za-z0-9_]{1,16}\.tmp|tmp\.[A-Za-z0-9]+)$")


def is_temporary(name: str, patterns=None) -> bool:
    """Whether ``name`` is one of warp-paper's temporary files: ``.NAME.XXXXXXXX.tmp`` (an atomic
    write) or ``.NAME.tmp.EXT`` (an export, a frame), NAME being a file warp-paper writes (one of
    ``patterns``; by default any of :data:`OWNED_FILES` and :data:`OWNED_DIRS`)."""
    match = _TEMPORARY.match(name)
    if match is None:
        return False
    if patterns is None:
        patterns = OWNED_FILES + tuple(p for ps in OWNED_DIRS.values() for p in ps)
    return any(fnmatch.fnmatchcase(match["name"], p) for p in patterns)


class OutDir:
    """A claimed output directory: holds its lock until :meth:`release` (or the ``with`` ends)."""

    def __init__(self, path: Path, lock_fd: int):
        self.path, self._fd = path, lock_fd

    def release(self) -> None:
        """Drop the holder's record and the lock."""
        if self._fd is None:
            return
        try:
            os.ftruncate(self._fd, 0)
        except OSError:
            pass  # a full or read-only disk: the lock still goes with the descriptor
        os.close(self._fd)
        self._fd = None

    def __enter__(self) -> "OutDir":
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def claim(path, command: str, argv: Sequence[str] = (), overwrite: bool = False, keep: Sequence = (),
          continue_run: bool = False) -> OutDir:
    """Claim ``path`` for ``command`` by the rule of the module docstring (with path None, an
    OutDir that holds nothing: the command writes no files).

    argv: the command line, recorded in the marker and the lock. keep: files the command reads
    (a checkpoint): a claim whose --overwrite would remove one is refused. continue_run: resume
    in place (the directory is the run's own, holding the checkpoint).
    """
    if path is None:
        return OutDir(None, None)
    out = Path(path)
    _refuse_protected(out, overwrite)
    fd = _existing_lock(out)
    created: list = []
    try:
        clear = _decide(out, command, overwrite, continue_run, keep)
        created = _make_dirs(out)
        if fd is None:
            fd = _new_lock(out)
        _write_holder(fd, command, argv)
        if clear:
            _remove_owned(out)
        _remove_temporaries(out)
        _write_marker(out, command, argv)
    except BaseException:
        if fd is not None:
            os.close(fd)
        for d in reversed(created):
            _remove_empty_dir(d)
        raise
    return OutDir(out, fd)


def _refuse_protected(out: Path, overwrite: bool) -> None:
    where = f"--out {str(out)!r}"
    real = Path(os.path.realpath(out))
    cwd = Path.cwd().resolve()
    if real == Path("/") or real == Path.home().resolve():
        raise InputError(f"{where} is {'the root directory' if real == Path('/') else 'the home directory'}; "
                         "warp-paper writes only into a directory of its own: name a new one")
    if real == cwd or real in cwd.parents:
        raise InputError(f"{where} is the current directory or one of its parents; "
                         "warp-paper writes only into a directory of its own: name a new one, e.g. --out out/run")
    if overwrite and out.is_symlink():
        raise InputError(f"{where} is a symbolic link; --overwrite does not follow links: name the directory itself")
    for parent in [out] + list(out.parents):
        if os.path.lexists(parent):
            if not parent.is_dir():
                what = "exists and is not a directory" if parent == out else f"is under {str(parent)!r}, a file"
                raise InputError(f"{where} {what}")
            return


def _decide(out: Path, command: str, overwrite: bool, continue_run: bool, keep: Sequence) -> bool:
    """Whether the claim must clear warp-paper's files first; InputError when it may not proceed."""
    where = f"--out {str(out)!r}"
    if not out.exists():
        return False
    try:
        entries = [e for e in os.listdir(out) if e not in (MARKER, LOCK)]
    except OSError as exc:
        raise InputError(f"{where}: cannot list it ({exc.strerror})") from None
    if not entries:
        return False
    marker = _read_marker(out)
    if marker is None:
        hint = ("--overwrite replaces only a directory warp-paper made (it has no .warp-paper marker)"
                if overwrite else "choose a new or empty directory")
        raise InputError(f"{where} is not empty and is not a warp-paper output directory; {hint}")
    if command == "figure" and marker.get("command") == "figure":
        return False  # figures share their directory: each replaces only its own files (figures_cli)
    if overwrite:
        for kept in keep:
            if out.resolve() in Path(kept).resolve().parents:
                raise InputError(f"{where} holds {str(kept)!r}, which this command reads; --overwrite would "
                                 "delete it: choose another --out")
        return True
    if continue_run:
        return False
    if command == "demo":
        if marker.get("command") == "demo":
            return True
        raise InputError(f"{where} holds the output of 'warp-paper {marker.get('command', '?')}'; demo replaces only "
                         "a demo's own output: choose another --out")
    raise InputError(f"{where} already holds warp-paper output; pass --overwrite to replace it")


def _read_marker(out: Path) -> Optional[dict]:
    """The marker's JSON ({} when unreadable), or None when there is no marker file."""
    p = out / MARKER
    try:
        if not stat.S_ISREG(os.lstat(p).st_mode):
            return None
    except OSError:
        return None
    try:
        data = json.loads(p.read_text())
        return data if isinstance(data, dict) else {}
    except (OSError, ValueError):
        return {}


def _make_dirs(out: Path) -> list:
    """Create ``out`` and its missing parents; returns those created (outermost first)."""
    missing = []
    for d in [out] + list(out.parents):
        if os.path.lexists(d):
            break
        missing.append(d)
    created = []
    for d in reversed(missing):
        try:
            d.mkdir()
        except FileExistsError:
            continue
        except OSError as exc:
            for c in reversed(created):
                _remove_empty_dir(c)
            raise InputError(f"--out {str(out)!r}: cannot create {str(d)!r} ({_reason(exc)})") from None
        created.append(d)
    return created


def _reason(exc: OSError) -> str:
    name = errno.errorcode.get(exc.errno, "")
    return f"{exc.strerror or exc}{f', {name}' if name else ''}"


def _remove_empty_dir(d: Path) -> None:
    try:
        d.rmdir()
    except OSError:
        pass


def _existing_lock(out: Path) -> Optional[int]:
    """The lock of an existing directory, taken; None when it has no lock file."""
    p = out / LOCK
    if not p.is_file():
        return None
    try:
        fd = os.open(p, os.O_RDWR | os.O_NOFOLLOW)
    except OSError as exc:
        raise InputError(f"--out {str(out)!r}: cannot open its lock {LOCK} ({_reason(exc)})") from None
    _take(fd, out)
    return fd


def _new_lock(out: Path) -> int:
    try:
        fd = os.open(out / LOCK, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o666)
    except OSError as exc:
        raise InputError(f"--out {str(out)!r}: cannot write there ({_reason(exc)})") from None
    _take(fd, out)
    return fd


def _take(fd: int, out: Path) -> None:
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        holder = _holder_text(fd)
        os.close(fd)
        raise InputError(f"--out {str(out)!r} is in use by {holder}; wait for it or choose another --out") from None


def _holder_text(fd: int) -> str:
    try:
        data = json.loads(os.pread(fd, 1 << 16, 0).decode())
        return (f"pid {data['pid']} on {data['host']} ({data['command_line']}, since {data['started']})")
    except (OSError, ValueError, KeyError, TypeError):
        return "another warp-paper process"


def _record(command: str, argv: Sequence[str]) -> dict:
    return {"command": command, "command_line": " ".join(["warp-paper", *map(str, argv)]),
            "version": __version__, "pid": os.getpid(), "host": socket.gethostname(),
            "started": time.strftime("%Y-%m-%dT%H:%M:%S%z")}


def _write_holder(fd: int, command: str, argv: Sequence[str]) -> None:
    data = json.dumps(_record(command, argv)).encode()
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, data, 0)
    except OSError as exc:
        raise InputError(f"cannot write the lock {LOCK} ({_reason(exc)})") from None


def _write_marker(out: Path, command: str, argv: Sequence[str]) -> None:
    record = _record(command, argv)
    record = {"command": record["command"], "command_line": record["command_line"],
              "version": record["version"], "created": record["started"]}
    try:
        (out / MARKER).write_text(json.dumps(record, indent=1) + "\n")
    except OSError as exc:
        raise InputError(f"--out {str(out)!r}: cannot write there ({_reason(exc)})") from None


def _is_file(p: Path) -> bool:
    try:
        return stat.S_ISREG(os.lstat(p).st_mode)
    except OSError:
        return False


def _is_dir(p: Path) -> bool:
    try:
        return stat.S_ISDIR(os.lstat(p).st_mode)
    except OSError:
        return False


def _matches(name: str, patterns) -> bool:
    return is_temporary(name, patterns) or any(fnmatch.fnmatchcase(name, p) for p in patterns)


def _remove_matching(d: Path, patterns) -> None:
    """Remove the regular files of ``d`` that match ``patterns`` (or are temporary); links and
    anything else stay."""
    for name in os.listdir(d):
        if name not in (MARKER, LOCK) and _matches(name, patterns) and _is_file(d / name):
            (d / name).unlink()


def _remove_owned(out: Path) -> None:
    """Remove what warp-paper writes in ``out`` (a folder only once it is empty)."""
    try:
        _remove_matching(out, OWNED_FILES)
        for name, patterns in OWNED_DIRS.items():
            if _is_dir(out / name):
                _remove_matching(out / name, patterns)
                _remove_empty_dir(out / name)
    except OSError as exc:
        raise InputError(f"--out {str(out)!r}: cannot remove the previous output ({_reason(exc)})") from None


def _remove_temporaries(out: Path) -> None:
    """Remove the temporary files a killed writer left (the lock is held: none is being written)."""
    for d, patterns in [(out, OWNED_FILES)] + [(out / name, p) for name, p in OWNED_DIRS.items()]:
        if not _is_dir(d):
            continue
        try:
            for name in os.listdir(d):
                if is_temporary(name, patterns) and _is_file(d / name):
                    (d / name).unlink()
        except OSError as exc:
            raise InputError(f"--out {str(out)!r}: cannot remove stale temporary files ({_reason(exc)})") from None
