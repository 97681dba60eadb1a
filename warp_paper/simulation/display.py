"""How a Simulator and a StepRecord show themselves in Jupyter: a short text, and a picture
(``_repr_png_``).

The picture is drawn by the viewer's headless renderer, above this layer: the application
registers the function that draws (:func:`set_picture`, called by warp_paper/app/notebook.py when
the package is imported), so the simulation imports no display. Without one registered, or where
the drawer has nothing to draw, ``_repr_png_`` gives None and Jupyter shows the text.
"""

from __future__ import annotations

from typing import Callable, Optional

__all__ = ["set_picture", "picture", "simulator_text", "record_text"]

_drawer: Optional[Callable] = None


def set_picture(drawer: Optional[Callable]) -> None:
    """Draw pictures with ``drawer(obj) -> PNG bytes or None`` (None: draw none)."""
    global _drawer
    _drawer = drawer


def picture(obj) -> Optional[bytes]:
    """The PNG of a Simulator or a StepRecord, or None."""
    return None if _drawer is None else _drawer(obj)


def simulator_text(sim) -> str:
    cfg = sim.config
    return (f"Simulator(step {sim.state.step}: {sim.model.node_count} nodes, {sim.model.tri_count} triangles, "
            f"{sim.piece_count()} piece(s), {len(sim.events)} fracture(s); {cfg.element} {cfg.mode} mode, "
            f"solver {sim.solver_name} on {sim.device.alias})")


def record_text(record) -> str:
    kept = ", model kept" if record.model is not None else ""
    return (f"StepRecord(step {record.step}, t = {record.time:g} s, load factor {record.load_factor:g}: "
            f"{record.node_count} nodes, {record.tri_count} triangles, {len(record.events)} fracture(s){kept})")
