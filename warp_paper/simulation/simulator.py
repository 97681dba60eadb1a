"""The step: FEM solve -> fracture test -> mesh rebuild (docs/method.md section 1).

:meth:`Simulator.step` reads as its phases: prepare (the pieces in the solve, the stiffness
pattern, the load), assemble (the step's :class:`~warp_paper.solvers.base.LinearSystem`), solve,
analyse (stress, forces, the separation tensor), select (the fracturing nodes), rebuild (the cut),
advance (the next state). The mode (:mod:`.modes`) answers the few questions where paper and
elastic runs differ; everything derived from the topology lives in one :class:`TopologyCache`
that a rebuild updates.

Under equilibrium propagation (docs/method.md section 19, the default in elastic mode) the step
repeats solve, analyse, select and rebuild until no node exceeds its criterion, each event at the
load factor it happened at; under the paper's ``step`` propagation it does them once.

Pieces whose fixed DOFs leave a rigid motion free (fewer than two fixed nodes, and rollers that
do not make up for it, docs/method.md section 20) are taken out of the solve and stay where they
are; they are reported, never solved into a singular matrix (docs/method.md section 12).
"""

from __future__ import annotations

import time
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from typing import Optional

import numpy as np

from warp_paper.kernels.fracture import finite

from ..blas import one_thread
from ..errors import InputError, SimulationError, SingularSystemError
from ..fem.constraints import piece_held_by_dofs
from ..fem.device import resolve_device
from ..fem.device_mesh import DeviceMesh
from ..fracture.analysis import AnalysisResult, FractureAnalysis
from ..fracture.criteria import make_criterion
from ..fracture.material import MaterialCriterion
from ..fracture.propagation import events_with_cracks, select_tied
from ..fracture.rebuild import rebuild
from ..fracture.selection import select_events
from ..model import Control, FractureEvent, Model, Regions, State
from ..solvers import SolverConfig, SolveResult, make_solver
from ..solvers.base import LinearSystem
from ..solvers.cholmod_update import available as sksparse_available
from .config import GPU_SOLVER_FROM, SKSPARSE_FROM, RunConfig, check_until
from .display import picture, record_text, simulator_text
from .modes import MODES, StepFrame
from .progress import RunProgress
from .topology_cache import TopologyCache

__all__ = ["Simulator", "StepRecord", "SimulatorSnapshot", "default_solver"]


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
    node_fixed_dof: Optional[np.ndarray] = None  # (N, 2) bool fixed DOFs (a roller fixes one)
    node_score: Optional[np.ndarray] = None  # (N,) the criterion's ratio, fracture where > 1
    solves: int = 1  # solves in the step (more than one under equilibrium propagation)
    capped: bool = False  # equilibrium propagation stopped at run.equilibrium_cap with candidates left
    regions: Optional[Regions] = None  # the control's regions, on the analysed numbering (curves.py)

    def __repr__(self) -> str:
        return record_text(self)

    def _repr_png_(self) -> Optional[bytes]:
        """Jupyter's picture of the analysed state with its stress (display.py); None without its model."""
        return picture(self)


@dataclass(frozen=True)
class SimulatorSnapshot:
    """Everything a :class:`Simulator` needs to go on from where it is (a checkpoint writes it):
    the model, control and state, the fracture events so far as (step, FractureEvent), the
    detached pieces, the count of rebuilds (``topology_version``) and, where the last step stopped
    at its equilibrium cap, the load factor its growth goes on from (``pending_load``). Its arrays
    are copies."""

    model: Model
    control: Control
    state: State
    events: tuple
    detached: tuple
    topology_version: int
    pending_load: Optional[float] = None


@dataclass(eq=False)
class _Solved:
    """One solve of a step and what its analysis selected."""

    frame: StepFrame
    newly_detached: list
    solution: SolveResult
    result: AnalysisResult
    events: list
    node_score: np.ndarray


