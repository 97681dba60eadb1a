"""warp-amg: conjugate gradient on the device, preconditioned by a smoothed-aggregation AMG V-cycle
(docs/method.md section 13).

The solve lives on the Warp device (the GPU when present): the fine-level product K v is
matrix-free (:mod:`.fine`), and the V-cycle's coarse levels are built once by PyAMG on the host and
uploaded (:mod:`.hierarchy`). Between set-ups the hierarchy is reused as a preconditioner of the
changed matrix: the nodes move a little every step in paper mode and a rebuild changes a few rows
and appends DOFs (which the fine-level Jacobi sweep alone covers), so CG converges in a few more
iterations. The hierarchy is rebuilt once keeping it has cost about what a set-up does: when the
CG iterations past those of the first solve after the set-up add up to ``resetup_after`` (a set-up's
cost in iterations, a count, so the path is the same on every run; the ski-rental rule of sksparse's
adaptive refactorisation, docs/method.md section 13.1); when the set of solved DOFs changes other than
by appending; and before giving up on a solve that did not converge.

CG (:mod:`.cg`) starts from the previous solution (:mod:`.warm_start`, new DOFs at their sources'
interpolated values), or, after two solves without a rebuild, from the combination of the last
three solutions best in K's energy norm (docs/method.md section 13.4), and keeps its scalars on
the device; on a GPU one iteration is captured as a
CUDA graph and replayed.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np
import warp as wp

from warp_paper.kernels import parallel
from warp_paper.kernels.solvers import krylov

from ...errors import SingularSystemError
from ...fem.elements import element_params
from ...model import NodeMap
from ..base import LinearSystem, SolveResult, SolveStats
from ..config import SolverConfig
from ..history import appended_dof_map
from .cg import CGSettings, PreconditionedCG
from .fine import FineLevel
from .hierarchy import Hierarchy, HierarchyOptions
from .vectors import DeviceVectors
from .warm_start import WarmStart

__all__ = ["WarpAMGSolver", "AMGStats", "resetup_after"]

OMEGA = 4.0 / 3.0
"""The damped Jacobi sweeps' weight, divided by each level's spectral radius of D^-1 A."""
RESETUP_GPU = ((2e4, 300.0), (2e5, 5000.0), (1e6, 14000.0))
"""(DOFs, CG iterations) a set-up costs on a GPU, interpolated in log-log between these sizes and held
beyond them: its host work grows with the DOFs, an iteration on the device less than linearly
(launch-bound on small sheets). At 2e5 and 1e6 DOFs a set-up's time over an iteration's, measured
on two hosts (bench/gpu/setup_time.py; bench/results/gpu/h100-passes, gpu/h200-passes): at 2e5
1.7 s against 0.39 ms on an H100 host (4410) and 2.1 s against 0.38 ms on an H200 host (5595); at
1e6 9.6 to 14.5 s against 0.91 to 1.02 ms (12300 and 15900 in two processes) and 16 s against
0.87 ms (18400). The host's CPU sets the hierarchy up, so the count differs by host; these sit
between them. At 2e4 a set-up (0.3 s) is worth some 1900 iterations, but there a fresh hierarchy
saves more than the count rule assumes (the iterations grow fast with a crack that is long for
the sheet): setting up after 1400 extra iterations kept 52 at the median against 36 after about
300, so 300 (bench/results/README.md)."""
RESETUP_CPU = 15
"""On the CPU a set-up costs about this many CG iterations: 0.13 s against 8.4 ms at 2e4 DOFs, 6.4 s
against 0.45 s at 1e6, on the 2-core development VM."""
CHECK_EVERY = 4
"""CG iterations between residual checks when a GPU replays captured iterations."""


def resetup_after(gpu: bool, dofs: int) -> int:
    """The CG iterations past the first solve's that a hierarchy of ``dofs`` DOFs may cost, on a
    GPU or on the CPU, before it is set up afresh: about what a set-up costs there (RESETUP_GPU,
    RESETUP_CPU)."""
    if gpu:
        sizes, costs = np.log(np.array(RESETUP_GPU)).T
        return max(1, round(float(np.exp(np.interp(np.log(max(dofs, 1)), sizes, costs)))))
    return RESETUP_CPU


@dataclass
class AMGStats(SolveStats):
    """What the solver has done: set-ups (and their seconds), the last solve's iterations and
    relative residual, the hierarchy's level sizes; with graphs on (a GPU's default), the
    iterations run outside one to load kernels and the iterations captured; the seconds of the
    last solve's phases (operator, upload, start, capture, cg, download); whether the last solve
    started from the kept solutions' projection (``projected``)."""

    setups: int = 0
    setup_seconds: float = 0.0
    last_residual: float = 0.0
    level_sizes: tuple = ()
    eager_iterations: int = 0
    captures: int = 0
    last_phases: dict = field(default_factory=dict)
    projected: bool = False


