"""``warp-paper figure NAME --out DIR``: the paper's texture figures (PAPER.md section 8)."""

from __future__ import annotations

import json
from pathlib import Path

from .figures import figure_mesh_independence, figure_noise, straight_tear

__all__ = ["run_figure"]


def run_figure(name: str, out_dir: Path) -> int:
    """Render figure ``name`` ('noise' or 'mesh-independence') into ``out_dir``; prints the files."""
    out_dir = Path(out_dir)
    if name == "noise":
        written = figure_noise(out_dir)
        print("\n".join(str(p) for p in written))
        return 0
    # The same diagonal tear, bent so the coarse crack is visibly polygonal, on 8 x 8 and 24 x 24 grids.
    coarse = straight_tear(8, (0.0, 0.0), (1.0, 1.0), opening=0.08, warp=0.06)
    fine = straight_tear(24, (0.0, 0.0), (1.0, 1.0), opening=0.08, warp=0.06)
    metrics = figure_mesh_independence(out_dir, coarse, fine)
    (out_dir / "roughness.json").write_text(json.dumps(metrics, indent=1, default=float))
    print(json.dumps(metrics, indent=1, default=float))
    print(f"figure written to {out_dir}")
    return 0
