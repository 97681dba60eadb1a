"""The fracture benchmarks of ``warp-paper validate`` under the paper's and the scaled criteria:
the baseline the material criterion is measured against (docs/method.md section 22).

The paper and scaled criteria have no toughness in Pa m^0.5, so their first-growth stress is
compared across meshes (its spread), not with K_Ic; their directions come from the separation
tensor. Each scene runs under equilibrium propagation so that its first event records the load at
which it happened (every criterion's score is proportional to the load; docs/method.md section 22).

    python bench/validate_baseline.py [--quick] [--results bench/results]

It writes validate_baseline.md and .json into --results (default ./bench-results) and removes
nothing.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.common import add_results_option  # noqa: E402
from warp_paper.app import validate as v  # noqa: E402
from warp_paper.app.validate_report import table  # noqa: E402


def run(criterion: str, quick: bool) -> list:
    sizes = (12, 24) if quick else (12, 24, 50, 100)
    extra = {"criterion": criterion}
    rows = []
    rows += v.centre_rows(("polygon", "equilateral"), sizes, (0.2, 0.6), extra)
    rows += v.strip_rows(("polygon",), sizes, extra)
    rows += v.inclined_rows(sizes, (30, 45, 60), run=extra)
    rows += v.stray_rows(sizes[:3], run=dict(extra, propagation="step"))
    rows += v.pull_apart_rows((24, 48, 96) if quick else (24, 48, 96, 192), run=extra)
    return rows


def spread(rows: list) -> dict:
    """max / min - 1 of the first-growth stress over the meshes, per case, kind and parameter."""
    out = {}
    for r in rows:
        if r.unit in ("Pa", "load factor"):
            out.setdefault(f"{r.case} {r.kind} {r.parameter}", []).append(r.measured)
    return {k: max(x) / min(x) - 1.0 for k, x in out.items() if len(x) > 1}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    add_results_option(parser)
    args = parser.parse_args(argv)
    lines = ["# Fracture benchmarks under the paper and scaled criteria (the baseline)", "",
             "`python bench/validate_baseline.py" + (" --quick" if args.quick else "") + "`; the material criterion's "
             "table is `warp-paper validate`. measured: first-growth stress [Pa] (load factor for pull-apart), "
             "kink angle [deg], crack count. The reference and error columns apply to the material criterion's "
             "inputs (K_Ic, strength), which these criteria do not take: read the spread across meshes.", ""]
    results = {}
    for criterion in ("scaled", "paper"):
        rows = run(criterion, args.quick)
        results[criterion] = {"rows": [r.as_dict() for r in rows], "spread": spread(rows)}
        lines += [f"## criterion = {criterion}", "", table(rows), "", "Spread across meshes (max / min - 1):", ""]
        lines += [f"- {k}: {100 * x:.1f}%" for k, x in results[criterion]["spread"].items()] + [""]
    args.results.mkdir(parents=True, exist_ok=True)
    (args.results / "validate_baseline.md").write_text("\n".join(lines))
    (args.results / "validate_baseline.json").write_text(json.dumps(results, indent=1, default=float))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
