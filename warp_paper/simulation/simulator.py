"""The step: FEM solve -> fracture test -> mesh rebuild (docs/method.md section 1).

``paper`` mode follows the paper: K is assembled at the current positions, the load is applied
once per step and the nodes move by the solved u, so deformation accumulates. ``elastic`` mode
assembles K at the rest configuration and scales the loads by a factor that grows with simulated
time (load_rate per second), so results depend on time, not on the step count.

Pieces held by fewer than two fixed nodes (a rigid body could still move) are taken out of the
solve and stay where they are; they are reported, never solved into a singular matrix.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Optional

import numpy as np

from ..fracture.analysis import AnalysisResult, FractureAnalysis
from ..fem.pattern import StiffnessPattern
from ..fracture.criteria import make_criterion
from ..fracture.selection import select_events
from ..errors import InputError, SimulationError, SingularSystemError
from ..model import UNTIL, Control, FractureEvent, Model, NodeMap, State
from ..solvers import SOLVERS, make_solver

__all__ = ["SimConfig", "Simulator", "StepRecord"]

MATRIX_FREE_ABOVE = 50000
"""Reduced systems of this many DOFs or more multiply by K matrix-free in CG (no CSR per rebuild)."""


GPU_SOLVER_FROM = 20000
"""On a GPU, the default solver is warp-amg from this many DOFs (2 per node) on, CHOLMOD below."""


@dataclass(frozen=True)
class SimConfig:
    """How to simulate.

    mode: 'paper' or 'elastic'. element: 'truss' or 'cst'. device: Warp device ('cpu', 'cuda',
    None for the GPU when present). dtype: kernel precision. solver: 'cholmod' (on the host), 'scipy',
    'warp-cg' (Jacobi CG on the device) or 'warp-amg' (multigrid-preconditioned CG on the device);
    None picks warp-amg on a GPU for large sheets (:data:`GPU_SOLVER_FROM`), else cholmod.
    events_per_step: at most this many fractures per step. criterion: 'paper' or 'scaled' (h_ref [m]
    for 'scaled'). dt: simulated seconds per step. detached: 'remove' takes unheld pieces out of the solve, 'error' raises.
    deterministic: sum nodal forces in a fixed order (a gather per node, bitwise reproducible) instead of
    with atomics; None (the default) chooses the gather on a GPU, where it is also the faster (0.88
    against 4.96 ms at 1e7 triangles on an H100, bench/results/kernels_cuda_float64.md), and the
    atomics on the CPU, whose serial sums are reproducible anyway.
    """

    mode: str = "paper"
    element: str = "truss"
    device: Optional[str] = None
    dtype: str = "float64"
    solver: Optional[str] = None
    events_per_step: int = 1
    criterion: str = "paper"
    h_ref: float = 0.01
    dt: float = 1.0
    detached: str = "remove"
    deterministic: Optional[bool] = None

    def __post_init__(self):
        if self.deterministic is not None and not isinstance(self.deterministic, bool):
            raise InputError(f"run.deterministic must be true or false, got {self.deterministic!r}")
        choices = {"mode": ("paper", "elastic"), "element": ("truss", "cst"), "dtype": ("float32", "float64"),
                   "detached": ("remove", "error"), "criterion": ("paper", "scaled")}
        for key, allowed in choices.items():
            if getattr(self, key) not in allowed:
                raise InputError(f"run.{key} must be one of {', '.join(allowed)}; got {getattr(self, key)!r}")
        if self.solver not in (None,) + SOLVERS:
            raise InputError(f"run.solver must be one of {', '.join(SOLVERS)}; got {self.solver!r}")
        for key in ("dt", "h_ref"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value) or value <= 0:
                raise InputError(f"run.{key} must be a positive number, got {value!r}")
        if self.device is not None and not (isinstance(self.device, str) and (self.device == "cpu" or self.device.startswith("cuda"))):
            raise InputError(f"run.device must be 'cpu' or 'cuda', got {self.device!r}")
        if isinstance(self.events_per_step, bool) or not (isinstance(self.events_per_step, int) and self.events_per_step >= 1):
            raise InputError(f"run.events_per_step must be an integer >= 1, got {self.events_per_step!r}")


@dataclass
class StepRecord:
    """What one step did: the analysed state (before the rebuild), its events and timings [s]."""

    step: int
    time: float
    load_factor: float
    node_count: int
    tri_count: int
    state: State
    events: list
    node_load: np.ndarray
    node_fixed: np.ndarray
    detached_pieces: list = field(default_factory=list)
    timings: dict = field(default_factory=dict)
    model: Optional[Model] = None


class _Rows:
    """``rows[i]``: row i of one field of an AnalysisResult, read alone from the device (the
    selection reads the value and normal of the chosen nodes only)."""

    def __init__(self, result: AnalysisResult, name: str):
        self.result, self.name = result, name

    def __getitem__(self, index):
        return self.result.at(self.name, int(index))


class Simulator:
    """Owns a Model, its Control and State, and steps them.

    model, control, state: the current data (replaced, not mutated, by each step's rebuild).
    events: every fracture so far, as (step, FractureEvent).
    """

    def __init__(self, model: Model, control: Control, config: SimConfig = SimConfig()):
        if control.node_count != model.node_count:
            raise InputError(f"control has {control.node_count} nodes, the model {model.node_count}")
        if not control.node_fixed.any():
            raise InputError("boundary: no node is fixed; fix at least two nodes so the sheet is held")
        self.config = config
        self.analysis = FractureAnalysis(config.device, config.dtype)
        self.solver = make_solver(self._default_solver(model) if config.solver is None else config.solver,
                                  self.analysis.device, self.analysis)
        self.criterion = make_criterion(config.criterion, config.h_ref)
        self._initial = (model, control)
        self.reset()

    def _default_solver(self, model: Model) -> str:
        """warp-amg on a GPU for sheets of GPU_SOLVER_FROM DOFs or more, else CHOLMOD on the host.
        Measured on an H100 host (bench/results/step_cuda_warp-amg.md, step_cpu_cholmod.md): at
        1152 DOFs CHOLMOD's step takes 5.0 ms against 21 ms, at 200k DOFs 636 ms against 90 ms."""
        on_gpu = self.analysis.device.startswith("cuda")
        return "warp-amg" if on_gpu and 2 * model.node_count >= GPU_SOLVER_FROM else "cholmod"

    def reset(self) -> None:
        """Back to the initial model, control and rest state, keeping nothing the steps derived:
        a new device analysis (its buffers and node-to-corner table describe the torn mesh) and
        a new solver of the same name (no kept factor, hierarchy or warm start), with every
        topology cache cleared, so the steps after a reset are those of a new Simulator."""
        model, control = self._initial
        self.analysis = FractureAnalysis(self.analysis.device, self.config.dtype)
        self.solver = make_solver(self.solver.name, self.analysis.device, self.analysis)
        self.model = model.copy()
        self.control = replace(control, node_load=control.node_load.copy())  # the caller's array stays theirs
        self.state = State.at_rest(self.model)
        self.events: list = []
        self.detached: list = []
        self.drag: Optional[tuple] = None
        self._topology_version = 0
        self._touched_nodes = None  # nodes whose stiffness rows the last rebuild changed
        self._changed_tris = None  # triangles changed or appended since the pattern was built
        self._pattern_cache = None
        self._toughness = None
        self._solved = None
        self._pieces = None  # (topology version, (N,) piece labels)

    # -- topology-derived data, recomputed only after a rebuild --------------------------------
    def _solved_nodes(self):
        """(N,) bool nodes in the solve, and the list of newly detached pieces."""
        if self._solved is not None and self._solved[0] == self._topology_version:
            return self._solved[1], []
        piece = self._piece_labels()
        fixed_per_piece = np.bincount(piece, weights=self.control.node_fixed, minlength=piece.max() + 1)
        held = fixed_per_piece >= 2
        node_solved = held[piece]
        known = {(d["first_node"], d["node_count"]) for d in self.detached}
        unheld = np.flatnonzero(~node_solved)  # one pass over the unheld nodes for every unheld piece
        pieces, first, count = np.unique(piece[unheld], return_index=True, return_counts=True)
        new = [{"first_node": int(unheld[f]), "node_count": int(c), "fixed_nodes": int(fixed_per_piece[p])}
               for p, f, c in zip(pieces, first, count) if (int(unheld[f]), int(c)) not in known]
        if new and self.config.detached == "error":
            d = new[0]
            raise SingularSystemError(f"piece starting at node {d['first_node']} ({d['node_count']} nodes) is "
                                      f"held by {d['fixed_nodes']} fixed node(s); it needs at least two")
        if not node_solved.any():
            raise SingularSystemError("no piece of the sheet is held by two or more fixed nodes")
        self._solved = (self._topology_version, node_solved)
        return node_solved, new

    def _piece_labels(self) -> np.ndarray:
        """(N,) piece of each node: followed through the last rebuild when possible (pieces.py),
        else from a global connected-components pass."""
        held = self._pieces
        if held is None or held[0] != self._topology_version:
            held = self._pieces = (self._topology_version, self.model.pieces())
        return held[1]

    def _pattern(self, node_solved: np.ndarray) -> StiffnessPattern:
        """The stiffness pattern, updated incrementally for the triangles the rebuilds changed."""
        if self._pattern_cache is None or self._pattern_cache[0] != self._topology_version:
            solve_mask = node_solved & ~self.control.node_fixed
            if self._pattern_cache is None or self._changed_tris is None:
                pattern = StiffnessPattern.build(self.model.tri_nodes, solve_mask)
            else:
                pattern = self._pattern_cache[1].updated(self.model.tri_nodes, solve_mask, self._changed_tris)
            self._pattern_cache, self._changed_tris = (self._topology_version, pattern), None
        return self._pattern_cache[1]

    def _node_toughness(self) -> np.ndarray:
        if self._toughness is None or self._toughness[0] != self._topology_version:
            self._toughness = (self._topology_version, self.criterion.node_toughness(self.model))
        return self._toughness[1]

    # -- the step --------------------------------------------------------------------------------
    def load_factor(self, t: float) -> float:
        """Load multiplier at simulated time t: 1 per step in paper mode, load_rate * t in elastic."""
        return 1.0 if self.config.mode == "paper" else self.control.load_rate * t

    def set_drag(self, node: Optional[int], target=None, stiffness: float = 0.0) -> None:
        """A spring load stiffness * (target - x_node) [N] on ``node`` (None releases it)."""
        self.drag = None if node is None else (int(node), np.asarray(target, dtype=np.float64), float(stiffness))

    def step(self, keep_model: bool = False) -> StepRecord:
        """One step: solve, analyse, select, move, rebuild. Returns the analysed step's record
        (with a copy of the analysed model when ``keep_model``, for writing state files)."""
        cfg, model, control = self.config, self.model, self.control
        timings = {}
        t0 = time.perf_counter()
        node_solved, newly_detached = self._solved_nodes()
        self.detached.extend(dict(d, step=self.state.step) for d in newly_detached)
        pattern = self._pattern(node_solved)
        sim_time = self.state.time + cfg.dt
        lam = self.load_factor(sim_time)
        x = self.state.node_position if cfg.mode == "paper" else model.node_rest_position
        load = self._load(lam)
        prescribed = self._prescribed(lam)
        timings["prepare"] = time.perf_counter() - t0

        t0 = time.perf_counter()
        matrix_free = getattr(self.solver, "matrix_free", False)

        def assemble():
            return self.analysis.stiffness_values(x, model.tri_nodes, model.material, cfg.element, pattern)

        values = assemble if matrix_free else assemble()  # a matrix-free solver assembles only to set up
        # A solver that solves over all DOFs (warp-amg) takes the load whole when nothing is
        # prescribed: no reduced right-hand side, and its solution needs no expanding.
        full = prescribed is None and hasattr(self.solver, "solve_full")
        rhs = None if full else pattern.reduce(load)
        if prescribed is not None:
            rhs -= pattern.reduce(self.analysis.apply_stiffness(x, model.tri_nodes, model.material, cfg.element,
                                                                prescribed))
        timings["assemble"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        key = "elastic" if cfg.mode == "elastic" else None
        touched, self._touched_nodes = self._touched_nodes, None

        def matvec(v):  # K_ff v without forming K: the Warp kernel on the expanded vector
            return pattern.reduce(self.analysis.apply_stiffness(x, model.tri_nodes, model.material, cfg.element,
                                                                pattern.expand(v)))

        # Small systems multiply through a CSR copy (its structure is cheap to build per pattern).
        product = matvec if pattern.free_count >= MATRIX_FREE_ABOVE else None
        operator = (x, model.tri_nodes, model.material, cfg.element)
        if full:
            u = self.solver.solve_full(pattern, values, load, key=key, touched_nodes=touched, operator=operator)
        else:
            u = pattern.expand(self.solver.solve(pattern, values, rhs, key=key, touched_nodes=touched,
                                                 matvec=product, operator=operator), fill=prescribed)
        if prescribed is not None and not node_solved.all():
            u[~node_solved] = 0.0  # a detached fixed node's prescribed value (expand's fill): unsolved, 0
        if not np.all(np.isfinite(u)):
            raise SimulationError(f"step {self.state.step}: the solve produced non-finite displacements")
        timings["solve"] = time.perf_counter() - t0

        t0 = time.perf_counter()
        deterministic = (self.analysis.device.startswith("cuda") if cfg.deterministic is None
                         else cfg.deterministic)
        # The solver's device copies of x and u when it has them (warp-amg): no second upload.
        held = None
        if prescribed is None and hasattr(self.solver, "device_state") and self.analysis.dtype == np.float64:
            held = self.solver.device_state(x)
        xa, ua = held if held is not None else (x, u)
        result = self.analysis.evaluate(xa, model.tri_nodes, ua, model.material, cfg.element, deterministic)
        self._check_finite(result)
        eligible = node_solved & ~control.node_fixed
        value = result.device_array("node_separation_value")
        score = self.analysis.score(result.node_separation_value if value is None else value,
                                    self._node_toughness(), eligible)
        events = select_events(score, _Rows(result, "node_separation_value"), _Rows(result, "node_separation_normal"),
                               model.tri_nodes, cfg.events_per_step)
        timings["kernels"] = time.perf_counter() - t0

        shown = u if cfg.mode == "paper" else np.where(node_solved[:, None], u, self.state.node_displacement)
        record = self._record(x, shown, result, events, lam, load, timings, newly_detached)
        if keep_model:
            record.model = model.copy()
        if cfg.mode == "paper" and result.first_inverted >= 0:
            raise SimulationError(f"step {self.state.step}: triangle {result.first_inverted} inverted under the load "
                                  "(reduce the load or the step size)")
        paper = cfg.mode == "paper"
        if not paper:
            self._advance(x, u, node_solved, sim_time)
        t0 = time.perf_counter()
        # In paper mode the rebuild comes first (the cut is decided in rest coordinates): the
        # moved positions are then written once, at their new size, with no copy to grow them.
        node_map = self._rebuild(events, remap_state=not paper) if events else None
        timings["rebuild"] = time.perf_counter() - t0
        if paper:
            self._advance(x, u, node_solved, sim_time, node_map)
        self.events.extend((record.step, e) for e in events)
        return record

    def _check_finite(self, result: AnalysisResult) -> None:
        """Stop at the first analysed field holding a NaN or an inf (checked on the device)."""
        from warp_paper.kernels.fracture import finite

        rows = finite.first_nonfinite_rows({n: result.device_array(n) for n in finite.FIELDS}, self.analysis.device)
        bad = np.flatnonzero(rows != finite.NONE)
        if bad.size:
            name = finite.FIELDS[bad[0]]
            where = "triangle" if name.startswith("tri_") else "node"
            raise SimulationError(f"step {self.state.step}: {name} is not finite (NaN or inf) at {where} "
                                  f"{int(rows[bad[0]])}: a material value or a load is out of range")

    def _load(self, lam: float) -> np.ndarray:
        """The step's nodal load: the control's scaled by lam, plus the drag spring's."""
        dragged = self.drag is not None and self.drag[0] < self.model.node_count
        if lam == 1.0 and not dragged:
            # The control's own array (a rebuild makes a new one), read-only as the record keeps it.
            load = self.control.node_load.view()
            load.flags.writeable = False
            return load
        load = self.control.node_load * lam
        if dragged:
            node, target, k = self.drag
            load[node] += k * (target - self.state.node_position[node])
        return load

    def _prescribed(self, lam: float):
        """(N, 2) the fixed nodes' prescribed displacements scaled by lam, or None when all are 0
        (the usual case: then the step skips the K u_p product)."""
        fixed = np.flatnonzero(self.control.node_fixed)
        given = self.control.node_fixed_displacement[fixed] * lam
        if not np.any(given):
            return None
        prescribed = np.zeros_like(self.control.node_fixed_displacement)
        prescribed[fixed] = given
        return prescribed

    def _record(self, x, u, result: AnalysisResult, events, lam, load, timings, detached) -> StepRecord:
        # In paper mode x is the state's own position array, which the step replaces and never
        # changes; in elastic mode it is the model's rest positions, which a rebuild may reuse.
        position = x if self.config.mode == "paper" else x.copy()
        state = State(node_position=position, node_displacement=u, time=self.state.time, step=self.state.step,
                      analysis=result)
        return StepRecord(self.state.step, self.state.time, lam, self.model.node_count, self.model.tri_count,
                          state, events, load, self.control.node_fixed.copy(), list(detached), timings)

    def _advance(self, x, u, node_solved, sim_time, node_map: NodeMap | None = None) -> None:
        """Move the nodes: paper mode accumulates u; elastic mode shows rest + u (detached pieces
        keep the position they had). In paper mode, ``node_map`` (a rebuild done first) appends
        its nodes, interpolated as :meth:`State.remapped` does."""
        if self.config.mode == "paper":
            n, k = x.shape[0], 0 if node_map is None else node_map.node_source.shape[0]
            position, displacement = np.empty((n + k, 2)), np.empty((n + k, 2))
            np.add(x, u, out=position[:n])
            np.add(self.state.node_displacement, u, out=displacement[:n])
            if k:
                position[n:] = node_map.appended(position[:n])
                displacement[n:] = node_map.appended(displacement[:n])
        else:
            displacement = np.where(node_solved[:, None], u, self.state.node_displacement)
            position = self.model.node_rest_position + displacement
        self.state = State(position, displacement, time=sim_time, step=self.state.step + 1)

    def _rebuild(self, events: list[FractureEvent], remap_state: bool = True) -> NodeMap:
        """Cut the model through ``events`` and follow every per-node and per-triangle array,
        the state's too unless ``remap_state`` is False (the caller then remaps it)."""
        from ..fracture.rebuild import rebuild

        self.model, node_map = rebuild(self.model, events)
        changed = np.concatenate([node_map.tri_changed, np.arange(node_map.old_tri_count, self.model.tri_count)])
        # A node's row changes when one of its triangles changed, or when it was cut (its source).
        touched = np.unique(np.concatenate([self.model.tri_nodes[changed.astype(np.int64)].ravel(),
                                            node_map.node_source.ravel()]))
        self._touched_nodes = touched if self._touched_nodes is None else np.union1d(self._touched_nodes, touched)
        if self._pattern_cache is not None:
            self._changed_tris = changed if self._changed_tris is None else np.union1d(self._changed_tris, changed)
        self.control = self.control.remapped(node_map)
        if remap_state:
            self.state = self.state.remapped(node_map)
        if hasattr(self.solver, "remap"):
            self.solver.remap(node_map)
        version = self._topology_version
        self._topology_version += 1
        self.analysis.update_topology(self.model.tri_nodes, changed, self.model.node_count, touched)
        if self._pieces is not None and self._pieces[0] == version:
            from ..mesh.pieces import follow_rebuild

            table = self.analysis.corner_table(self.model.tri_nodes, self.model.node_count)
            n = self.model.node_count
            labels = follow_rebuild(self._pieces[1], node_map.node_source, touched, self.model.tri_nodes,
                                    table.count[:n], table.table[:n])
            self._pieces = None if labels is None else (self._topology_version, labels)
            if labels is not None and self._solved is not None and self._solved[0] == version:
                # No piece split, and the cut was in a held piece (only solved nodes fracture), whose
                # fixed nodes only grew in number: every node keeps its flag, new ones their source's.
                solved = self._solved[1]
                self._solved = (self._topology_version,
                                np.concatenate([solved, solved[node_map.node_source[:, 0]]]))
        return node_map

    def drop_solver_cache(self) -> None:
        """Forget the kept factorization (checkpoints do this so a resumed run matches bit for bit)."""
        self.solver = make_solver(self.solver.name, self.analysis.device, self.analysis)

    def run(self, steps: int, until: str = "steps", callback=None) -> list[StepRecord]:
        """Step ``steps`` times (until='steps'), or stop early once the sheet has separated into
        pieces (until='separated') or no node fractured in a step (until='events')."""
        if until not in UNTIL:
            raise InputError(f"run.until must be steps, separated or events; got {until!r}")
        records = []
        for _ in range(steps):
            rec = self.step()
            records.append(rec)
            if callback is not None:
                callback(rec)
            if self.stops(rec, until):
                break
        return records

    def stops(self, record: StepRecord, until: str) -> bool:
        """Whether a run ``until`` 'separated' or 'events' ends after the step of ``record``
        (the sheet is in pieces now, or no node fractured in that step); 'steps' never does."""
        return (until == "events" and not record.events) or (until == "separated" and self.piece_count() > 1)

    def piece_count(self) -> int:
        return int(self._piece_labels().max()) + 1
