"""Fracture-mechanics benchmarks of the material criterion: ``warp-paper validate`` (docs/method.md
section 22). The report (table, plots) is :mod:`.validate_report`.

Every case is an elastic CST plate of width W = 0.2 m (E = 3 GPa, nu = 0.3, t = 0.1 mm, the presets'
strength and toughness), meshed by Triangle ("polygon") or as the equilateral lattice at h = W / n.
Where a reference assumes a long strip in uniform tension the plate is H = 2 W tall, pulled by a
uniform traction on both ends and held only against rigid motion (a pin at the bottom centre, an
x-roller at the top centre), so no support bends it. Crack lengths are those the mesh realises (a
lattice snaps slit ends to its nodes). Each row gives the measured value, its reference, the error
and whether it is within the goal's tolerance; REFERENCES says where every reference comes from.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..fracture.tipfield import find_tips, mts_angle
from ..mesh import Mesh, polygon_mesh
from ..model import Model
from ..simulation import RunConfig, Simulator
from .config import ScenarioConfig, apply_overrides, build, load_config
from .mesh_config import MeshConfig
from .regions import build_control

__all__ = ["MATERIAL", "REFERENCES", "TOLERANCE", "W", "H", "STRESS_UNIT", "Row", "run_validation",
           "centre_crack_factor", "edge_crack_factor", "free_strip", "roller_strip", "clamped_sheet",
           "first_fracture", "simulator", "mirrored_polygon_mesh", "inclined_rows", "dt_rows"]

W, H = 0.2, 0.4
MATERIAL = {"E": 3.0e9, "nu": 0.3, "t": 1.0e-4, "strength": 50.0e6, "toughness": 5.0e6}
STRESS_UNIT = 1.0e6
"""The traction [Pa] at load factor 1."""

REFERENCES = {
    "centre": "K_I = sigma sqrt(pi a) F(2a/W), F(x) = (1 - 0.025 x^2 + 0.06 x^4) sqrt(sec(pi x / 2)): Tada, "
              "Paris & Irwin, The Stress Analysis of Cracks Handbook (3rd ed., 2000), p. 2.1 (Feddersen's secant "
              "corrected by Tada; 0.1% for any x; a long strip in uniform tension)",
    "edge": "K_I = sigma sqrt(pi a) F(a/W), F(x) = sqrt(2 tan(pi x/2) / (pi x)) (0.752 + 2.02 x + "
            "0.37 (1 - sin(pi x/2))^3) / cos(pi x/2): Tada, Paris & Irwin (2000), the single-edge-cracked strip (0.5% "
            "for any x; a long strip in uniform tension, free of bending constraint)",
    "strip": "uniform uniaxial stress sigma = F / (W t), exact for CST on rollers; fails at the strength",
    "inclined": "maximum tangential stress (Erdogan & Sih 1963): theta = 2 atan((K_I - sqrt(K_I^2 + 8 K_II^2)) / "
                "(4 K_II)) with K_I = sigma sqrt(pi a) sin^2 b, K_II = sigma sqrt(pi a) sin b cos b (a slit at b to "
                "the load in an infinite plate)",
    "pull-apart": "the same load at every resolution: the finest grid's first-fracture load",
    "symmetry": "mirror symmetry: after every step the crack nodes and their mirror images within one element (h); "
                "the lattice, and a Triangle mesh of the left half joined to its mirror image",
    "cracks": "one crack per growing tip",
    "dt": "the run at dt: the failure load and the crack path at dt / 2",
    "path": "the finest mesh's crack path, within two coarse elements",
}

TOLERANCE = {"centre": 0.10, "edge": 0.10, "strip": 0.10, "inclined": 5.0, "pull-apart": 0.10, "symmetry": 1.0,
             "cracks": 0, "dt": 0.02, "dt-path": 1.0, "path": 2.0}


@dataclass
class Row:
    """One measurement: case, mesh kind, h [m], the measured value, its reference, error, pass."""

    case: str
    kind: str
    h: float
    parameter: str
    measured: float
    reference: float
    error: float
    tolerance: float
    unit: str = ""
    detail: dict = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        return bool(abs(self.error) <= self.tolerance)

    def as_dict(self) -> dict:
        return {"case": self.case, "kind": self.kind, "h": self.h, "parameter": self.parameter,
                "measured": self.measured, "reference": self.reference, "error": self.error,
                "tolerance": self.tolerance, "unit": self.unit, "pass": self.passed, **self.detail}


def centre_crack_factor(x: float) -> float:
    """F(2a/W) of a centre crack in a long strip (REFERENCES['centre'])."""
    return (1.0 - 0.025 * x * x + 0.06 * x ** 4) * math.sqrt(1.0 / math.cos(math.pi * x / 2.0))


def edge_crack_factor(x: float) -> float:
    """F(a/W) of a single edge crack in a long strip (REFERENCES['edge'])."""
    b = math.pi * x / 2.0
    return math.sqrt(math.tan(b) / b) * (0.752 + 2.02 * x + 0.37 * (1.0 - math.sin(b)) ** 3) / math.cos(b)


# -- scenes ------------------------------------------------------------------------------------

def _mesh_body(kind: str, n: int, height: float, slits=()) -> dict:
    h = W / n
    if kind == "polygon":
        return {"kind": "polygon", "outline": [[0, 0], [W, 0], [W, height], [0, height]], "edge_length": h,
                "slits": [list(map(list, s)) for s in slits]}
    return {"kind": "equilateral", "width": W, "height": height, "edge_length": h,
            "slits": [list(map(list, s)) for s in slits]}


def build_mesh(body: dict) -> Mesh:
    """The mesh of a [mesh] table."""
    return MeshConfig.from_table(body).build(RunConfig().max_nodes)


def lattice_row(n: int, y: float, height: float = H) -> float:
    """The y of the equilateral lattice's row nearest ``y`` (its rows as mesh.equilateral_mesh lays them)."""
    ny = max(1, int(round(height / (W / n * math.sqrt(3) / 2))))
    return round(y / (height / ny)) * height / ny


