"""``warp-paper figure curve RUN_DIR [RUN_DIR ...] --out F``: load against displacement, one curve
per run (a mesh study: the same scenario at several mesh sizes, on one plot), with each run's
fracture steps marked on its curve.

Each run's summary.json holds, per step and per region, the reactions and mean displacements
(docs/method.md section 23). A curve follows one load region (``--region load.loads[K]``; by
default the run's first load region), projected on the region's direction d (its force, or its
prescribed displacement):

- displacement: the region's mean displacement along d [mm];
- load: for a force region, its force along d (load factor times its total force) [N]; for a
  displacement region, its reaction along d (the force that moves it) [N]. In paper mode every
  step applies its load once more and the deformation accumulates, so the load is the sum over
  the steps so far (docs/method.md section 10).

A curve ends at the last step whose loads the reactions still balance (to :data:`CARRIED_RTOL`):
once a loaded piece has come loose its load is no longer solved for (docs/method.md section 12),
and its displacement no longer answers the load.

The image goes to F (.png, .svg or .pdf) and the plotted numbers beside it, F with the suffix .json
(per run: its label, the region, each step's displacement and load, the events' points), both
written through a temporary file and a rename. Every run is read and checked before anything is
written. Existing files are replaced only with --overwrite, and only where F.json says that this
command wrote them, so a file of the user's is never replaced. matplotlib (the ``plot`` extra)
draws it, without pyplot, so a notebook's own backend is left alone.
"""

from __future__ import annotations

import importlib.util
import json
from dataclasses import asdict, dataclass, field
from io import BytesIO
from pathlib import Path
from typing import Optional

import numpy as np

from ..errors import InputError
from ..files import atomic_write_bytes, atomic_write_text

__all__ = ["Curve", "read_curve", "plot_curves", "run_curve_figure", "check_out", "data_path", "FORMATS",
           "FIGURE_SIZE_PX", "WRITER"]

FORMATS = (".png", ".svg", ".pdf")
FIGURE_SIZE_IN, DPI = (8.0, 5.0), 120
FIGURE_SIZE_PX = (960, 600)
"""The PNG's width and height in pixels (FIGURE_SIZE_IN at DPI)."""

WRITER = "warp-paper figure curve"
"""What F.json names as its writer: the mark that lets --overwrite replace F and F.json."""

CARRIED_RTOL = 1e-3
"""A step's loads are carried while |reaction_total + load_total| is at most this fraction of the
regions' loads and reactions: the balance holds to rounding (and the solver's tolerance) in a held
sheet, while a loose piece leaves its whole share of the load unbalanced."""


@dataclass
class Curve:
    """One run's curve. step, displacement_mm, load_n: per plotted step; events: the steps where a
    node fractured, with the curve's point there."""

    run: str
    label: str
    region: str
    mode: str
    step: list = field(default_factory=list)
    displacement_mm: list = field(default_factory=list)
    load_n: list = field(default_factory=list)
    events: list = field(default_factory=list)


def require_matplotlib() -> None:
    if importlib.util.find_spec("matplotlib") is None:
        raise InputError("figure curve needs matplotlib: pip install 'warp-paper[plot]'")


def read_curve(run_dir: Path, region: Optional[str] = None) -> Curve:
    """The curve of the run in ``run_dir`` along ``region`` (default: its first load region); an
    InputError names the run and what its summary lacks."""
    summary = _read_summary(Path(run_dir))
    where = f"run {str(run_dir)!r}"
    regions = {r["name"]: r for r in summary.get("regions", [])}
    steps = summary.get("steps", [])
    if not regions or any("regions" not in s for s in steps):
        raise InputError(f"{where} has no curves in its summary.json (written by a warp-paper without them, or "
                         "resumed from such a checkpoint); run it again")
    loads = [name for name, r in regions.items() if r["kind"] != "fixed"]
    name = region if region is not None else (loads[0] if loads else None)
    if name is None or name not in loads:
        known = ", ".join(loads) or "none"
        raise InputError(f"{where}: " + (f"--region {name!r} is not one of its load regions ({known})" if name
                                         else "has no load region to plot (load.loads is empty)"))
    if not steps:
        raise InputError(f"{where} ran no step: nothing to plot")
    kind = regions[name]["kind"]
    direction = np.asarray(regions[name][kind], dtype=np.float64)
    if not np.linalg.norm(direction) > 0:
        raise InputError(f"{where}: region {name} has a zero {kind}, so no direction to plot along")
    direction /= np.linalg.norm(direction)
    steps = steps[:_carried_steps(steps)]
    values = [s["regions"][name] for s in steps]
    load = np.array([v["load" if kind == "force" else "reaction"] for v in values]) @ direction
    mode = summary.get("params", {}).get("mode", "elastic")
    if mode == "paper":
        load = np.cumsum(load)
    curve = Curve(str(run_dir), _label(summary), name, mode, [int(s["step"]) for s in steps],
                  (1e3 * (np.array([v["displacement"] for v in values]) @ direction)).tolist(), load.tolist())
    index = {step: k for k, step in enumerate(curve.step)}
    for step in sorted({e["step"] for e in summary.get("events", []) if e["step"] in index}):
        k = index[step]
        curve.events.append({"step": step, "displacement_mm": curve.displacement_mm[k], "load_n": curve.load_n[k]})
    return curve


def _carried_steps(steps: list) -> int:
    """How many steps, from the first, have their loads balanced by the reactions (at least one)."""
    for k, s in enumerate(steps):
        scale = sum(np.abs(v.get("load", 0.0)).sum() + np.abs(v.get("reaction", 0.0)).sum()
                    for v in s["regions"].values())
        if np.abs(np.add(s["reaction_total"], s["load_total"])).max() > CARRIED_RTOL * scale:
            return max(k, 1)
    return len(steps)


