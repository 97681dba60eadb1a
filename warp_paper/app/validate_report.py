"""The report of ``warp-paper validate`` (docs/method.md section 22): validate.md (the table and
where each reference comes from), validate.json, and with matplotlib the plots: critical stress
against crack length with the Griffith curve, kink angle against beta with the MTS curve, critical
load against h.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ..files import atomic_write_text
from ..fracture.tipfield import mts_angle
from .validate import MATERIAL, REFERENCES, Row, W, centre_crack_factor, edge_crack_factor

__all__ = ["REPORT_FILES", "table", "rows_from_json", "write_report", "plot"]

REPORT_FILES = ("validate.md", "validate.json", "validate_griffith.png", "validate_kink.png", "validate_mesh.png")
"""The files a report writes."""


def _fmt(value: float) -> str:
    return f"{value:.4g}" if isinstance(value, (float, np.floating)) else str(value)


def table(rows: list) -> str:
    """The rows as a Markdown table."""
    lines = ["| case | mesh | h [mm] | parameter | measured | reference | error | tolerance | pass | notes |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        relative = r.unit in ("Pa", "load factor") and r.case != "dt" or r.case == "dt" and r.unit == "load factor"
        error = f"{100 * r.error:+.2f}%" if relative else f"{r.error:+.3g} {r.unit}".strip()
        tolerance = f"{100 * r.tolerance:g}%" if relative else f"{r.tolerance:g} {r.unit}".strip()
        lines.append(f"| {r.case} | {r.kind} | {1e3 * r.h:.2f} | {r.parameter} | {_fmt(r.measured)} | "
                     f"{_fmt(r.reference)} | {error} | {tolerance} | {'yes' if r.passed else 'NO'} | "
                     f"{_notes(r.detail)} |")
    return "\n".join(lines)


def _notes(detail: dict) -> str:
    """A row's details in words: whether the first fracture was at a tip, the realised cut, a / l."""
    out = []
    if "at_tip" in detail:
        out.append("at the tip" if detail["at_tip"] else "NOT at the tip")
    if "cut_angle" in detail:
        out.append(f"cut at {detail['cut_angle']:.1f} deg")
    if "a_over_l" in detail:
        out.append(f"a = {detail['a_over_l']:.1f} l")
    if "events" in detail:
        out.append(f"{detail['events']} events")
    if "first_fracture" in detail:
        out.append("first fracture " + " vs ".join(f"{x:.4g}" for x in detail["first_fracture"]))
    return ", ".join(out)


def rows_from_json(summary: dict) -> list:
    """The rows of a written validate.json (to render its table again)."""
    names = ("case", "kind", "h", "parameter", "measured", "reference", "error", "tolerance", "unit")
    return [Row(*(r[k] for k in names), {k: v for k, v in r.items() if k not in names + ("pass",)})
            for r in summary["rows"]]


def write_report(rows: list, out_dir: Path, quick: bool, seconds: float) -> dict:
    """validate.md (the table and the references), validate.json and, with matplotlib, the plots."""
    out_dir = Path(out_dir)
    passed = sum(r.passed for r in rows)
    length = (MATERIAL["toughness"] / MATERIAL["strength"]) ** 2 / (2 * math.pi)
    head = (f"# warp-paper validate{' --quick' if quick else ''}\n\n{passed} of {len(rows)} rows pass "
            f"({seconds:.0f} s). Plate W = {W} m, E = {MATERIAL['E']:g} Pa, nu = {MATERIAL['nu']}, "
            f"t = {MATERIAL['t']} m, strength {MATERIAL['strength']:g} Pa, toughness {MATERIAL['toughness']:g} "
            f"Pa m^0.5 (l = {1e3 * length:.2f} mm). h is the mean edge length.\n\n")
    sources = "\n".join(f"- {case}: {text}" for case, text in REFERENCES.items())
    atomic_write_text(out_dir / "validate.md", head + table(rows) + "\n\n## References\n\n" + sources + "\n")
    summary = {"quick": quick, "passed": passed, "rows": [r.as_dict() for r in rows], "references": REFERENCES,
               "material": MATERIAL, "seconds": seconds}
    atomic_write_text(out_dir / "validate.json", json.dumps(summary, indent=1, default=float))
    summary["plots"] = plot(rows, out_dir)
    return summary