def _nearest(position: np.ndarray, point) -> int:
    return int(np.argmin(np.linalg.norm(position - np.asarray(point), axis=1)))


def free_strip(kind: str, n: int, slits=(), run=None) -> dict:
    """A W x H plate pulled on both ends by STRESS_UNIT per load factor, held only against rigid
    motion."""
    mesh = _mesh_body(kind, n, H, slits)
    position = build_mesh(mesh).node_position
    pin, roller = _nearest(position, (W / 2, 0.0)), _nearest(position, (W / 2, H))
    force = STRESS_UNIT * W * MATERIAL["t"]
    return {"mesh": mesh, "material": dict(MATERIAL),
            "boundary": {"fixed": [{"nodes": [pin]}, {"nodes": [roller], "dofs": "x"}]},
            "load": {"loads": [{"edge": "top", "total_force": [0.0, force]},
                               {"edge": "bottom", "total_force": [0.0, -force]}], "rate": 1.0},
            "run": {"mode": "elastic", "element": "cst", "criterion": "material", **(run or {})}}


def roller_strip(kind: str, n: int, run=None) -> dict:
    """The un-notched plate on y-rollers along its bottom (the bottom-left corner pinned in x too),
    pulled by a uniform traction on its top."""
    mesh = _mesh_body(kind, n, H)
    force = STRESS_UNIT * W * MATERIAL["t"]
    return {"mesh": mesh, "material": dict(MATERIAL),
            "boundary": {"fixed": [{"edge": "bottom", "dofs": "y"}, {"box": [0, 0, 0, 0], "dofs": "x"}]},
            "load": {"loads": [{"edge": "top", "total_force": [0.0, force]}], "rate": 1.0},
            "run": {"mode": "elastic", "element": "cst", "criterion": "material", **(run or {})}}