def _read_summary(run_dir: Path) -> dict:
    path = run_dir / "summary.json"
    if not path.is_file():
        reason = "is not a directory" if not run_dir.is_dir() else "has no summary.json"
        raise InputError(f"run {str(run_dir)!r} {reason} (give the --out directory of a warp-paper run)")
    try:
        summary = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise InputError(f"run {str(run_dir)!r}: cannot read its summary.json ({exc})") from None
    if not isinstance(summary, dict):
        raise InputError(f"run {str(run_dir)!r}: its summary.json is not a JSON object")
    return summary


def _label(summary: dict) -> str:
    """'pull-apart, grid 12 x 12, 242 triangles': the scenario and its mesh size."""
    mesh = summary.get("config", {}).get("mesh", {})
    kind = mesh.get("kind", "grid")
    if kind in ("grid", "alternating"):
        grid = mesh.get("grid", 24)
        size = f"{kind} {mesh.get('nx', grid)} x {mesh.get('ny', grid)}"
    elif kind == "file":
        size = Path(str(mesh.get("file", "?"))).name
    else:
        size = f"h = {mesh.get('edge_length', '?')} m"
    steps = summary.get("steps", [])
    triangles = f", {steps[0]['triangles']} triangles" if steps else ""
    return f"{summary.get('scenario', '?')}, {size}{triangles}"


def plot_curves(curves: list, out: Path) -> Path:
    """Draw ``curves`` into ``out`` and write their numbers beside it (:func:`data_path`)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=FIGURE_SIZE_IN, dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    for k, curve in enumerate(curves):
        colour = f"C{k % 10}"
        ax.plot(curve.displacement_mm, curve.load_n, "-", color=colour, marker=".", markersize=3, label=curve.label)
        if curve.events:
            ax.plot([e["displacement_mm"] for e in curve.events], [e["load_n"] for e in curve.events], "x",
                    color=colour, markersize=7, markeredgewidth=1.5)
    if any(c.events for c in curves):
        ax.plot([], [], "x", color="0.3", markersize=7, markeredgewidth=1.5, label="fracture events")
    ax.set_xlabel(f"mean displacement of {' / '.join(sorted({c.region for c in curves}))} along its load [mm]")
    ax.set_ylabel("load applied to date [N]" if any(c.mode == "paper" for c in curves) else "load [N]")
    ax.grid(True, alpha=0.3)
    fig.legend(loc="outside lower center", fontsize=8, ncols=min(2, len(curves) + 1))
    buf = BytesIO()
    fig.savefig(buf, format=out.suffix[1:].lower(), dpi=DPI)
    data = {"written_by": WRITER, "image": out.name, "units": {"displacement_mm": "mm", "load_n": "N"},
            "runs": [asdict(c) for c in curves]}
    atomic_write_bytes(out, buf.getvalue())
    atomic_write_text(data_path(out), json.dumps(data, indent=1))
    return out


def data_path(out: Path) -> Path:
    """Where the plotted numbers of image ``out`` go."""
    return out.with_suffix(".json")


def check_out(out: Path, overwrite: bool) -> None:
    """Refuse an --out that is not an image file name, or whose files exist, unless ``overwrite``
    and F.json beside it says this command wrote them."""
    if out.suffix.lower() not in FORMATS:
        raise InputError(f"--out {str(out)!r}: figure curve writes an image file; name it .png, .svg or .pdf")
    if out.is_dir():
        raise InputError(f"--out {str(out)!r} is a directory; figure curve writes one image file (e.g. curve.png)")
    if any(p.exists() and not p.is_dir() for p in out.parents):
        raise InputError(f"--out {str(out)!r}: {str(next(p for p in out.parents if p.exists()))!r} is not a "
                         "directory")
    held = [p for p in (out, data_path(out)) if p.exists() or p.is_symlink()]
    if not held:
        return
    if not overwrite:
        raise InputError(f"--out {str(out)!r}: {held[0]} exists; pass --overwrite to replace it")
    if not _written_here(out):
        raise InputError(f"--out {str(out)!r}: {held[0]} exists and was not written by {WRITER} (its "
                         f"{data_path(out).name} does not say so); --overwrite replaces only such a figure, "
                         "so choose another name")


def _written_here(out: Path) -> bool:
    """Whether F.json is this command's, naming F: then F and F.json are its to replace."""
    data = data_path(out)
    if data.is_symlink() or out.is_symlink() or not data.is_file():
        return False
    try:
        mark = json.loads(data.read_text())
    except (OSError, UnicodeDecodeError, ValueError):
        return False
    return isinstance(mark, dict) and mark.get("written_by") == WRITER and mark.get("image") == out.name


def run_curve_figure(runs: list, out: Path, region: Optional[str] = None, overwrite: bool = False) -> int:
    """The CLI's ``figure curve``: checks everything, then draws; prints what it wrote."""
    require_matplotlib()
    if not runs:
        raise InputError("figure curve needs at least one RUN_DIR (a warp-paper run's --out directory)")
    out = Path(out)
    check_out(out, overwrite)
    curves = [read_curve(Path(r), region) for r in runs]
    labels = [c.label for c in curves]
    for c in curves:  # the same scenario and mesh twice (another seed or material): tell them apart
        if labels.count(c.label) > 1:
            c.label = f"{c.label} ({Path(c.run).name})"
    plot_curves(curves, out)
    events = sum(len(c.events) for c in curves)
    print(f"load against displacement of {len(curves)} run(s), {events} fracture step(s) marked: {out} "
          f"(data: {data_path(out)})")
    return 0
