"""The CPU linear solvers side by side on the systems real steps produce.

Each set of systems is recorded from a run: the paper's scene (paper-fig1b, paper mode) on grids
24, 50, 100 and 317, and the edge-notch preset (elastic mode) at about 2e4 and 2e5 triangles.
A few steps out of the toughness's reach come first (untorn), then the toughness is set to 0.9 of
the largest separation value so that the sheet tears every step (torn). Every candidate replays a
set from its start with a fresh solver, in rounds (candidates interleaved, the machine being
shared); each system's time is the median over rounds, and the table gives the median over the
torn and the untorn systems (the first system, a cold factorization for all, apart). Systems of
50000 DOFs or more get a matrix-free product as the step gives them (CSC products here, prepared
outside the timing, as the step's kernel needs no preparation). Every answer's relative residual
is checked against the stated tolerance.

A second table times CHOLMOD's two numeric factorizations (simplicial, supernodal) and a rank-20
update on each set's last system: the crossover behind the sksparse_simplicial_below option.

    python bench/bench_solvers.py [--quick] [--sets paper24,elastic2e4] [--rounds 3]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench.common import add_results_option, machine, print_table, write_results  # noqa: E402

SETS = {  # name -> (preset, overrides, untorn steps, torn steps)
    "paper24": ("paper-fig1b", ["mesh.grid=24"], 4, 30),
    "paper50": ("paper-fig1b", ["mesh.grid=50"], 4, 20),
    "paper100": ("paper-fig1b", ["mesh.grid=100"], 4, 20),
    "paper317": ("paper-fig1b", ["mesh.grid=317"], 3, 10),
    "elastic2e4": ("edge-notch", ["mesh.edge_length=0.00215"], 4, 20),
    "elastic2e5": ("edge-notch", ["mesh.edge_length=0.00068"], 3, 10),
}
MATRIX_FREE_ABOVE = 50000  # as warp_paper.solvers.cholmod
RTOL = 1e-10  # the stated tolerance of the CG candidates (relative residual)
SLOW_LIMIT = {"cholespy-fresh": 6, "sksparse-direct": 6, "pardiso-direct": 6, "scipy-spsolve": 2, "scipy-splu": 2}
"""At 1e5 DOFs or more, these (whose cost does not depend on a factor's age) replay only so many
systems of each kind."""


def candidates() -> dict:
    """name -> a factory of a fresh solver (pardiso-direct only where pypardiso is installed)."""
    import importlib.util

    from bench.solver_candidates import PardisoDirect, SksparseDirect, SuperLUDirect
    from warp_paper.solvers import CholmodSolver, CholmodUpdateSolver, ScipySolver, SolverConfig

    cpu = _cpu()
    table = {"sksparse-update": lambda: CholmodUpdateSolver(cpu),
             "cholespy-now": lambda: CholmodSolver(cpu),
             "cholespy-pcg": lambda: CholmodSolver(cpu, SolverConfig(cholmod_refactor_after_rebuild_below=0)),
             "cholespy-fresh": lambda: CholmodSolver(cpu, SolverConfig(cholmod_refactor_below=1 << 40)),
             "sksparse-direct": SksparseDirect, "pardiso-direct": PardisoDirect,
             "scipy-spsolve": lambda: ScipySolver(cpu), "scipy-splu": SuperLUDirect}
    if importlib.util.find_spec("pypardiso") is None:
        print("  pardiso-direct left out: pypardiso is not installed", file=sys.stderr)
        del table["pardiso-direct"]
    return table


def _cpu():
    from warp_paper.fem.device import resolve_device

    return resolve_device("cpu")


class _Recorder:
    """Keeps each system the step solves (frozen: a copy of the pattern, the values and the
    right-hand side, the nodes a rebuild touched since the last one), solving it with ``inner``."""

    name = "recorder"

    def __init__(self, inner):
        self.inner, self.stats, self.systems, self.touched = inner, inner.stats, [], None

    def notify_topology_changed(self, node_map, touched_nodes) -> None:
        self.touched = np.array(touched_nodes) if self.touched is None else np.union1d(self.touched, touched_nodes)
        self.inner.notify_topology_changed(node_map, touched_nodes)

    def solve(self, system):
        from warp_paper.fem.pattern import StiffnessPattern

        p = system.pattern
        frozen = StiffnessPattern(p.node_count, p.dof_free.copy(), p.free_count, p.rows.copy(), p.cols.copy())
        previous = self.systems[-1]["pattern"] if self.systems else None
        if previous is not None and _same_pattern(previous, frozen):
            frozen = previous  # the step passes the same pattern object until a rebuild
        self.systems.append({"system": system, "pattern": frozen, "values": np.array(system.values),
                             "rhs": system.rhs.copy(), "tri_nodes": system.tri_nodes.copy(),
                             "touched": self.touched, "torn": self.touched is not None})
        self.touched = None
        return self.inner.solve(system)


def _same_pattern(a, b) -> bool:
    return (a.free_count == b.free_count and a.nnz == b.nnz and np.array_equal(a.rows, b.rows)
            and np.array_equal(a.cols, b.cols) and np.array_equal(a.dof_free, b.dof_free))


def record(set_name: str) -> list[dict]:
    """The systems of ``set_name``'s run (see SETS)."""
    from bench.bench_analysis import tear_every_step
    from warp_paper.app.config import apply_overrides, build, load_config
    from warp_paper.solvers import CholmodUpdateSolver

    preset, sets, untorn, torn = SETS[set_name]
    name, cfg = load_config(preset)
    sim = build(name, apply_overrides(cfg, sets + ['run.device="cpu"', "material.tau=1e30"])).simulator()
    sim.solver = rec = _Recorder(CholmodUpdateSolver(sim.device))
    records = [sim.step() for _ in range(untorn)]
    tear_every_step(sim, records[-1])
    events = sum(len(sim.step().events) for _ in range(torn))
    print(f"  {set_name}: {sim.model.tri_count} triangles, {rec.systems[-1]['pattern'].free_count} DOFs, "
          f"{events} events in {torn} steps", file=sys.stderr, flush=True)
    return rec.systems


def _replayed(s: dict, product):
    """The recorded system with its frozen pattern, values and right-hand side (and, for a large
    one, K's product prepared outside the timing, as the step's kernel needs no preparation)."""
    system = dataclasses.replace(s["system"], pattern=s["pattern"], tri_nodes=s["tri_nodes"])
    system.values, system.rhs = s["values"], s["rhs"]
    if product is not None:
        system.apply = product
    return system


def replay(factory, systems: list[dict], name: str) -> list[dict]:
    """Each system solved in order by one fresh solver: wall and CPU seconds, CG iterations."""
    from warp_paper.solvers.lower_matrix import LowerMatrix

    solver, lower, out, seen = factory(), None, [], {True: 0, False: 0}
    limit = SLOW_LIMIT.get(name) if systems[0]["pattern"].free_count >= 100000 else None
    for k, s in enumerate(systems):
        p = s["pattern"]
        if limit is not None and k and seen[s["torn"]] >= limit:
            continue
        seen[s["torn"]] += k > 0
        product = None
        if p.free_count >= MATRIX_FREE_ABOVE:
            lower = LowerMatrix(p) if lower is None else lower
            lower.follow(p)
            product = lower.product(s["values"], p.free_count)
        system = _replayed(s, product)
        t0, c0 = time.perf_counter(), time.process_time()
        if s["touched"] is not None:
            solver.notify_topology_changed(None, s["touched"])
        x = p.reduce(solver.solve(system).node_displacement)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        residual = float(np.linalg.norm(p.to_scipy(s["values"]) @ x - s["rhs"]) / np.linalg.norm(s["rhs"]))
        out.append({"system": k, "torn": s["torn"], "wall": wall, "cpu": cpu, "residual": residual,
                    "iterations": solver.stats.last_iterations, "factored": bool(solver.stats.last_factored)})
    out.append({"factorizations": solver.stats.factorizations, "analyses": _analyses(solver)})
    return out


def _analyses(solver):
    """Symbolic analyses a candidate counts (None for those that do not analyse apart)."""
    from bench.solver_candidates import PardisoDirect, SksparseDirect
    from warp_paper.solvers.cholmod_update import UpdateStats

    if isinstance(solver.stats, UpdateStats):
        return solver.stats.analyses
    return solver.analyses if isinstance(solver, (SksparseDirect, PardisoDirect)) else None


def summarize(set_name: str, name: str, rounds: list[list[dict]], n: int) -> dict:
    per_system = {}
    for run in rounds:
        for r in run[:-1]:
            per_system.setdefault(r["system"], []).append(r)
    row = {"set": set_name, "dofs": n, "solver": name, **rounds[-1][-1]}
    first = per_system.pop(0)
    row["first_ms"] = 1e3 * statistics.median(r["wall"] for r in first)
    for kind, torn in (("torn", True), ("untorn", False)):
        rs = [v for v in per_system.values() if v[0]["torn"] == torn]
        if not rs:
            continue
        row[f"{kind}_ms"] = 1e3 * statistics.median(statistics.median(r["wall"] for r in v) for v in rs)
        row[f"{kind}_cpu_ms"] = 1e3 * statistics.median(statistics.median(r["cpu"] for r in v) for v in rs)
        row[f"{kind}_its"] = statistics.median(v[0]["iterations"] for v in rs)
        row[f"{kind}_its_max"] = max(v[0]["iterations"] for v in rs)
        row[f"{kind}_steps"] = len(rs)
    row["max_residual"] = max(r["residual"] for run in rounds for r in run[:-1])
    return row


def factor_modes(set_name: str, system: dict) -> dict:
    """CHOLMOD's simplicial and supernodal numeric factorization, solve and a rank-20 update."""
    import scipy.sparse as sp
    from sksparse import cholmod

    from bench.common import median_time
    from warp_paper.solvers.lower_matrix import LowerMatrix

    lower = LowerMatrix(system["pattern"]).csc(system["values"])
    n = lower.shape[0]
    rng = np.random.default_rng(0)
    dofs = np.sort(rng.choice(n, 20, replace=False))
    c = sp.csc_matrix((1e-3 * lower.diagonal()[dofs], (dofs, np.arange(20))), shape=(n, 20))
    row = {"set": set_name, "dofs": n}
    reps = 3 if n >= 100000 else 9
    for mode in ("simplicial", "supernodal"):
        symbolic = cholmod.analyze(lower, mode=mode)
        row[f"{mode}_analyse_ms"] = 1e3 * median_time(lambda: cholmod.analyze(lower, mode=mode), repeat=reps)

        def factor():
            f = symbolic.copy()
            f.cholesky_inplace(lower)
            return f

        row[f"{mode}_numeric_ms"] = 1e3 * median_time(factor, repeat=reps)
        f = factor()
        row[f"{mode}_solve_ms"] = 1e3 * median_time(lambda: f.solve_A(system["rhs"]), repeat=reps)
        t0 = time.perf_counter()
        f.update_inplace(c)
        row[f"{mode}_first_update_ms"] = 1e3 * (time.perf_counter() - t0)
        row[f"{mode}_update_ms"] = 1e3 * median_time(lambda: f.update_inplace(c), repeat=reps, warmup=0)
        row[f"{mode}_solve_after_update_ms"] = 1e3 * median_time(lambda: f.solve_A(system["rhs"]), repeat=reps)
    return row


def worker(set_name: str, rounds: int, only: list[str] | None) -> dict:
    systems = record(set_name)
    n = systems[-1]["pattern"].free_count
    table = {k: v for k, v in candidates().items() if only is None or k in only}
    if n > 25000:
        table.pop("scipy-splu", None)  # SuperLU is spsolve's own factorization: one reference is enough
    runs = {name: [] for name in table}
    load = [os.getloadavg()[0]]
    for _ in range(rounds):
        for name, factory in table.items():
            runs[name].append(replay(factory, systems, name))
            print(f"    {set_name} {name} done", file=sys.stderr, flush=True)
    load.append(os.getloadavg()[0])
    rows = [summarize(set_name, name, r, n) for name, r in runs.items()]
    return {"rows": rows, "modes": factor_modes(set_name, systems[-1]), "load": load}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="the small sets, one round")
    ap.add_argument("--sets", help=f"comma-separated, of {', '.join(SETS)}")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--solvers", help="comma-separated candidate names (default: all)")
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    add_results_option(ap)
    args = ap.parse_args(argv)
    only = args.solvers.split(",") if args.solvers else None
    if args.worker:
        print("RESULT " + json.dumps(worker(args.worker, args.rounds, only)))
        return
    names = args.sets.split(",") if args.sets else (["paper24", "elastic2e4"] if args.quick else list(SETS))
    unknown = [s for s in names if s not in SETS]
    if unknown or args.rounds < 1:
        ap.error(f"unknown set(s) {unknown}; choose from {', '.join(SETS)}" if unknown else "--rounds must be >= 1")
    rows, modes, loads = [], [], {}
    for set_name in names:
        rounds = 1 if args.quick else args.rounds
        cmd = [sys.executable, str(Path(__file__)), "--worker", set_name, "--rounds", str(rounds)]
        if args.solvers:
            cmd += ["--solvers", args.solvers]
        out = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
        lines = [line for line in out.stdout.splitlines() if line.startswith("RESULT ")]
        if not lines:
            print(out.stderr[-3000:], file=sys.stderr)
            raise SystemExit(f"set {set_name} failed")
        result = json.loads(lines[-1][7:])
        rows += result["rows"]
        modes.append(result["modes"])
        loads[set_name] = result["load"]
    table = print_table(rows, [
        ("set", "set", ""), ("dofs", "DOFs", "d"), ("solver", "solver", ""),
        ("torn_ms", "torn ms", ".2f"), ("torn_cpu_ms", "torn CPU ms", ".2f"), ("torn_its", "torn its", ".0f"),
        ("untorn_ms", "untorn ms", ".2f"), ("untorn_cpu_ms", "untorn CPU ms", ".2f"),
        ("untorn_its", "untorn its", ".0f"),
        ("first_ms", "first ms", ".1f"), ("factorizations", "factorizations", "d"), ("analyses", "analyses", ""),
        ("max_residual", "max residual", ".1e")])
    mode_table = print_table(modes, [
        ("set", "set", ""), ("dofs", "DOFs", "d"),
        ("simplicial_analyse_ms", "simpl. analyse", ".2f"), ("simplicial_numeric_ms", "simpl. numeric", ".2f"),
        ("simplicial_solve_ms", "simpl. solve", ".3f"), ("simplicial_update_ms", "simpl. rank-20 update", ".2f"),
        ("supernodal_analyse_ms", "super. analyse", ".2f"), ("supernodal_numeric_ms", "super. numeric", ".2f"),
        ("supernodal_solve_ms", "super. solve", ".3f"), ("supernodal_first_update_ms", "super. 1st update", ".2f"),
        ("supernodal_solve_after_update_ms", "super. solve after update", ".3f")])
    write_results("solvers_cpu", {"machine": machine("cpu"), "rtol": RTOL, "rounds": args.rounds, "load": loads,
                                  "rows": rows, "modes": modes}, table + "\n\n" + mode_table,
                  results=args.results)


if __name__ == "__main__":
    main()