def clamped_sheet(kind: str, n: int, slits, height: float = H, run=None) -> dict:
    """A W x height sheet clamped along its bottom and pulled up by a uniform traction on its top
    (the presets' set-up): it stays held once torn through."""
    force = STRESS_UNIT * W * MATERIAL["t"]
    return {"mesh": _mesh_body(kind, n, height, slits), "material": dict(MATERIAL),
            "boundary": {"fixed": [{"edge": "bottom"}]},
            "load": {"loads": [{"edge": "top", "total_force": [0.0, force]}], "rate": 1.0},
            "run": {"mode": "elastic", "element": "cst", "criterion": "material", **(run or {})}}


def first_fracture(config: dict):
    """(the first event, the tips, its record, the simulator) of a scene loaded in one step to a
    load factor well past its failure: under equilibrium propagation events record the load at
    which they happened."""
    config = dict(config, run=dict(config["run"], dt=400.0, equilibrium_cap=1, propagation="equilibrium"))
    sim = build("validate", config).simulator()
    tips = find_tips(sim.model.node_rest_position, sim.model.tri_nodes)
    record = sim.step()
    if not record.events:
        raise RuntimeError("validate: the scene did not fracture by load factor 400")
    return record.events[0], tips, record, sim


def _mesh_size(config: dict) -> float:
    """The mean edge length [m] of a scene's mesh."""
    m = build_mesh(config["mesh"])
    e = m.tri_nodes
    return float(np.linalg.norm(m.node_position[e] - m.node_position[np.roll(e, 1, axis=1)], axis=2).mean())


def simulator(config: dict, mesh=None):
    """The Simulator of a scene, on ``mesh`` (a :class:`~warp_paper.mesh.Mesh`) when given."""
    if mesh is None:
        return build("validate", config).simulator()
    settings = ScenarioConfig.from_dict(config)
    return Simulator(Model.from_mesh(mesh, settings.material), build_control(settings.boundary, settings.load, mesh),
                     settings.run, settings.solver)


# -- cases -------------------------------------------------------------------------------------

def centre_rows(kinds, sizes, ratios, run=None) -> list:
    """First growth of a centre slit against K_Ic."""
    rows = []
    for kind in kinds:
        for n in sizes:
            y = H / 2 if kind == "polygon" else lattice_row(n, H / 2)
            for x in ratios:
                a = x * W / 2
                config = free_strip(kind, n, [[[W / 2 - a, y], [W / 2 + a, y]]], run)
                event, tips, _, sim = first_fracture(config)
                ends = sim.model.node_rest_position[tips.node, 0]
                a = 0.5 * (ends.max() - ends.min())
                reference = MATERIAL["toughness"] / (math.sqrt(math.pi * a) * centre_crack_factor(2 * a / W))
                rows.append(_load_row("centre", kind, config, f"2a/W={2 * a / W:.3f}", event, reference, tips, a))
    return rows


def edge_rows(kinds, sizes, ratios, run=None) -> list:
    """First growth of an edge slit against K_Ic."""
    rows = []
    for kind in kinds:
        for n in sizes:
            y = H / 2 if kind == "polygon" else lattice_row(n, H / 2)
            for x in ratios:
                config = free_strip(kind, n, [[[0.0, y], [x * W, y]]], run)
                event, tips, _, sim = first_fracture(config)
                a = float(sim.model.node_rest_position[tips.node[0], 0])
                reference = MATERIAL["toughness"] / (math.sqrt(math.pi * a) * edge_crack_factor(a / W))
                rows.append(_load_row("edge", kind, config, f"a/W={a / W:.3f}", event, reference, tips, a))
    return rows


def _load_row(case, kind, config, parameter, event, reference, tips, a) -> Row:
    measured = event.load_factor * STRESS_UNIT
    length = (MATERIAL["toughness"] / MATERIAL["strength"]) ** 2 / (2 * math.pi)
    return Row(case, kind, _mesh_size(config), parameter, measured, reference, measured / reference - 1.0,
               TOLERANCE[case], "Pa", {"at_tip": bool(np.isin(event.node, tips.node)), "a_over_l": a / length})


