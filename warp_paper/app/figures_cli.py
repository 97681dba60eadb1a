"""``warp-paper figure NAME --out DIR``: the paper's texture figures (docs/method.md section 8).

A figure writes only its own files into DIR, so one directory may hold several figures; where its
own files are already there it refuses (exit 2) unless --overwrite, which replaces those files
and touches nothing else.
"""

from __future__ import annotations

import json
from pathlib import Path

from ..errors import InputError
from ..files import atomic_write_text
from ..texture.figures import PRESCRIBED_CUT_FILES, figure_noise, figure_prescribed_cut, noise_files, straight_tear

__all__ = ["FIGURES", "ALIASES", "figure_files", "run_figure"]

FIGURES = ("noise", "prescribed-cut")
ALIASES = {"mesh-independence": "prescribed-cut"}
"""Former names still accepted."""

CUT_GRIDS = (8, 24)
"""The prescribed cut's coarse and fine grids (nodes per side)."""

METRICS_FILE = "prescribed_cut.json"


def figure_files(name: str) -> list:
    """The file names figure ``name`` writes into its directory."""
    name = ALIASES.get(name, name)
    return noise_files() if name == "noise" else [*PRESCRIBED_CUT_FILES, METRICS_FILE]


def check_out_dir(out_dir: Path, names: list, overwrite: bool) -> None:
    """Refuse an --out that is not a directory, or one holding any of ``names`` without
    ``overwrite``; other files there do not matter (they are left alone)."""
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(f"--out {str(out_dir)!r} exists and is not a directory")
    held = [n for n in names if (out_dir / n).exists()]
    if held and not overwrite:
        more = f" and {len(held) - 1} more of this figure's files" if len(held) > 1 else ""
        raise InputError(f"--out {str(out_dir)!r} already holds {held[0]}{more}; pass --overwrite to replace "
                         "them (other files there are kept)")


def run_figure(name: str, out_dir: Path, overwrite: bool = False) -> int:
    """Render figure ``name`` (see :data:`FIGURES`, :data:`ALIASES`) into ``out_dir``; prints
    what it wrote."""
    name, out_dir = ALIASES.get(name, name), Path(out_dir)
    check_out_dir(out_dir, figure_files(name), overwrite)
    if name == "noise":
        written = figure_noise(out_dir)
        print(f"noise comparison (the paper's Figs. 11-12): {len(written)} images in {out_dir}/, "
              f"all panels in {written[-1].name}")
        print("\n".join(str(p) for p in written))
        return 0
    # One diagonal cut, bent so the coarse crack is visibly polygonal, on a coarse and a fine grid.
    coarse, fine = (straight_tear(n, (0.0, 0.0), (1.0, 1.0), opening=0.08, warp=0.06) for n in CUT_GRIDS)
    metrics = figure_prescribed_cut(out_dir, coarse, fine)
    atomic_write_text(out_dir / METRICS_FILE, json.dumps(metrics, indent=1, default=float))
    print(_summary(metrics, out_dir))
    return 0


def _summary(metrics: dict, out_dir: Path) -> str:
    """A few lines on the prescribed-cut figure: what it is, its roughness on both meshes, its files."""
    c, f = metrics["coarse"], metrics["fine"]
    (n0, n1) = CUT_GRIDS
    return "\n".join([
        f"a prescribed cut (drawn, not simulated) rendered from a coarse {n0} x {n0} and a fine {n1} x {n1} grid "
        f"({c['triangles']} and {f['triangles']} triangles): {metrics['image']}",
        f"torn-edge roughness, coarse against fine: rms {1e3 * c['rms']:.2f} against {1e3 * f['rms']:.2f} mm "
        f"({100 * metrics['rms_rel_diff']:.1f}% apart), spectral slope {c['slope']:.2f} against {f['slope']:.2f} "
        f"({100 * metrics['slope_rel_diff']:.1f}% apart)",
        f"metrics: {out_dir / METRICS_FILE}",
    ])