def plot(rows: list, out_dir: Path) -> list:
    """validate_griffith.png, validate_kink.png, validate_mesh.png; [] without matplotlib."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return []
    written = []
    for name, draw in (("validate_griffith.png", _plot_griffith), ("validate_kink.png", _plot_kink),
                       ("validate_mesh.png", _plot_mesh)):
        fig = draw(plt, rows)
        if fig is not None:
            fig.savefig(Path(out_dir) / name, dpi=120, bbox_inches="tight")
            plt.close(fig)
            written.append(name)
    return written


def _plot_griffith(plt, rows):
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    panels = ((axes[0], "centre", lambda a: centre_crack_factor(2 * a / W), "centre slit, a = half length"),
              (axes[1], "edge", lambda a: edge_crack_factor(a / W), "edge slit, a = depth"))
    for ax, case, factor, label in panels:
        mine = [r for r in rows if r.case == case]
        if not mine:
            continue
        lo, hi = (0.015, 0.065) if case == "centre" else (0.03, 0.085)
        a = np.linspace(lo, hi, 100)
        ax.plot(a * 1e3, [MATERIAL["toughness"] / (math.sqrt(math.pi * x) * factor(x)) / 1e6 for x in a], "k-",
                label="K_Ic / (sqrt(pi a) F)")
        for kind, marker in (("polygon", "o"), ("equilateral", "s")):
            for h in sorted({round(r.h, 4) for r in mine if r.kind == kind}):
                pts = [r for r in mine if r.kind == kind and round(r.h, 4) == h]
                lengths = [float(r.parameter.split("=")[1]) * W * (0.5 if case == "centre" else 1) for r in pts]
                ax.plot(np.array(lengths) * 1e3, [r.measured / 1e6 for r in pts], marker, fillstyle="none",
                        label=f"{kind} h = {1e3 * h:.1f} mm")
        ax.set_xlabel("a [mm]")
        ax.set_ylabel("first-growth stress [MPa]")
        ax.set_title(label)
        ax.legend(fontsize=7)
    return fig


def _plot_kink(plt, rows):
    mine = [r for r in rows if r.case == "inclined"]
    if not mine:
        return None
    fig, ax = plt.subplots(figsize=(5, 4))
    b = np.radians(np.linspace(5, 90, 100))
    ax.plot(np.degrees(b), np.degrees(mts_angle(np.sin(b) ** 2, np.sin(b) * np.cos(b))), "k-", label="MTS")
    for h in sorted({round(r.h, 3) for r in mine}):
        pts = [r for r in mine if round(r.h, 3) == h]
        ax.plot([float(r.parameter.split("=")[1]) for r in pts], [r.measured for r in pts], "o", fillstyle="none",
                label=f"h = {1e3 * h:.1f} mm")
    ax.set_xlabel("beta: slit to load [deg]")
    ax.set_ylabel("kink angle [deg]")
    ax.legend(fontsize=7)
    return fig


def _plot_mesh(plt, rows):
    from matplotlib.ticker import NullFormatter, ScalarFormatter

    fig, ax = plt.subplots(figsize=(6, 4))
    styles = {"centre": "o", "edge": "s", "strip": "^", "pull-apart": "D"}
    for case, marker in styles.items():
        for kind in sorted({r.kind for r in rows if r.case == case}):
            pts = [r for r in rows if r.case == case and r.kind == kind]
            ax.plot([1e3 * r.h for r in pts], [1 + r.error for r in pts], marker, fillstyle="none",
                    label=f"{case}, {kind}")
    ax.axhspan(0.9, 1.1, color="0.92", label="goal: within 10%")
    ax.set_xscale("log")
    ax.set_xticks([1, 2, 5, 10, 20])
    ax.xaxis.set_major_formatter(ScalarFormatter())
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("h [mm]")
    ax.set_ylabel("critical load / reference")
    ax.legend(fontsize=7)
    return fig