def strip_rows(kinds, sizes, run=None) -> list:
    """The un-notched strip on rollers against the strength."""
    rows = []
    for kind in kinds:
        for n in sizes:
            config = roller_strip(kind, n, run)
            event, _, _, _ = first_fracture(config)
            measured = event.load_factor * STRESS_UNIT
            rows.append(Row("strip", kind, _mesh_size(config), "uniaxial", measured, MATERIAL["strength"],
                            measured / MATERIAL["strength"] - 1.0, TOLERANCE["strip"], "Pa"))
    return rows


def inclined_rows(sizes, betas, half_length: float = 0.02, run=None) -> list:
    """The growth direction of an inclined centre slit against the MTS angle (Triangle meshes)."""
    rows = []
    for n in sizes:
        for beta in betas:
            b = math.radians(beta)
            d = np.array([math.sin(b), math.cos(b)]) * half_length
            c = np.array([W / 2, H / 2])
            config = free_strip("polygon", n, [[list(c - d), list(c + d)]], run)
            event, tips, _, sim = first_fracture(config)
            at = np.flatnonzero(tips.node == event.node)
            axis = tips.axis[at[0]] if at.size else d / np.linalg.norm(d)
            grow = np.array([-event.normal[1], event.normal[0]])
            measured = _line_angle(axis, grow)
            reference = math.degrees(float(mts_angle(math.sin(b) ** 2, math.sin(b) * math.cos(b))))
            cut = _cut_angle(sim, event, axis)
            rows.append(Row("inclined", "polygon", _mesh_size(config), f"beta={beta}", measured, reference,
                            measured - reference, TOLERANCE["inclined"], "deg",
                            {"at_tip": bool(at.size), "cut_angle": cut}))
    return rows


def _line_angle(axis, direction) -> float:
    """The angle [deg] of the line along ``direction`` from ``axis``, in (-90, 90]: a crack line
    has no sign (the separation tensor's normal is defined up to it)."""
    angle = math.degrees(math.atan2(axis[0] * direction[1] - axis[1] * direction[0], axis @ direction))
    return (angle + 90.0) % 180.0 - 90.0 if abs(angle) > 90.0 else angle


def _cut_angle(sim, event, axis) -> float:
    """The angle [deg] from ``axis`` of the crack edge the event's rebuild made at its node."""
    crack = sim.model.crack_edges
    pos = sim.model.node_rest_position
    tip = pos[event.node]
    mine = np.flatnonzero(crack.crack == event.crack)
    ends = pos[crack.nodes[mine].reshape(-1)]
    far = ends[np.argmax(np.linalg.norm(ends - tip, axis=1))] - tip
    return _line_angle(axis, far)


def pull_apart_rows(grids, run=None) -> list:
    """The pull-apart preset's first-fracture load on grids of increasing resolution."""
    loads, sizes = [], []
    for grid in grids:
        name, config = load_config("pull-apart")
        config = apply_overrides(config, [f"mesh.grid={grid}"])
        config["run"].update(run or {})
        event, _, _, _ = first_fracture(config)
        loads.append(event.load_factor)
        sizes.append(_mesh_size(config))
    reference = loads[-1]
    return [Row("pull-apart", "grid", h, f"grid={g}", lam, reference, lam / reference - 1.0, TOLERANCE["pull-apart"],
                "load factor") for g, h, lam in zip(grids, sizes, loads)]


def tear(sim, max_steps: int, min_events: int = 10 ** 9, symmetry=None) -> dict:
    """Step ``sim`` until it separates, ``min_events`` fractures have happened or ``max_steps``;
    returns the events, steps, and with ``symmetry`` = (x_mirror, h) the largest mirror asymmetry
    of the crack nodes after any step, in units of h."""
    worst, records = 0.0, 0
    for _ in range(max_steps):
        sim.step()
        records += 1
        if symmetry is not None:
            worst = max(worst, _asymmetry(sim.model, *symmetry))
        if sim.piece_count() > 1 or len(sim.events) >= min_events:
            break
    return {"events": [e for _, e in sim.events], "steps": records, "asymmetry": worst,
            "cracks": len(set(sim.model.crack_edges.crack.tolist())), "pieces": sim.piece_count()}