def default_solver(node_count: int, gpu: bool) -> str:
    """warp-amg on a GPU for sheets of GPU_SOLVER_FROM DOFs or more; on the CPU sksparse for
    sheets of SKSPARSE_FROM DOFs or more where scikit-sparse is installed; else cholmod on the host
    (where each is the faster per step: bench/results/step_cuda_warp-amg.md, step_cpu_cholmod.md,
    step_cpu_compare.md, step_cpu_317.md)."""
    dofs = 2 * node_count
    if gpu:
        return "warp-amg" if dofs >= GPU_SOLVER_FROM else "cholmod"
    return "sksparse" if dofs >= SKSPARSE_FROM and sksparse_available() else "cholmod"


class _Rows:
    """``rows[i]``: row i of one field of an AnalysisResult, read alone from the device (the
    selection reads the value and normal of the chosen nodes only)."""

    def __init__(self, result: AnalysisResult, name: str):
        self.result, self.name = result, name

    def __getitem__(self, index):
        return self.result.at(self.name, int(index))



class _Timings(dict):
    """Seconds per phase of one step (a dict, kept by the step's record): ``with t.phase(name)``."""

    @contextmanager
    def phase(self, name: str):
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self[name] = self.get(name, 0.0) + time.perf_counter() - t0

    def move(self, seconds: float, source: str, target: str) -> None:
        """Count ``seconds`` measured inside ``source`` under ``target`` (work done lazily)."""
        self[source] -= seconds
        self[target] += seconds


