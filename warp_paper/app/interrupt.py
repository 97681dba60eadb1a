"""Ctrl-C and SIGTERM during ``run`` and ``resume``: stop cleanly, keep what was done.

The first SIGINT or SIGTERM asks the run to stop after the step in progress (its files are
written whole: every write is atomic); the run then writes summary.json marked
``"interrupted": true``. A second signal drops the step in progress (KeyboardInterrupt; the atomic
writes leave no half-written file). The command prints one line, with the ``warp-paper resume``
command when a checkpoint exists, and exits with :data:`EXIT_INTERRUPTED`.
"""

from __future__ import annotations

import contextlib
import shlex
import signal
import sys
import threading
from pathlib import Path
from typing import Optional

__all__ = ["EXIT_INTERRUPTED", "stopping_on_signals", "latest_checkpoint", "interrupted_line"]

EXIT_INTERRUPTED = 130
"""The exit status of an interrupted command (128 + SIGINT, the shell's convention)."""

SIGNALS = (signal.SIGINT, signal.SIGTERM)


@contextlib.contextmanager
def stopping_on_signals(run):
    """While the block runs, the first SIGINT/SIGTERM calls ``run.interrupt(name)`` and a second
    raises KeyboardInterrupt; the previous handlers come back afterwards. Off the main thread,
    where Python delivers no signals, it does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(number, frame):
        if run.interrupted is not None:
            raise KeyboardInterrupt
        name = signal.Signals(number).name
        run.interrupt(name)
        print(f"\nwarp-paper: {name}: stopping after this step (again to stop now)", file=sys.stderr, flush=True)

    previous = {s: signal.signal(s, handler) for s in SIGNALS}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


def latest_checkpoint(out_dir: Optional[Path]) -> Optional[Path]:
    """The checkpoint of the highest step in OUT/checkpoints, or None."""
    if out_dir is None:
        return None
    files = sorted(Path(out_dir).glob("checkpoints/step_*.npz"))
    return files[-1] if files else None


def interrupted_line(summary: dict, out_dir: Optional[Path]) -> str:
    """The one line an interrupted command prints: where it stopped and how to go on."""
    done = f"warp-paper: interrupted ({summary['signal']}) at step {summary['final']['step']}"
    if summary.get("step_dropped"):
        done += " (the step in progress was dropped)"
    if out_dir is None:
        return done + "; nothing was written (no --out)"
    done += f"; summary in {Path(out_dir) / 'summary.json'}"
    checkpoint = latest_checkpoint(out_dir)
    if checkpoint is None:
        return done + "; no checkpoint to resume from (--checkpoint-every K writes them)"
    return done + f"; go on with: warp-paper resume {shlex.quote(str(checkpoint))} --out {shlex.quote(str(out_dir))}"
