"""Warp's start-up, quiet: every entry point (the CLI, the benchmarks, the tests) calls
:func:`init_warp` before anything else starts Warp.

Warp greets on start-up (at its INFO log level) and, on a machine without the NVIDIA driver, its
native library writes "Warp CUDA warning: Could not find or load the NVIDIA CUDA driver" straight
to the process's standard error, whatever the log level. A CPU machine is a supported device, not
a fault, so both are noise to a user: the log level is set to WARNING and that one line is
dropped; anything else written during start-up is passed on.
"""

from __future__ import annotations

import os
import sys
import tempfile
from contextlib import contextmanager

import warp as wp

__all__ = ["init_warp", "native_stderr_without", "NO_DRIVER_LINE"]

NO_DRIVER_LINE = "Could not find or load the NVIDIA CUDA driver"
"""The part of the native library's no-driver warning that identifies it."""

_started = False


def init_warp() -> None:
    """``wp.init()`` with the greeting off and the no-driver line dropped (once per process)."""
    global _started
    if _started:
        return
    if hasattr(wp, "LOG_WARNING"):
        wp.config.log_level = wp.LOG_WARNING
    else:  # warp < 1.12
        wp.config.quiet = True
    with native_stderr_without(NO_DRIVER_LINE):
        wp.init()
    _started = True


@contextmanager
def native_stderr_without(text: str):
    """Send file descriptor 2 (where native code writes) to a temporary file for the block, then
    pass on every line written there that does not contain ``text`` (also when the block raises)."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as capture:
        os.dup2(capture.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            capture.seek(0)
            lines = capture.read().decode(errors="replace").splitlines(keepends=True)
            kept = "".join(line for line in lines if text not in line)
            if kept:
                sys.stderr.write(kept)
                sys.stderr.flush()