class Simulator:
    """Owns a Model, its Control and State, and steps them.

    model, control, state: the current data (replaced, not mutated, by each step's rebuild).
    events: every fracture so far, as (step, FractureEvent). detached: the pieces taken out of the
    solve (dicts: first_node, node_count, fixed_nodes, step). device: the ``wp.Device`` it runs
    on, resolved once from ``config.device``. mesh: the device copy of the model. solver: the
    linear solver (:mod:`warp_paper.solvers`). topology: the :class:`TopologyCache`.
    """

    def __init__(self, model: Model, control: Control, config: RunConfig = RunConfig(),
                 solver: SolverConfig = SolverConfig()):
        self._check_control(control, model)
        self.config, self.solver_config = config, solver
        self.mode = MODES[config.mode]
        self.device = resolve_device(config.device)
        self.solver_name = (default_solver(model.node_count, self.device.is_cuda) if config.solver is None
                            else config.solver)
        self.criterion = make_criterion(config.criterion, config)
        if isinstance(self.criterion, MaterialCriterion):
            self.criterion.check(model.material)
        self.propagation = config.resolved_propagation
        self._initial = (model, control)
        self.reset()

    def reset(self) -> None:
        """Back to the initial model, control and rest state, keeping nothing the steps derived:
        a new device mesh (its buffers and node-to-corner table describe the torn mesh) and a new
        solver of the same name (no kept factor, hierarchy or warm start), with every topology
        cache cleared, so the steps after a reset are those of a new Simulator."""
        model, control = self._initial
        self._derive_anew(0)
        self.model = model.copy()
        self.control = control.copy()  # the caller's arrays stay theirs (the run's remaps share the copy's rows)
        self.state = State.at_rest(self.model)
        self.events: list = []
        self.detached: list = []
        self.drag: Optional[tuple] = None
        self.pending_load: Optional[float] = None  # the load of the last event of a step stopped at its cap

    @property
    def control(self) -> Control:
        """What drives the sheet. A control put in its place (``sim.control = replace(sim.control,
        ...)``: a node newly fixed, another load) is read whole by the next step: the nodes in the
        solve and the stiffness pattern are derived from it anew (the pieces stand). InputError for
        one of another node count or with no fixed DOF."""
        return self._control

    @control.setter
    def control(self, control: Control) -> None:
        self._check_control(control, self.model)
        self._control = control
        self.topology.control_replaced()

    @staticmethod
    def _check_control(control: Control, model: Model) -> None:
        """InputError for a control of another node count than ``model`` or with no fixed DOF."""
        if control.node_count != model.node_count:
            raise InputError(f"control has {control.node_count} nodes, the model {model.node_count}")
        if not control.node_fixed_dof.any():
            raise InputError("boundary: no node is fixed; fix at least two nodes so the sheet is held")

    def _derive_anew(self, topology_version: int) -> None:
        self.mesh = DeviceMesh(self.device, self.config.dtype)
        self.analysis = FractureAnalysis(self.mesh)
        self.solver = make_solver(self.solver_name, self.device, self.solver_config)
        self.topology = TopologyCache(topology_version)

    def snapshot(self) -> SimulatorSnapshot:
        """An independent copy of where the run is (:class:`SimulatorSnapshot`)."""
        s = self.state
        return SimulatorSnapshot(self.model.copy(), self.control.copy(), State(
            s.node_position.copy(), s.node_displacement.copy(), time=s.time, step=s.step), tuple(self.events),
            tuple(dict(d) for d in self.detached), self.topology.version, self.pending_load)

    def restore(self, snapshot: SimulatorSnapshot) -> None:
        """Go on from ``snapshot``: its data, and everything derived made anew (as after a
        checkpoint in the uninterrupted run: no kept factor), so that the steps repeat those of
        the run it was taken from bit for bit."""
        self._derive_anew(snapshot.topology_version)
        self.model, self.control, self.state = snapshot.model, snapshot.control, snapshot.state
        self.events, self.detached, self.drag = list(snapshot.events), [dict(d) for d in snapshot.detached], None
        self.pending_load = snapshot.pending_load

    def drop_solver_cache(self) -> None:
        """Forget the kept factorization (checkpoints do this so a resumed run matches bit for bit)."""
        self.solver = make_solver(self.solver_name, self.device, self.solver_config)

    # -- the step --------------------------------------------------------------------------------
    def load_factor(self, t: float) -> float:
        """Load multiplier at simulated time t: 1 per step in paper mode, load_rate * t in elastic."""
        return self.mode.load_factor(self.control, t)

    def set_drag(self, node: Optional[int], target=None, stiffness: float = 0.0) -> None:
        """A spring load stiffness * (target - x_node) [N] on ``node`` (None releases it)."""
        self.drag = None if node is None else (int(node), np.asarray(target, dtype=np.float64), float(stiffness))

    def step(self, keep_model: bool = False) -> StepRecord:
        """One step: prepare, assemble, solve, analyse, select, rebuild, advance (under equilibrium
        propagation, solve to rebuild again until nothing fractures). Returns the analysed step's
        record (with a copy of the analysed model when ``keep_model``, for writing state files).
        Timings: prepare, assemble (also the values a solver assembled lazily), solve, kernels
        (analyse and select), rebuild."""
        with one_thread():  # the step's host BLAS on one thread (warp_paper/blas.py)
            if self.propagation == "equilibrium":
                return self._equilibrium_step(keep_model)
            return self._step(keep_model)

    def _step(self, keep_model: bool) -> StepRecord:
        """A step of the per-step propagation (``step``)."""
        timings = _Timings()
        solved = self._solve_and_select(timings, self.config.events_per_step)
        record = self._record(solved, solved.events, timings, solved.newly_detached)
        if keep_model:
            record.model = self.model.copy()
        self.mode.check(solved.result.first_inverted, self.state.step)
        node_map = None
        with timings.phase("rebuild"):
            if solved.events:
                node_map, record.events = self._rebuild(solved.events)
        self.state = self.mode.advance(self.state, solved.frame, solved.solution.node_displacement, node_map)
        self.events.extend((record.step, e) for e in record.events)
        return record

    def _equilibrium_step(self, keep_model: bool) -> StepRecord:
        """A step of equilibrium propagation (docs/method.md section 19): the record's state is the
        last solve (at this step's load, on the final mesh), its events every fracture of the step,
        each at the load factor it happened at (scores are proportional to the load)."""
        timings, cap = _Timings(rebuild=0.0), self.config.equilibrium_cap
        # The load reached so far: the previous step's, or where that step stopped at its cap with
        # candidates left, the load of its last event (the growth it left goes on from there).
        reached = self.load_factor(self.state.time) if self.pending_load is None else self.pending_load
        events, detached, solves, capped = [], [], 0, False
        while True:
            solved = self._solve_and_select(timings, 1)
            solves += 1
            detached.extend(solved.newly_detached)
            if not solved.events or len(events) >= cap:
                capped = bool(solved.events)
                break
            reached = max(reached, solved.frame.load_factor / max(e.score for e in solved.events))
            shown = self.mode.shown_displacement(solved.solution.node_displacement, solved.frame, self.state)
            state = State(self.model.node_rest_position + shown, shown, time=self.state.time, step=self.state.step)
            with timings.phase("rebuild"):
                node_map, grown = self._rebuild([replace(e, load_factor=reached) for e in solved.events])
            self.state = state.remapped(node_map)
            events.extend(grown)
        record = self._record(solved, events, timings, detached)
        record.solves, record.capped = solves, capped
        self.pending_load = reached if capped else None
        if keep_model:
            record.model = self.model.copy()
        self.state = self.mode.advance(self.state, solved.frame, solved.solution.node_displacement, None)
        self.events.extend((record.step, e) for e in events)
        return record

    def _solve_and_select(self, timings: _Timings, max_events: int) -> _Solved:
        """Prepare, assemble, solve, analyse and select (at most ``max_events`` fractures, or a
        tie group, with their load factor and score) at the current model and state."""
        with timings.phase("prepare"):
            frame, newly_detached = self._prepare()
        with timings.phase("assemble"):
            system = self._assemble(frame)
        with timings.phase("solve"):
            solution = self._solve(system)
        timings.move(system.assembly_seconds, "solve", "assemble")
        with timings.phase("kernels"):
            result = self._analyse(frame, solution)
            events, score = self._select(frame, result, max_events)
        return _Solved(frame, newly_detached, solution, result, events, score)

    def next_system(self) -> LinearSystem:
        """The linear system the next step will solve (its pieces, pattern, load and
        configuration as they stand), without stepping."""
        return self._assemble(self._frame())

    def _prepare(self) -> tuple:
        """The step's frame, and the pieces newly taken out of the solve (recorded as detached)."""
        frame = self._frame()
        newly_detached = self.topology.take_new_pieces()
        self.detached.extend(dict(d, step=self.state.step) for d in newly_detached)
        return frame, newly_detached

    def _frame(self) -> StepFrame:
        """The nodes in the solve, the stiffness pattern, the configuration K is assembled at, the
        load factor and the load."""
        node_solved = self._solved_nodes()
        pattern = self.topology.pattern(self.model, self.control, node_solved)
        sim_time = self.state.time + self.config.dt
        lam = self.mode.load_factor(self.control, sim_time)
        return StepFrame(node_solved, self.mode.configuration(self.model, self.state), sim_time, lam, pattern,
                         self._load(lam), self._prescribed(lam))

    def _assemble(self, frame: StepFrame) -> LinearSystem:
        """The step's linear system (its values and right-hand side are made when a solver reads them)."""
        model = self.model
        return LinearSystem(frame.pattern, self.mesh, frame.x, model.tri_nodes, model.material, self.config.element,
                            frame.node_load, frame.prescribed, frame.node_solved,
                            self.mode.matrix_version(self.topology.stiffness_version))

    def _solve(self, system: LinearSystem) -> SolveResult:
        solution = self.solver.solve(system)
        u = solution.device_displacement  # where the solver keeps a device copy (the analysis reads it), that one
        if u is None:
            finite_u = bool(np.all(np.isfinite(solution.node_displacement)))
        else:
            finite_u = finite.first_nonfinite_row(u) == finite.NONE
        if not finite_u:
            raise SimulationError(f"step {self.state.step}: the solve produced non-finite displacements")
        return solution

    def _analyse(self, frame: StepFrame, solution: SolveResult) -> AnalysisResult:
        """Stress, forces and separation of the solved configuration, read from the solver's device
        copies of x and u where it holds them (no second upload)."""
        cfg, model = self.config, self.model
        deterministic = self.device.is_cuda if cfg.deterministic is None else cfg.deterministic
        x, u = frame.x, solution.node_displacement
        if solution.device_position is not None:
            x, u = solution.device_position, solution.device_displacement
        result = self.analysis.evaluate(x, model.tri_nodes, u, model.material, cfg.element, deterministic)
        self._check_finite(result)
        return result

    def _select(self, frame: StepFrame, result: AnalysisResult, max_events: int) -> tuple:
        """(the fracturing nodes, (N,) the criterion's score): the separation criteria score on the
        device and choose the best on the host; the material criterion scores from the solved
        field and chooses without regard to node indices (docs/method.md sections 15 and 19)."""
        eligible = frame.node_solved & ~self.control.node_fixed
        lam, values = frame.load_factor, _Rows(result, "node_separation_value")
        if isinstance(self.criterion, MaterialCriterion):
            scores = self._material_scores(frame, result, eligible)
            chosen = select_tied(scores.node_score, self.model.node_rest_position, self.model.tri_nodes, max_events)
            return [FractureEvent(int(i), tuple(float(c) for c in scores.node_normal[i]), float(values[i]), lam, -1,
                                  float(scores.node_score[i])) for i in chosen], scores.node_score
        value = result.device_array("node_separation_value")
        score = self.analysis.score(result.node_separation_value if value is None else value,
                                    self._node_toughness(), eligible)
        events = select_events(score, values, _Rows(result, "node_separation_normal"), self.model.tri_nodes,
                               max_events)
        return [replace(e, load_factor=lam, score=float(score[e.node])) for e in events], score

    def _material_scores(self, frame: StepFrame, result: AnalysisResult, eligible: np.ndarray):
        """The material criterion's scores of a solved step: its load, eliminated DOFs and edge
        tractions go to the criterion's solve refined around the tips and stress peaks."""
        cache, control = self.topology, self.control
        if cache.criterion_geometry is None:
            cache.criterion_geometry = self.criterion.geometry(self.model)
        solved = frame.node_solved[:, None]
        dof_fixed = control.node_fixed_dof | ~solved
        dof_value = (np.zeros_like(frame.node_load) if frame.prescribed is None
                     else np.where(solved, frame.prescribed, 0.0))
        traction = control.edge_traction
        if traction is not None:  # scaled with the load, as node_load is (a drag spring is a point load)
            traction = np.column_stack([traction[:, :4], traction[:, 4:] * frame.load_factor])
        return self.criterion.evaluate(self.model, cache.criterion_geometry, np.asarray(result.tri_stress, np.float64),
                                       np.asarray(frame.node_load), traction, dof_fixed, dof_value, eligible)

    def _check_finite(self, result: AnalysisResult) -> None:
        """Stop at the first analysed field holding a NaN or an inf (checked on the device)."""
        rows = finite.first_nonfinite_rows({n: result.device_array(n) for n in finite.FIELDS}, self.device)
        bad = np.flatnonzero(rows != finite.NONE)
        if bad.size:
            name = finite.FIELDS[bad[0]]
            where = "triangle" if name.startswith("tri_") else "node"
            raise SimulationError(f"step {self.state.step}: {name} is not finite (NaN or inf) at {where} "
                                  f"{int(rows[bad[0]])}: a material value or a load is out of range")

    def _record(self, solved: _Solved, events, timings, detached) -> StepRecord:
        s, mode, frame = self.state, self.mode, solved.frame
        shown = mode.shown_displacement(solved.solution.node_displacement, frame, s)
        state = State(node_position=mode.recorded_position(frame.x), node_displacement=shown, time=s.time,
                      step=s.step, analysis=solved.result)
        return StepRecord(s.step, s.time, frame.load_factor, self.model.node_count, self.model.tri_count, state,
                          events, frame.node_load, self.control.node_fixed.copy(), list(detached), timings,
                          node_fixed_dof=self.control.node_fixed_dof.copy(), node_score=solved.node_score,
                          regions=self.control.regions)

    # -- the load --------------------------------------------------------------------------------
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
        """(N, 2) the fixed DOFs' prescribed displacements scaled by lam, or None when all are 0
        (the usual case: then the step skips the K u_p product). Per DOF: a roller's free DOF is
        never prescribed."""
        if lam == 0.0 or not self.control.prescribes_displacement:
            return None
        fixed = self.control.node_fixed_dof
        given = self.control.node_fixed_displacement[fixed] * lam
        prescribed = np.zeros_like(self.control.node_fixed_displacement)
        prescribed[fixed] = given
        return prescribed

    # -- topology-derived data, kept until a rebuild --------------------------------------------
    def _solved_nodes(self) -> np.ndarray:
        """(N,) bool nodes in the solve: those of pieces held by two or more fixed nodes."""
        cache = self.topology
        if cache.node_solved is None:
            cache.node_solved, cache.new_pieces = self._held_nodes(cache.piece_labels(self.model))
        return cache.node_solved

    def _held_nodes(self, piece: np.ndarray) -> tuple:
        """(node_solved, the unheld pieces not known as detached yet) of the piece labels."""
        control = self.control
        fixed_per_piece = np.bincount(piece, weights=control.node_fixed, minlength=piece.max() + 1)
        held = fixed_per_piece >= 2
        if control.has_rollers:  # a piece on rollers is held when its fixed DOFs stop every rigid motion
            held |= piece_held_by_dofs(piece, control.node_fixed_dof, self.model.node_rest_position)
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
        return node_solved, new

    def _node_toughness(self) -> np.ndarray:
        """(N,) tau_i of the criterion, kept while the topology and the material stand."""
        cache, material = self.topology, self.model.material
        if cache.node_toughness is None or cache.toughness_material != material:
            cache.node_toughness, cache.toughness_material = self.criterion.node_toughness(self.model), material
        return cache.node_toughness

    def _rebuild(self, events: list[FractureEvent]) -> tuple:
        """Cut the model through ``events`` and follow every per-node and per-triangle array (the
        state is the caller's to bring onto the new numbering). Returns the NodeMap and the events
        with the id of the crack each grew."""
        crack_count = self.model.crack_edges.count
        self.model, node_map = rebuild(self.model, events)
        events = events_with_cracks(events, node_map, self.model.crack_edges, crack_count)
        model = self.model
        changed = np.concatenate([node_map.tri_changed, np.arange(node_map.old_tri_count, model.tri_count)])
        # A node's row changes when one of its triangles changed, or when it was cut (its source).
        touched = np.unique(np.concatenate([model.tri_nodes[changed.astype(np.int64)].ravel(),
                                            node_map.node_source.ravel()]))
        control = self._control
        self._control = control.remapped(node_map)  # the rebuild's own remap: the topology follows it below
        self.solver.notify_topology_changed(node_map, touched)
        self.mesh.update_topology(model.tri_nodes, changed, model.node_count, touched)
        cache = self.topology
        toughness, material = cache.node_toughness, cache.toughness_material
        cache.rebuilt(model, node_map, changed, touched, self.mesh, control, self.control)
        grown = getattr(self.criterion, "grown_toughness", None)
        if grown is not None and toughness is not None and material == model.material:
            # a criterion whose tau_i follows the mesh updates the touched nodes' alone
            table = self.mesh.corners(model.tri_nodes, model.node_count).table[: model.node_count]
            cache.node_toughness = grown(toughness, model, node_map, touched, table)
            cache.toughness_material = material
        return node_map, events

    # -- runs ------------------------------------------------------------------------------------
    def run(self, steps: int, until: str = "steps", callback=None, progress: bool = False,
            keep_model: bool = True) -> list[StepRecord]:
        """Step ``steps`` times (until='steps'), or stop early once the sheet has separated into
        pieces (until='separated') or no node fractured in a step (until='events'); returns the
        records. progress: a progress bar (progress.py: a widget in a notebook, text on a
        terminal). keep_model: each record keeps a copy of the model it analysed. Unlike one
        :meth:`step`, whose caller still has the model the record refers to, a run rebuilds the
        mesh under the records it returns: without its model a record's per-triangle and per-node
        arrays index a mesh that no longer exists, and it cannot be drawn or written as a state
        file."""
        check_until("run.until", until)
        bar = RunProgress(self.state.step + steps, initial=self.state.step, enabled=progress)
        records = []
        try:
            for _ in range(steps):
                rec = self.step(keep_model=keep_model)
                records.append(rec)
                bar.update(self)
                if callback is not None:
                    callback(rec)
                if self.stops(rec, until):
                    break
        finally:
            bar.close()
        return records

    def stops(self, record: StepRecord, until: str) -> bool:
        """Whether a run ``until`` 'separated' or 'events' ends after the step of ``record``
        (the sheet is in pieces now, or no node fractured in that step); 'steps' never does."""
        return (until == "events" and not record.events) or (until == "separated" and self.piece_count() > 1)

    def piece_count(self) -> int:
        return int(self.topology.piece_labels(self.model).max()) + 1

    def __repr__(self) -> str:
        return simulator_text(self)

    def _repr_png_(self) -> Optional[bytes]:
        """Jupyter's picture of the sheet now (display.py)."""
        return picture(self)