class WarpAMGSolver:
    """AMG-preconditioned CG on ``device`` (module docstring), its options the ``amg_`` keys of
    ``config`` (a SolverConfig):

    amg_rtol: stop at |b - K u| <= rtol |b|. amg_max_iterations: per solve, before a fresh set-up
    is tried once and then SingularSystemError is raised. amg_max_coarse: the coarsest level's
    size (solved by a dense inverse). amg_sweeps: damped Jacobi sweeps on the fine level before
    and after the coarse correction (the same number both sides keeps the V-cycle symmetric, as CG
    needs); each costs one fine product. amg_theta: the strength-of-connection threshold of the
    aggregation (PyAMG's 'symmetric' measure). At 0 every connection is strong and the aggregates
    are large; 0.1 leaves out the weak connections: larger and denser coarse levels, and far fewer
    CG iterations on these meshes (bench/bench_amg.py compares them; its results are in
    bench/results/). Larger thresholds coarsen too slowly for these meshes.
    amg_precision: how the hierarchy's matrices (coarse levels, prolongations, restrictions) store
    their values: 'float32' (the default: a third less memory traffic per V-cycle) or 'float64'.
    Vectors, sums and the fine level stay float64. The rounded matrices are a fixed symmetric
    operator (each restriction is its prolongation's transpose, rounded alike), so the V-cycle
    stays a symmetric preconditioner and CG converges to the same rtol in the float64 system.

    amg_resetup_after: a fresh hierarchy once the CG iterations past the first solve's since the
    last set-up add up to this many; None: :func:`resetup_after` of the device and the DOFs.
    The module's constants OMEGA, RESETUP_GPU, RESETUP_CPU and CHECK_EVERY set the rest; ``use_graph``
    (None: on a GPU) captures and replays CG iterations.

    hierarchy: the current :class:`Hierarchy` (None before the first set-up). vectors: the device
    work vectors. warm_start: CG's starting values. cg: the CG loop and its graph.
    """

    name = "warp-amg"

    def __init__(self, device: wp.Device, config: SolverConfig = SolverConfig(), use_graph: bool | None = None):
        self.device = device
        self.options = HierarchyOptions(theta=config.amg_theta, max_coarse=config.amg_max_coarse, omega=OMEGA,
                                        precision=config.amg_precision)
        self.resetup_after = config.amg_resetup_after  # None: by the device and the DOFs (resetup_after)
        self.stats = AMGStats()
        settings = CGSettings(rtol=config.amg_rtol, max_iterations=config.amg_max_iterations,
                              check_every=CHECK_EVERY if device.is_cuda else 1,
                              use_graph=device.is_cuda if use_graph is None else use_graph, sweeps=config.amg_sweeps)
        self.cg = PreconditionedCG(device, settings, self.stats)
        self.vectors = DeviceVectors(device, self.cg.drop_graph)
        self.warm_start = WarmStart()
        self.hierarchy: Optional[Hierarchy] = None
        self._hierarchy_version = 0
        self._fresh_iterations: Optional[int] = None
        self._excess = 0  # CG iterations past _fresh_iterations since the set-up
        self._stale = False
        self._mask_host: Optional[np.ndarray] = None  # the (2N,) int32 mask of the fine level
        self._mask_device: Optional[wp.array] = None  # its device copy
        self._mask_serial: Optional[int] = None  # the serial of the pattern they were made for
        self._mask_buffers: Optional[tuple] = None  # (host, device) arrays they are views of, with spare room
        self._mask_extends_setup = False  # the mask keeps the set-up's flags (only DOFs appended since)
        self._params_key: Optional[tuple] = None  # the material values baked into a graph
        self._staging: dict[str, wp.array] = {}

    @property
    def dof_mask(self) -> Optional[np.ndarray]:
        """The (2N,) int32 solved-DOF mask of the last solve that ran CG, on the host (a view of a
        buffer with spare room, which the DOFs of the next rebuilds grow into; a copy when
        :meth:`fine_level` was given a mask of its own), None before one."""
        return self._mask_host

    @property
    def dof_mask_device(self) -> Optional[wp.array]:
        """:attr:`dof_mask` on the solver's device."""
        return self._mask_device

    # -- the interface ---------------------------------------------------------------------
    def notify_topology_changed(self, node_map: NodeMap, touched_nodes: np.ndarray) -> None:
        """Follow a rebuild: a DOF it appended takes its sources' interpolated row of the fine
        prolongation (so both sides of a new crack stay in the coarse space) and their
        interpolated last solution as CG's starting guess."""
        if node_map.node_source.shape[0] == 0:
            return
        n_old = 2 * node_map.old_node_count
        S = appended_dof_map(node_map)
        self.warm_start.follow(S, n_old)
        if self.hierarchy is not None:
            self.hierarchy.follow(S, n_old)

    def solve(self, system: LinearSystem) -> SolveResult:
        """Solve ``system``. Without prescribed displacements the load goes to the device whole and
        the device zeroes the unsolved DOFs, so the host neither gathers the right-hand side nor
        scatters the solution, and the result carries the device positions and displacements
        (when the system's mesh is float64, as they are) for the analysis to read in place."""
        pattern = system.pattern
        if system.prescribed is not None:
            rhs = system.rhs
            if pattern.free_count == 0 or not np.any(rhs):
                return SolveResult(system.expand(np.zeros(pattern.free_count)))

            def stage(staged, solved):
                staged[solved] = rhs  # the other DOFs are zeroed on the device

            full, _ = self._solve(system, stage)
            return SolveResult(system.expand(full[pattern.solved]))
        node_load = system.node_load
        if node_load.shape != (pattern.node_count, 2):
            raise ValueError(f"warp-amg: the load is {node_load.shape}, the pattern has {pattern.node_count} nodes")
        if pattern.free_count == 0 or not np.any(node_load):  # no set-up, the warm start kept
            return SolveResult(np.zeros((pattern.node_count, 2)))

        load = node_load.reshape(-1)

        def stage_load(staged, solved):
            parallel.host_rows(lambda a, b: np.copyto(staged[a:b], load[a:b]), load.shape[0])

        full, (xd, x) = self._solve(system, stage_load)
        u = np.empty_like(full)  # the download buffer's copy, which the next solve overwrites
        parallel.host_rows(lambda a, b: np.copyto(u[a:b], full[a:b]), full.shape[0])
        u = u.reshape(-1, 2)
        if system.mesh.dtype != np.float64:
            return SolveResult(u)
        view = wp.array(ptr=x.ptr, dtype=krylov.vec2d, shape=(xd.shape[0],), device=x.device, copy=False)
        return SolveResult(u, device_position=xd, device_displacement=view)

    # -- the solve -------------------------------------------------------------------------
    def _solve(self, system: LinearSystem, stage: Callable) -> tuple:
        """CG for the right-hand side ``stage`` writes into the (2N,) host staging buffer at the
        solved DOFs (the device zeroes the others). Returns the solution over every DOF (a view of
        the download buffer) and the device (positions, solution)."""
        pattern = system.pattern
        phases = self.stats.last_phases = {"capture": 0.0}
        t0 = time.perf_counter()
        solved = pattern.solved  # the pattern's own flags (reduce and expand read them too)
        mask = self._mask_for(pattern)
        if self._stale or self.hierarchy is None or not self._serves(mask):
            self._setup(system, mask)
        fine = self.fine_level(system, mask)
        ext = self._appended(mask)
        t1 = time.perf_counter()
        b = self.vectors.get("b", mask.shape[0])
        stage(self._host_buffer("b", mask.shape[0]), solved)
        self._upload(b, "b")
        krylov.zero_unmasked(b, fine.mask)
        x = self.warm_start.iterate(self.vectors, mask.shape[0], fine.mask)
        self.warm_start.previous = None  # x is CG's iterate now: the previous solution is back only on success
        t2 = time.perf_counter()
        self.stats.projected = self.warm_start.project(fine, b, x)
        ts = time.perf_counter()
        phases.update(operator=t1 - t0, upload=t2 - t1, start=ts - t2)
        iters, residual = self._run_cg(fine, b, x, ext)
        t3 = time.perf_counter()
        if not residual <= self.cg.settings.rtol and self._fresh_iterations is not None:
            self._setup(system, mask)  # stale: try fresh
            fine = self.fine_level(system, mask)
            x.zero_()
            more, residual = self._run_cg(fine, b, x, None)
            iters += more
        self._check(iters, residual)
        full = self._download(x, "x_cg")
        self.warm_start.previous = full
        self.warm_start.keep(x, fine.mask)
        phases.update(cg=t3 - ts - phases["capture"], download=time.perf_counter() - t3)
        return full, (fine.positions, x)

    def _run_cg(self, fine: FineLevel, b: wp.array, x: wp.array, ext) -> tuple:
        hierarchy = self.hierarchy
        key = self.cg.graph_key(self._hierarchy_version, self._params_key, fine, x, ext, b.shape[0],
                                hierarchy.appended_version)
        return self.cg.run(hierarchy, self.vectors, fine, b, x, ext, key, (self._hierarchy_version, ext is not None))

    def _check(self, iters: int, residual: float) -> None:
        """Record the solve; raise when it failed; decide whether the next one sets up afresh."""
        rtol = self.cg.settings.rtol
        self.stats.last_iterations, self.stats.last_residual = iters, residual
        if not np.isfinite(residual):
            raise SingularSystemError("warp-amg: CG diverged (the stiffness matrix is singular or indefinite)")
        if not residual <= rtol:
            raise SingularSystemError(f"warp-amg did not converge: relative residual {residual:.3g} > "
                                      f"{rtol:.3g} after {iters} iterations")
        if self._fresh_iterations is None:
            self._fresh_iterations = iters or None  # a solve that needed no iteration sets no baseline
            return
        self._excess += max(iters - self._fresh_iterations, 0)
        limit = self.resetup_after or resetup_after(self.device.is_cuda, self.hierarchy.mask.shape[0])
        if self._excess >= limit:
            self._stale = True  # the next solve sets up a fresh hierarchy

    def set_up(self, system: LinearSystem) -> None:
        """Build a fresh hierarchy for ``system`` now (a solve does when its policy says so)."""
        self._setup(system, system.pattern.solved.astype(np.int32))

    def _setup(self, system: LinearSystem, mask: np.ndarray) -> None:
        t0 = time.perf_counter()
        # K passed on without a name here, so that the hierarchy can let it go once PyAMG is done with it;
        # neither the pattern's cached CSR nor the COO values are kept (the set-up's peak memory)
        self.hierarchy = Hierarchy.build(self.device, self.options, system.summed_matrix(), system.node_position, mask)
        self._mask_extends_setup = mask is self._mask_host
        self._fresh_iterations, self._stale, self._excess = None, False, 0
        self._hierarchy_version += 1
        self.stats.setups += 1
        self.stats.setup_seconds += time.perf_counter() - t0
        self.stats.level_sizes = self.hierarchy.sizes

    def _mask_for(self, pattern) -> np.ndarray:
        """The (2N,) int32 mask of ``pattern``'s solved DOFs, on the host (returned) and on the
        device (``_mask_device``): kept while the pattern is the one it was made for; for its
        incremental successor (``pattern.parent``: the old DOFs keep their flags) grown by the
        appended DOFs alone, in spare room of both copies; else made afresh. A mask of new size or
        content drops the CG graph (the kernels read it)."""
        solved, n = pattern.solved, pattern.solved.shape[0]
        if self._mask_serial is not None and pattern.serial == self._mask_serial:
            return self._mask_host
        held = self._mask_buffers
        old = 0 if self._mask_host is None else self._mask_host.shape[0]
        if (self._mask_serial is None or pattern.parent != self._mask_serial or held is None or old > n
                or held[0].shape[0] < n):
            capacity = max(16, n * 5 // 4)
            host = np.zeros(capacity, dtype=np.int32)
            host[:n] = solved
            held = self._mask_buffers = (host, wp.array(host, dtype=wp.int32, device=self.device))
            self._mask_extends_setup = False  # checked against the hierarchy's flags at the next solve
        elif n > old:
            host, dev = held
            host[old:n] = solved[old:]
            wp.copy(dev, wp.array(host[old:n], dtype=wp.int32, device="cpu"), dest_offset=old, count=n - old)
        else:  # a successor without new DOFs: the same mask, the same memory
            self._mask_serial = pattern.serial
            return self._mask_host
        self._mask_host, self._mask_device = held[0][:n], held[1][:n]
        self._mask_serial = pattern.serial
        self.cg.drop_graph()
        return self._mask_host

    def _serves(self, mask: np.ndarray) -> bool:
        """Whether the hierarchy serves the mask ``mask`` (:meth:`Hierarchy.compatible`), without
        comparing the flags while the solver's mask only grew since the set-up; notes whether it
        did grow from the set-up's, for the next solve."""
        hierarchy = self.hierarchy
        if self._mask_extends_setup and mask is self._mask_host:
            return len(hierarchy.levels) > 1 or hierarchy.mask.shape[0] == mask.shape[0]
        fits = hierarchy.compatible(mask)
        self._mask_extends_setup = fits and mask is self._mask_host
        return fits

    def _appended(self, mask: np.ndarray):
        """The appended DOFs' device prolongation rows (None without them or with one level); a
        new set of them drops the graph that read the old."""
        hierarchy = self.hierarchy
        if len(hierarchy.levels) <= 1:
            return None
        version = hierarchy.appended_version
        ext = hierarchy.appended(mask)
        if hierarchy.appended_version != version:
            self.cg.drop_graph()
        return ext

    def fine_level(self, system: LinearSystem, mask: np.ndarray) -> FineLevel:
        """The fine level of ``system`` for the solved DOFs ``mask`` (2N,) int32: the positions
        uploaded into the solver's vector, its weights set from the hierarchy's fine weight."""
        x_host, mesh = system.node_position, system.mesh
        n = len(x_host)
        xd = self.vectors.get("x", n, dtype=krylov.vec2d)
        xd.assign(wp.array(np.ascontiguousarray(x_host, dtype=np.float64), dtype=krylov.vec2d,
                           device="cpu", copy=False))
        if mask is not self._mask_host and (self._mask_host is None or not np.array_equal(self._mask_host, mask)):
            self._mask_host, self._mask_device = mask.copy(), wp.array(mask, dtype=wp.int32, device=self.device)
            self._mask_serial, self._mask_buffers, self._mask_extends_setup = None, None, False
            self.cg.drop_graph()
        material, element = system.material, system.element
        count, corners = mesh.corners(system.tri_nodes, n).arrays()
        params = element_params(wp.float64, material, element)
        self._params_key = (material.E, material.A, material.t, material.nu, element)  # baked into a graph
        fine = FineLevel(xd, mesh.triangles(system.tri_nodes), params, count, corners, self._mask_device,
                         self.vectors.get("w0", 2 * n))
        fine.set_weight(self.hierarchy.fine_weight)
        return fine

    # -- host transfers --------------------------------------------------------------------
    def _host_buffer(self, name: str, n: int) -> np.ndarray:
        """A host buffer of n items for transfers of ``name``: page-locked on a GPU (copies at full
        bus speed), with spare capacity, so the DOFs a rebuild appends need no new allocation."""
        held = self._staging.get(name)
        if held is None or held.shape[0] < n:
            held = self._staging[name] = wp.zeros(max(n * 5 // 4, 16), dtype=wp.float64, device="cpu",
                                                  pinned=self.device.is_cuda)
        return held.numpy()[:n]

    def _upload(self, dev: wp.array, name: str) -> None:
        wp.copy(dev, self._staging[name], count=dev.shape[0])

    def _download(self, dev: wp.array, name: str) -> np.ndarray:
        """``dev`` on the host: a view of the staging buffer of ``name``, valid until the next
        download of that name (solve hands on copies of it)."""
        host = self._host_buffer(name, dev.shape[0])
        wp.copy(self._staging[name], dev, count=dev.shape[0])
        wp.synchronize_device(self.device)
        return host
