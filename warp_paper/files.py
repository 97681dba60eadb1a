"""Files written whole or not at all: atomic writes through a temporary file and a rename, and
.npz archives of plain arrays (never a pickle).

Every file warp-paper writes goes through :func:`atomic_write_bytes`, so a kill mid-write never
leaves a half-written file, and every file ends with the mode a plain ``open()`` gives.
"""

from __future__ import annotations

import os
import tempfile
from io import BytesIO
from pathlib import Path

import numpy as np

__all__ = ["atomic_write_bytes", "atomic_write_text", "write_npz", "read_npz", "current_umask"]


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file and a rename, so a kill mid-write
    never leaves a half-written file (the old file, if any, stays whole until the rename).

    The file ends with the mode a plain ``open()`` gives (0666 less the umask), not mkstemp's
    0600. An OSError (a full disk, a read-only file system) names ``path``; the temporary file
    is removed.
    """
    path = Path(path)
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        with os.fdopen(fd, "wb") as f:
            os.fchmod(f.fileno(), 0o666 & ~current_umask())
            view = memoryview(data)
            while view:
                view = view[os.write(f.fileno(), view):]
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        _discard(tmp)
        raise OSError(exc.errno, exc.strerror, str(path)) from None
    except BaseException:
        _discard(tmp)
        raise


def _discard(tmp) -> None:
    if tmp is not None:
        try:
            os.unlink(tmp)
        except OSError:
            pass


def current_umask() -> int:
    """The process umask, read without changing it where Linux tells it (/proc), else set and
    restored at once."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode())


def write_npz(path: Path, arrays: dict) -> None:
    """Write ``arrays`` (name -> array) as a compressed .npz file, atomically."""
    buf = BytesIO()
    np.savez_compressed(buf, **arrays)
    atomic_write_bytes(path, buf.getvalue())


def read_npz(path: Path) -> dict:
    """An .npz file's arrays as a dict (name -> array); never unpickles."""
    with np.load(path, allow_pickle=False) as data:
        return {k: data[k] for k in data.files}