def crack_points(model) -> np.ndarray:
    """(P, 2) rest positions of the nodes on crack edges [m]."""
    return model.node_rest_position[np.unique(model.crack_edges.nodes.reshape(-1))]


def _asymmetry(model, x_mirror: float, h: float) -> float:
    points = crack_points(model)
    if points.size == 0:
        return 0.0
    mirrored = points * [-1.0, 1.0] + [2.0 * x_mirror, 0.0]
    return _hausdorff(points, mirrored) / h


def _hausdorff(a: np.ndarray, b: np.ndarray) -> float:
    """The symmetric Hausdorff distance between two point sets [m] (inf when one is empty)."""
    if a.size == 0 or b.size == 0:
        return 0.0 if a.size == b.size else math.inf
    d = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)
    return float(max(d.min(axis=1).max(), d.min(axis=0).max()))


def mirrored_polygon_mesh(n: int, half_slit: float, height: float = H):
    """A Triangle mesh of the W x height plate with a centre slit of half-length ``half_slit`` at
    mid-height, mirror-symmetric about x = W / 2: its left half meshed, reflected and joined."""
    y = height / 2
    left = polygon_mesh([[0, 0], [W / 2, 0], [W / 2, height], [0, height]], W / n,
                        slits=[[[W / 2 - half_slit, y], [W / 2, y]]])
    p, t = left.node_position, left.tri_nodes
    seam = np.abs(p[:, 0] - W / 2) < 1e-9 * W
    image = np.where(seam, np.arange(len(p)), len(p) + np.arange(len(p)))  # a seam node is its own image
    mirrored = np.column_stack([W - p[:, 0], p[:, 1]])
    position = np.concatenate([p, mirrored])
    tri = np.concatenate([t, image[t][:, [0, 2, 1]]])  # a reflection reverses the orientation
    used = np.unique(tri)
    renumber = np.full(len(position), -1)
    renumber[used] = np.arange(used.size)
    return Mesh(position[used], renumber[tri])


def symmetry_rows(sizes) -> list:
    """A symmetric centre slit on mirror-symmetric meshes (the lattice and a mirrored Triangle mesh)
    grows mirror-symmetrically; the crack count equals its two growing tips."""
    rows = []
    for kind in ("equilateral", "polygon"):
        for n in sizes:
            y = H / 2 if kind == "polygon" else lattice_row(n, H / 2)
            a = 0.1 * W
            config = clamped_sheet(kind, n, [[[W / 2 - a, y], [W / 2 + a, y]]], run={"dt": 2.0, "equilibrium_cap": 2})
            mesh = mirrored_polygon_mesh(n, a) if kind == "polygon" else None
            sim = simulator(config, mesh)
            h = float(np.mean(_edge_lengths(sim.model)))
            result = tear(sim, 400, symmetry=(W / 2, h))
            rows.append(Row("symmetry", kind, h, "2a/W=0.2", result["asymmetry"], 0.0, result["asymmetry"],
                            TOLERANCE["symmetry"], "h", {"events": len(result["events"]), "steps": result["steps"]}))
            rows.append(Row("cracks", kind, h, "centre slit, full tear", result["cracks"], 2, result["cracks"] - 2,
                            TOLERANCE["cracks"], "", {"events": len(result["events"])}))
    return rows


def _edge_lengths(model) -> np.ndarray:
    t = model.tri_nodes
    return np.linalg.norm(model.node_rest_position[t] - model.node_rest_position[np.roll(t, 1, axis=1)], axis=2)


