"""How this version of the code runs a case of tests/golden/presets.py that tunes CHOLMOD: the
part of the bitwise test that follows the code's interfaces (the digests do not change with it)."""

from __future__ import annotations

import contextlib


def cholmod_options(options: dict):
    """(a context, command-line options) running CHOLMOD with ``options``: its keys of the
    [solver] table, set on the command line."""
    more = [a for key, value in options.items() for a in ("--set", f"solver.cholmod_{key}={value}")]
    return contextlib.nullcontext(), more
