"""The paper's scene (its Fig. 1(b): bottom fixed, marked top nodes pulled apart) torn under the
paper's own criterion and under the material criterion: events, cracks and pieces, and a map of
each run's cracks in rest coordinates, one colour per crack id (docs/method.md section 15).

    python bench/paper_scene.py [--results bench/results]

It writes into DIR/paper_scene/ (--results DIR, default ./bench-results) and removes nothing.
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.common import add_results_option  # noqa: E402
from warp_paper.app.config import build, load_config  # noqa: E402
from warp_paper.mesh.topology import boundary_half_edges  # noqa: E402


def scenes() -> dict:
    """name -> config: the preset, and the same scene under the material criterion on its grid and
    on a Triangle mesh of the same edge length."""
    _, paper = load_config("paper-fig1b")
    material = copy.deepcopy(paper)
    material["material"].update(strength=5.0e7, toughness=5.0e6)
    material["run"].update(mode="elastic", element="cst", criterion="material", dt=0.5, steps=200)
    triangle = copy.deepcopy(material)
    triangle["mesh"] = {"kind": "polygon", "outline": [[0, 0], [0.2, 0], [0.2, 0.2], [0, 0.2]], "edge_length": 0.0087}
    return {"paper criterion, grid 24 (the preset)": paper, "material criterion, grid 24": material,
            "material criterion, Triangle mesh h = 8.7 mm": triangle}


def run(name: str, config: dict, out: Path) -> dict:
    scenario = build("paper-fig1b", config)
    sim = scenario.simulator()
    records = sim.run(scenario.steps, until="separated")
    events = [e for _, e in sim.events]
    cracks = sorted(set(sim.model.crack_edges.crack.tolist()))
    image = name.split(" (")[0].replace(", ", "-").replace(" ", "_").replace("=", "").replace(".", "") + ".png"
    draw(sim.model, name, out / image)
    return {"steps": len(records), "events": len(events), "cracks": len(cracks), "pieces": sim.piece_count(),
            "map": image}


def draw(model, title: str, path: Path) -> None:
    """The sheet's outline and its crack edges in rest coordinates, a colour per crack."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pos = model.node_rest_position
    fig, ax = plt.subplots(figsize=(4, 4))
    u, w = boundary_half_edges(model.tri_nodes)
    ax.plot(np.stack([pos[u, 0], pos[w, 0]]), np.stack([pos[u, 1], pos[w, 1]]), color="0.7", lw=0.5)
    crack = model.crack_edges
    colours = plt.get_cmap("tab10")
    for k, c in enumerate(sorted(set(crack.crack.tolist()))):
        edges = crack.nodes[crack.crack == c]
        xs = np.stack([pos[edges[:, 0], 0], pos[edges[:, 1], 0]])
        ys = np.stack([pos[edges[:, 0], 1], pos[edges[:, 1], 1]])
        ax.plot(xs, ys, color=colours(k % 10), lw=1.5)
    ax.set_aspect("equal")
    ax.set_title(f"{title}\n{len(set(crack.crack.tolist()))} crack ids", fontsize=8)
    ax.set_axis_off()
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_results_option(parser)
    args = parser.parse_args(argv)
    args.out = args.results / "paper_scene"
    args.out.mkdir(parents=True, exist_ok=True)
    rows = {name: run(name, config, args.out) for name, config in scenes().items()}
    lines = ["# The paper's scene torn to separation", "", "`python bench/paper_scene.py`", "",
             "| run | steps | events | cracks | pieces | crack map |", "| --- | --- | --- | --- | --- | --- |"]
    lines += [f"| {n} | {r['steps']} | {r['events']} | {r['cracks']} | {r['pieces']} | {r['map']} |"
              for n, r in rows.items()]
    (args.out / "README.md").write_text("\n".join(lines) + "\n")
    (args.out / "paper_scene.json").write_text(json.dumps(rows, indent=1))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
