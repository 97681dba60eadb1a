"""Messages of warp-paper through :mod:`logging`: the ``warp_paper`` logger.

A run logs its start and its outputs, each fracture and each piece that comes loose at INFO, and
each step's timings at DEBUG. As a library warp-paper installs no handler (a notebook or a script
configures logging as it likes, e.g. ``logging.basicConfig(level=logging.INFO)``); the CLI installs
one on stderr (:func:`configure`): WARNING, INFO with ``-v``, DEBUG with ``-vv``, or the level
``--log-level`` names. The CLI's one-line errors are printed, not logged, so they read the same at
every level. Messages are written through tqdm, above a progress bar in progress
(warp_paper/simulation/progress.py).
"""

from __future__ import annotations

import logging
import sys
from typing import Optional

__all__ = ["LOGGER", "LEVELS", "configure", "level_of", "log_run_start", "log_step"]

LOGGER = logging.getLogger("warp_paper")

LEVELS = ("debug", "info", "warning", "error", "critical")
"""The names --log-level takes (any case)."""


class _TqdmHandler(logging.Handler):
    """Writes each record on the current sys.stderr through tqdm.write, which clears a progress bar
    in progress and draws it again below the message."""

    def emit(self, record: logging.LogRecord) -> None:
        from tqdm.auto import tqdm

        try:
            tqdm.write(self.format(record), file=sys.stderr)
        except Exception:  # logging's rule: a failing handler reports itself, never raises
            self.handleError(record)


class _Formatter(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        return f"warp-paper: {record.levelname.lower()}: {record.getMessage()}"


_handler: Optional[logging.Handler] = None


def level_of(verbose: int = 0, log_level: Optional[str] = None) -> int:
    """The logging level of the CLI's options: --log-level when given, else WARNING, INFO with one
    -v, DEBUG with two."""
    if log_level is not None:
        return logging.getLevelName(log_level.upper())
    return (logging.WARNING, logging.INFO, logging.DEBUG)[min(verbose, 2)]


def configure(level: int) -> None:
    """Send the ``warp_paper`` logger's messages of ``level`` and above to stderr (the CLI's set-up;
    calling it again replaces the handler it installed)."""
    global _handler
    if _handler is not None:
        LOGGER.removeHandler(_handler)
    _handler = _TqdmHandler()
    _handler.setFormatter(_Formatter())
    LOGGER.addHandler(_handler)
    LOGGER.setLevel(level)
    LOGGER.propagate = False  # the root logger's handlers (a notebook's) would print them twice


def log_run_start(run) -> None:
    """INFO: what is about to run, on which device and with which solver."""
    if not LOGGER.isEnabledFor(logging.INFO):
        return
    sim, sc = run.simulator, run.scenario
    LOGGER.info("%s: %d nodes, %d triangles, %s %s mode, solver %s on %s; step %d of %d (until %s)", sc.name,
                sim.model.node_count, sim.model.tri_count, sc.run.element, sc.run.mode, sim.solver.name,
                sim.device.alias, sim.state.step, sc.steps, sc.until)


def log_step(record) -> None:
    """INFO: the step's fractures and the pieces that came loose; DEBUG: its timings."""
    for e in record.events:
        LOGGER.info("step %d: node %d fractured (v = %.4g N, crack normal (%.3f, %.3f))", record.step, e.node,
                    e.eigenvalue, *e.normal)
    for d in record.detached_pieces:
        LOGGER.info("step %d: a piece of %d nodes came loose (held by %d fixed node(s)); it leaves the solve",
                    record.step, d["node_count"], d["fixed_nodes"])
    if LOGGER.isEnabledFor(logging.DEBUG):
        phases = ", ".join(f"{k} {1e3 * v:.2f}" for k, v in record.timings.items())
        LOGGER.debug("step %d: load factor %.4g, %d nodes, %d triangles; ms: %s", record.step, record.load_factor,
                     record.node_count, record.tri_count, phases)