def stray_rows(sizes, events: int = 20, run=None) -> list:
    """Crack count of a 20-event tear from a centre and an edge slit on Triangle meshes."""
    rows = []
    for n in sizes:
        slits = (("centre slit", [[0.08, 0.1], [0.12, 0.1]], 2), ("edge slit", [[0.0, 0.1], [0.04, 0.1]], 1))
        for name, slit, tips in slits:
            config = clamped_sheet("polygon", n, [slit], height=0.2, run={"dt": 2.0, **(run or {})})
            sim = simulator(config)
            result = tear(sim, 200, min_events=events)
            rows.append(Row("cracks", "polygon", _mesh_size(config), f"{name}, {len(result['events'])} events",
                            result["cracks"], tips, result["cracks"] - tips, TOLERANCE["cracks"], "",
                            {"events": len(result["events"])}))
    return rows


def _edge_notch(n: int, dt: float) -> dict:
    return clamped_sheet("polygon", n, [[[0.0, 0.1], [0.04, 0.1]]], height=0.2, run={"dt": dt})


def dt_rows(n: int, dt: float = 1.0) -> list:
    """Halving run.dt: the failure load (the load at separation) and the crack path."""
    runs = []
    for step in (dt, dt / 2):
        sim = simulator(_edge_notch(n, step))
        runs.append((tear(sim, 400), crack_points(sim.model)))
    h = W / n
    load = [r["events"][-1].load_factor for r, _ in runs]
    first = [r["events"][0].load_factor for r, _ in runs]
    path = _hausdorff(runs[0][1], runs[1][1]) / h
    return [Row("dt", "polygon", h, f"separation load, dt={dt:g} vs {dt / 2:g}", load[1], load[0],
                load[1] / load[0] - 1,
                TOLERANCE["dt"], "load factor", {"first_fracture": first}),
            Row("dt", "polygon", h, "crack path", path, 0.0, path, TOLERANCE["dt-path"], "h")]


def path_rows(sizes) -> list:
    """The edge-notch crack path on several resolutions against the finest, in coarse elements."""
    paths = []
    for n in sizes:
        sim = simulator(_edge_notch(n, 2.0))
        tear(sim, 400)
        paths.append(crack_points(sim.model))
    coarse = W / sizes[0]
    return [Row("path", "polygon", W / n, f"n={n} vs n={sizes[-1]}", _hausdorff(p, paths[-1]) / coarse, 0.0,
                _hausdorff(p, paths[-1]) / coarse, TOLERANCE["path"], "coarse h") for n, p in zip(sizes[:-1], paths)]


# -- the sets, the report ------------------------------------------------------------------------

KINDS = ("polygon", "equilateral")
FULL = {"sizes": (12, 24, 50, 100), "paths": (12, 24, 50), "grids": (24, 48, 96, 192), "dt": 24}
QUICK = {"sizes": (12,), "paths": (12, 24), "grids": (24, 48), "dt": 12}


def run_validation(quick: bool = False, progress=None) -> list:
    """Every benchmark of the quick or the full set, as rows (see :class:`Row`)."""
    s = QUICK if quick else FULL
    centre = (0.2, 0.6) if quick else (0.2, 0.4, 0.6)
    edge = (0.3,) if quick else (0.2, 0.3, 0.4)
    betas = (45,) if quick else (30, 45, 60)
    symmetric = s["sizes"][:3]
    cases = [("centre slit", centre_rows, (KINDS, s["sizes"], centre)),
             ("edge slit", edge_rows, (KINDS[:1] if quick else KINDS, s["sizes"], edge)),
             ("strip", strip_rows, (KINDS, s["sizes"])),
             ("inclined slit", inclined_rows, (s["sizes"], betas)),
             ("symmetric growth", symmetry_rows, (symmetric,)),
             ("stray branches", stray_rows, (symmetric,)),
             ("step size", dt_rows, (s["dt"],)),
             ("mesh path", path_rows, (s["paths"],)),
             ("pull-apart", pull_apart_rows, (s["grids"],))]
    rows = []
    for name, case, args in cases:
        start = time.perf_counter()
        found = case(*args)
        rows.extend(found)
        if progress is not None:
            progress(name, found, time.perf_counter() - start)
    return rows
