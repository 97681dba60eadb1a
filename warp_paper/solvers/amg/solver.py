"""warp-amg: conjugate gradient on the device, preconditioned by a smoothed-aggregation AMG V-cycle.

The solve lives on the Warp device (the GPU when present): the fine-level product K v is
matrix-free (kernels/solvers/krylov.py gathers the element rows per node from the positions, so a rebuild
or a moved node needs no reassembly), and the V-cycle's coarse levels are CSR matrices built once
by PyAMG's smoothed aggregation on the host, with the rigid-body modes as near-null space, and
uploaded. Between set-ups the hierarchy is reused as a preconditioner of the changed matrix: the
nodes move a little every step in paper mode and a rebuild changes a few rows and appends DOFs
(which the fine-level Jacobi sweep alone covers), so CG converges in a few more iterations. The
hierarchy is rebuilt when the iterations grow past ``resetup_growth`` times those right after the
last set-up, when the set of solved DOFs changes other than by appending, and before giving up on
a solve that did not converge.

CG starts from the previous solution (new DOFs at 0) and keeps alpha, beta and the residual norm
on the device; on a GPU one iteration is captured as a CUDA graph and replayed, the host reading
the residual every ``check_every`` iterations.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import warp as wp

from warp_paper.kernels.solvers import krylov
from warp_paper.kernels.fem.material import make_material_params

from ...fem.pattern import StiffnessPattern
from ...errors import SingularSystemError

__all__ = ["WarpAMGSolver", "AMGStats"]


@dataclass
class AMGStats:
    """What the solver has done: set-ups (and their seconds), the last solve's iterations and
    relative residual, the hierarchy's level sizes."""

    setups: int = 0
    setup_seconds: float = 0.0
    last_iterations: int = 0
    last_residual: float = 0.0
    factorizations: int = 0  # the solver interface's field (always 0: nothing is factored)
    level_sizes: tuple = ()
    eager_iterations: int = 0  # with graphs on (a GPU's default): iterations run outside one, to load kernels
    captures: int = 0  # CG iterations captured as a graph (with graphs on)
    last_phases: dict = None  # seconds of the last solve: operator, upload, capture, cg, download


@dataclass
class _Level:
    """A coarse level on the device: its matrix, the prolongation from the next level and the
    restriction to it (krylov.DeviceMatrix), the damped Jacobi scaling, and its work vectors."""

    A: krylov.DeviceMatrix | None
    P: krylov.DeviceMatrix | None
    R: krylov.DeviceMatrix | None
    w: wp.array
    b: wp.array
    x: wp.array
    x2: wp.array
    r: wp.array


def rigid_body_modes(x: np.ndarray) -> np.ndarray:
    """(2N, 3) the plane's rigid-body modes at positions x (N, 2): the two translations and the
    rotation, in interleaved (x, y) DOF order; smoothed aggregation's near-null space."""
    B = np.zeros((2 * len(x), 3))
    B[0::2, 0], B[1::2, 1] = 1.0, 1.0
    B[0::2, 2], B[1::2, 2] = -x[:, 1], x[:, 0]
    return B


class WarpAMGSolver:
    """AMG-preconditioned CG on ``analysis``' device (module docstring).

    rtol: stop at |b - K u| <= rtol |b|. max_iterations: per solve, before a fresh set-up is tried
    once and then SingularSystemError is raised. max_coarse: the coarsest level's size (solved by
    a dense inverse). omega: Jacobi damping, divided by each level's spectral radius of D^-1 A.
    resetup_growth: rebuild the hierarchy once a solve takes this many times the iterations of the
    first solve after the set-up (plus 4). check_every: iterations between residual checks on a GPU.
    sweeps: damped Jacobi sweeps on the fine level before and after the coarse correction (the
    same number both sides keeps the V-cycle symmetric, as CG needs); each costs one fine product.
    theta: the strength-of-connection threshold of the aggregation (PyAMG's 'symmetric' measure).
    At 0 every connection is strong and the aggregates are large; 0.1 leaves out the weak
    connections: larger and denser coarse levels (operator complexity 2.44 against 1.43 at 1e6
    triangles), but 21 cold CG iterations to 1e-9 against 58 there (bench/bench_amg.py). Larger thresholds coarsen too slowly for these meshes (0.25: no
    convergence in 300 iterations at 2e5 triangles).
    precision: how the hierarchy's matrices (coarse levels, prolongations, restrictions) store
    their values: 'float32' (the default: a third less memory traffic per V-cycle) or 'float64'.
    Vectors, sums and the fine level stay float64. The rounded matrices are a fixed symmetric
    operator (each restriction is its prolongation's transpose, rounded alike), so the V-cycle
    stays a symmetric preconditioner and CG converges to the same rtol in the float64 system.
    """

    name = "warp-amg"
    matrix_free = True

    def __init__(self, analysis, rtol: float = 1e-9, max_iterations: int = 400, max_coarse: int = 300,
                 omega: float = 4.0 / 3.0, resetup_growth: float = 2.0, check_every: int = 4,
                 use_graph: bool | None = None, sweeps: int = 1, theta: float = 0.1,
                 precision: str = "float32"):
        if isinstance(sweeps, bool) or not isinstance(sweeps, int) or sweeps < 1:
            raise ValueError(f"warp-amg: sweeps must be an integer >= 1, got {sweeps!r}")
        if isinstance(theta, bool) or not isinstance(theta, (int, float)) or not 0.0 <= theta < 1.0:
            raise ValueError(f"warp-amg: theta must be a number in [0, 1), got {theta!r}")
        if precision not in ("float32", "float64"):
            raise ValueError(f"warp-amg: precision must be float32 or float64, got {precision!r}")
        self.sweeps, self.theta, self.precision = sweeps, float(theta), precision
        self.analysis = analysis
        self.device = wp.get_device(analysis.device)
        self.rtol, self.max_iterations, self.max_coarse = rtol, max_iterations, max_coarse
        self.omega, self.resetup_growth = omega, resetup_growth
        self.check_every = check_every if self.device.is_cuda else 1
        self.use_graph = self.device.is_cuda if use_graph is None else use_graph
        self.stats = AMGStats()
        self._levels: list = []
        self._coarse_inverse = None
        self._mask_host = None  # (2N_setup,) int32 mask the hierarchy was built for
        self._fine_weight = 1.0
        self._P0 = None  # host CSR of the fine prolongation over the set-up's 2N DOFs
        self._P0_ext = None  # host CSR rows of the DOFs appended since (interpolated from their sources)
        self._ext_device = None  # (mask tail, P_ext, R_ext): the appended DOFs' DeviceMatrix pair
        self._fresh_iterations = None
        self._stale = False
        self._previous = None  # host (2N,) last solution; its device copy is CG's next starting guess
        self._appended = []  # host starting values of the DOFs rebuilds appended since (remap)
        self._vectors: dict = {}
        self._graph = None
        self._graph_key = None
        self._params_key = None
        self._loaded = None  # the kernel set (_kernel_set) whose modules an eager iteration has loaded
        self._version = 0
        self._solved_for = None  # (host positions, their device copy, the solution) of the last solve

    # -- set-up ------------------------------------------------------------------------------
    def _setup(self, pattern: StiffnessPattern, values: np.ndarray, x: np.ndarray, mask: np.ndarray) -> None:
        import pyamg
        import scipy.sparse as sp
        from pyamg.util.linalg import approximate_spectral_radius

        t0 = time.perf_counter()
        n_full = mask.shape[0]
        solved = np.flatnonzero(mask)  # full index of each reduced DOF (ascending)
        K = pattern.to_scipy(values).copy()  # a copy: the pattern caches its CSR
        K.sum_duplicates()
        B = rigid_body_modes(x)
        ml = pyamg.smoothed_aggregation_solver(K, B=B[solved], max_coarse=self.max_coarse, max_levels=12, keep=False,
                                               strength=("symmetric", {"theta": self.theta}))
        dev = self.device
        matrix = self._matrix

        def weight(A):
            # rho(D^-1 A) through the symmetric D^-1/2 A D^-1/2 (same spectrum): dense when small.
            d = A.diagonal()
            d = np.where(d > 0, d, np.inf)  # a zero column of P (a rank-deficient aggregate): not smoothed
            s = sp.diags(1.0 / np.sqrt(d))
            S = (s @ A @ s).tocsr()
            if S.shape[0] <= 400:
                rho = float(np.linalg.eigvalsh(S.toarray())[-1])
            else:
                rho = approximate_spectral_radius(S, symmetric=True)
            return self.omega / rho, d

        self._fine_weight = weight(K)[0]
        if len(ml.levels) > 1:
            # the fine level runs over all 2N DOFs: P0's rows go to the solved DOFs, the rest stay 0
            P0 = ml.levels[0].P.tocoo()
            P0 = sp.csr_matrix((P0.data, (solved[P0.row], P0.col)), shape=(n_full, P0.shape[1]))
            P0.sort_indices()
            self._P0 = P0
            self._P0_device = matrix(P0)
        self._P0_ext, self._ext_device = None, None
        levels = []
        for k, lvl in enumerate(ml.levels):
            last = k == len(ml.levels) - 1
            w, d = weight(lvl.A) if k > 0 else (None, None)
            size = lvl.A.shape[0]
            vec = [wp.zeros(size, dtype=wp.float64, device=dev) for _ in range(4)]
            levels.append(_Level(A=matrix(lvl.A) if k > 0 else None,
                                 P=None if last else (matrix(lvl.P) if k > 0 else None),
                                 R=None if last else matrix((P0 if k == 0 else lvl.P).T),
                                 w=wp.array(w / d, dtype=wp.float64, device=dev) if k > 0 else None,
                                 b=vec[0], x=vec[1], x2=vec[2], r=vec[3]))
        coarse = ml.levels[-1].A.toarray()
        if len(ml.levels) == 1:  # the whole system is the coarsest level: embed it in the 2N DOFs
            full = np.eye(n_full)
            full[np.ix_(solved, solved)] = coarse
            coarse = full
        self._coarse_inverse = wp.array(np.linalg.pinv(coarse, hermitian=True), dtype=wp.float64, device=dev)
        self._levels = levels
        self._mask_host = mask.copy()
        self._fresh_iterations, self._stale = None, False
        self._version += 1
        self.stats.setups += 1
        self.stats.setup_seconds += time.perf_counter() - t0
        self.stats.level_sizes = tuple(lvl.A.shape[0] for lvl in ml.levels)

    def remap(self, node_map) -> None:
        """Follow a rebuild: a DOF it appended takes its sources' interpolated row of the fine
        prolongation (so both sides of a new crack stay in the coarse space) and their
        interpolated last solution as CG's starting guess."""
        import scipy.sparse as sp

        k = int(node_map.node_source.shape[0])
        if k == 0:
            return
        n_old = 2 * node_map.old_node_count
        src, w = node_map.node_source, node_map.node_weight
        rows = np.repeat(np.arange(2 * k), 2)
        dof = np.stack([2 * src[:, 0], 2 * src[:, 1]], axis=1)  # (k, 2) x-DOFs of the two sources
        cols = np.concatenate([dof[:, None, :], dof[:, None, :] + 1], axis=1).reshape(-1)
        vals = np.repeat(np.stack([1.0 - w, w], axis=1), 2, axis=0).reshape(-1)
        S = sp.csr_matrix((vals, (rows, cols)), shape=(2 * k, n_old))
        prev, known = self._previous, self._known_dofs()
        if prev is not None and known == n_old:
            start = S[:, : prev.shape[0]] @ prev
            if known > prev.shape[0]:
                start += S[:, prev.shape[0]:] @ np.concatenate(self._appended)
            self._appended.append(start)
        else:
            self._previous, self._appended = None, []  # lost track: the next solve starts from 0
        if self._P0 is not None and self._mask_host is not None:
            n_base = self._P0.shape[0]
            if n_old < n_base:
                return
            new = S[:, :n_base] @ self._P0
            if self._P0_ext is not None and n_old > n_base:
                new = new + S[:, n_base:] @ self._P0_ext
            self._P0_ext = new.tocsr() if self._P0_ext is None else sp.vstack([self._P0_ext, new]).tocsr()
            self._ext_device = None

    def _prolongation_ext(self, mask: np.ndarray):
        """(P_ext, R_ext) on the device for the appended DOFs (rows of unsolved DOFs zeroed)."""
        import scipy.sparse as sp

        n_base = self._P0.shape[0]
        if mask.shape[0] == n_base:
            return None
        if self._P0_ext is None:
            self._P0_ext = sp.csr_matrix((0, self._P0.shape[1]))
        held = self._ext_device
        tail = mask[n_base:]
        if held is None or not np.array_equal(held[0], tail):
            ext = self._P0_ext[: tail.shape[0]]
            if ext.shape[0] < tail.shape[0]:  # appended without a remap: those DOFs get no coarse row
                ext = sp.vstack([ext, sp.csr_matrix((tail.shape[0] - ext.shape[0], ext.shape[1]))]).tocsr()
            ext = (sp.diags(tail.astype(np.float64)) @ ext).tocsr()
            # The restriction has a row per coarse DOF, few of them nonempty: compressed rows. Both
            # layouts are fixed, whatever the sizes, so that the CG graph's kernels stay the same.
            held = self._ext_device = (tail.copy(), self._matrix(ext, layout="sell"),
                                       self._matrix(ext.T, layout="rows"))
            self._graph = None
        return held[1], held[2]

    def _matrix(self, M, layout: str | None = None) -> krylov.DeviceMatrix:
        """A hierarchy matrix (scipy sparse) on the device, its values in ``precision``."""
        return krylov.DeviceMatrix(M, self.device, dtype=np.dtype(self.precision), layout=layout)

    def _compatible(self, mask: np.ndarray) -> bool:
        old = self._mask_host
        if old is None or (len(self._levels) == 1 and old.shape[0] != mask.shape[0]):
            return False  # a single dense level covers exactly the DOFs it was set up for
        return old.shape[0] <= mask.shape[0] and np.array_equal(old, mask[: old.shape[0]])

    # -- device vectors ----------------------------------------------------------------------
    def _vector(self, name: str, n: int) -> wp.array:
        held = self._vectors.get(name)
        if held is None or held.shape[0] != n:
            held = self._vectors[name] = wp.zeros(n, dtype=wp.float64, device=self.device)
            self._graph = None
        return held

    # -- the solve ---------------------------------------------------------------------------
    def solve(self, pattern: StiffnessPattern, values, rhs: np.ndarray, key=None, touched_nodes=None,
              matvec=None, operator=None) -> np.ndarray:
        """Solve K_ff u = rhs. ``values``: the COO values, or a callable returning them (called
        only for a set-up). ``operator``: (node_position, tri_nodes, material, element) of K."""
        if operator is None:
            raise ValueError("warp-amg needs the operator (node_position, tri_nodes, material, element)")
        self._solved_for = None
        if pattern.free_count == 0 or not np.any(rhs):
            return np.zeros(pattern.free_count)

        def stage(staged, solved):
            staged[solved] = rhs  # the other DOFs are zeroed on the device

        return self._solve(pattern, values, stage, operator)[pattern.solved]

    def solve_full(self, pattern: StiffnessPattern, values, node_load: np.ndarray, key=None, touched_nodes=None,
                   operator=None) -> np.ndarray:
        """The solve of :meth:`solve` for the right-hand side ``node_load`` (N, 2) at the solved
        DOFs, returned over every DOF: (N, 2), 0 at the DOFs not solved for. The load goes to the
        device whole and the device zeroes the other DOFs, so the host neither gathers the
        right-hand side nor scatters the solution (two passes over the DOFs each)."""
        if operator is None:
            raise ValueError("warp-amg needs the operator (node_position, tri_nodes, material, element)")
        n = 2 * pattern.node_count
        if node_load.shape != (pattern.node_count, 2):
            raise ValueError(f"solve_full: the load is {node_load.shape}, the pattern has {pattern.node_count} nodes")
        self._solved_for = None
        if pattern.free_count == 0 or not np.any(node_load):
            # as solve() does for a zero right-hand side: no set-up, the warm start kept
            return np.zeros((pattern.node_count, 2))

        def stage(staged, solved):
            staged[:] = node_load.reshape(n)

        return self._solve(pattern, values, stage, operator).copy().reshape(-1, 2)

    def _solve(self, pattern: StiffnessPattern, values, stage, operator) -> np.ndarray:
        """CG for the right-hand side ``stage`` writes into the (2N,) host staging buffer at the
        solved DOFs (the device zeroes the others); the solution over every DOF (a view of the
        download buffer)."""
        x_host, tri_nodes, material, element = operator
        phases = self.stats.last_phases = {"capture": 0.0}
        t0 = time.perf_counter()
        solved = pattern.solved  # the pattern's own flags (reduce and expand read them too)
        mask = solved.astype(np.int32)
        if self._stale or not self._compatible(mask):
            self._setup(pattern, self._values(values), x_host, mask)
        fine = self._fine(x_host, tri_nodes, material, element, mask)
        ext = self._prolongation_ext(mask) if len(self._levels) > 1 else None
        t1 = time.perf_counter()
        b = self._vector("b", mask.shape[0])
        stage(self._staging("b", mask.shape[0]), solved)
        self._upload(b, "b")
        krylov.zero_unmasked(b, fine[5])
        x = self._start(mask.shape[0], fine[5])
        self._previous = None  # x is CG's iterate now: the previous solution is back only on success
        t2 = time.perf_counter()
        phases.update(operator=t1 - t0, upload=t2 - t1)
        iters, residual = self._pcg(fine, b, x, ext)
        t3 = time.perf_counter()
        if not residual <= self.rtol and self._fresh_iterations is not None:
            self._setup(pattern, self._values(values), x_host, mask)  # stale: try fresh
            fine = self._fine(x_host, tri_nodes, material, element, mask)
            x.zero_()
            more, residual = self._pcg(fine, b, x, None)
            iters += more
        self.stats.last_iterations, self.stats.last_residual = iters, residual
        if not np.isfinite(residual):
            raise SingularSystemError("warp-amg: CG diverged (the stiffness matrix is singular or indefinite)")
        if not residual <= self.rtol:
            raise SingularSystemError(f"warp-amg did not converge: relative residual {residual:.3g} > "
                                      f"{self.rtol:.3g} after {iters} iterations")
        if self._fresh_iterations is None:
            self._fresh_iterations = iters or None  # a solve that needed no iteration sets no baseline
        elif iters > self.resetup_growth * self._fresh_iterations + 4:
            self._stale = True  # the next solve sets up a fresh hierarchy
        full = self._download(x, "x_cg")
        self._previous = full
        self._solved_for = (x_host, fine[0], x)
        phases.update(cg=t3 - t2 - phases["capture"], download=time.perf_counter() - t3)
        return full

    def device_state(self, node_position: np.ndarray):
        """(positions, displacements) as (N,) float64 vec2 device arrays, straight from the last
        solve, when it was for ``node_position`` (the same host array): the analysis can read
        them in place instead of uploading both again. The displacements are the solve's full
        vector (0 at every unsolved DOF), so they equal the step's host displacements wherever
        no prescribed displacement fills the fixed DOFs (the caller checks that). Valid until the
        next solve; None otherwise."""
        held = self._solved_for
        if held is None or held[0] is not node_position:
            return None
        _, xd, u = held
        view = wp.array(ptr=u.ptr, dtype=krylov.vec2d, shape=(xd.shape[0],), device=u.device, copy=False)
        return xd, view

    @staticmethod
    def _values(values) -> np.ndarray:
        values = values() if callable(values) else values
        if values is None:
            raise ValueError("warp-amg sets up its hierarchy from the stiffness values: pass them (or a callable)")
        return values

    def _fine(self, x_host, tri_nodes, material, element, mask):
        a = self.analysis
        n = len(x_host)
        xd = self._vectors.get("x")
        if xd is None or xd.shape[0] != n:
            xd = self._vectors["x"] = wp.zeros(n, dtype=krylov.vec2d, device=self.device)
            self._graph = None
        xd.assign(wp.array(np.ascontiguousarray(x_host, dtype=np.float64), dtype=krylov.vec2d,
                           device="cpu", copy=False))
        md = self._vectors.get("mask")
        if md is None or not np.array_equal(md[0], mask):
            md = self._vectors["mask"] = (mask.copy(), wp.array(mask, dtype=wp.int32, device=self.device))
            self._graph = None
        tri = a._tri_nodes(tri_nodes)
        count, corners = a._node_corners(tri_nodes, n)
        params = make_material_params(wp.float64, material.E, material.A, material.t, material.nu, element)
        self._params_key = (material.E, material.A, material.t, material.nu, element)  # baked into a graph
        w = self._vector("w0", 2 * n)
        krylov.fine_diagonal(xd, tri, params, count, corners, md[1], self._fine_weight, w)
        return (xd, tri, params, count, corners, md[1], w)

    def _staging(self, name: str, n: int) -> np.ndarray:
        """A host buffer of n items for transfers of ``name``: page-locked on a GPU (copies at full
        bus speed), with spare capacity, so the DOFs a rebuild appends need no new allocation."""
        held = self._vectors.get("host_" + name)
        if held is None or held.shape[0] < n:
            held = self._vectors["host_" + name] = wp.zeros(max(n * 5 // 4, 16), dtype=wp.float64, device="cpu",
                                                            pinned=self.device.is_cuda)
        return held.numpy()[:n]

    def _upload(self, dev: wp.array, name: str) -> None:
        wp.copy(dev, self._vectors["host_" + name], count=dev.shape[0])

    def _download(self, dev: wp.array, name: str) -> np.ndarray:
        """``dev`` on the host: a view of the staging buffer of ``name``, valid until the next
        download of that name (solve and solve_full hand on copies of it)."""
        host = self._staging(name, dev.shape[0])
        wp.copy(self._vectors["host_" + name], dev, count=dev.shape[0])
        wp.synchronize_device(self.device)
        return host

    def _known_dofs(self) -> int:
        """DOFs with a starting value: the last solution's and those appended since."""
        if self._previous is None:
            return 0
        return self._previous.shape[0] + sum(a.shape[0] for a in self._appended)

    def _start(self, n_full: int, mask: wp.array) -> wp.array:
        """CG's first iterate: the previous solution, still on the device in the last solve's
        vector, grown by the values remap gave the appended DOFs (only those are uploaded), else
        0; zero at the unsolved DOFs, so that CG leaves them exactly 0."""
        held = self._vectors.get("x_cg")
        if self._previous is None or held is None:
            x = self._vector("x_cg", n_full)
            x.zero_()
        elif held.shape[0] == n_full:
            x = held  # it holds the last solution
        else:
            x = wp.zeros(n_full, dtype=wp.float64, device=self.device)
            k = min(held.shape[0], n_full)
            wp.copy(x, held, count=k)
            if self._appended and n_full > k:
                tail = np.concatenate(self._appended)[: n_full - k]
                wp.copy(x, wp.array(tail, dtype=wp.float64, device="cpu"), dest_offset=k, count=tail.shape[0])
            self._vectors["x_cg"], self._graph = x, None
        self._appended = []
        krylov.zero_unmasked(x, mask)
        return x

    def _apply_fine(self, fine, v, b, w, mode, out):
        xd, tri, params, count, corners, mask, _ = fine
        krylov.fine_apply(xd, tri, params, count, corners, mask, v, b, w, mode, out)

    def _extra_sweeps(self, fine, x, b, w, scratch) -> None:
        """The fine-level sweeps beyond the first: x <- x + w (b - K x), through ``scratch``."""
        for _ in range(self.sweeps - 1):
            self._apply_fine(fine, x, b, w, 2, scratch)
            wp.copy(x, scratch)

    def _vcycle(self, fine, b0, z, ext) -> None:
        """z = M^-1 b0: one V-cycle, one damped Jacobi sweep before and after each coarse correction."""
        levels = self._levels
        w0 = fine[6]
        if len(levels) == 1:
            krylov.dense_apply(self._coarse_inverse, b0, z)
            return
        n_full = b0.shape[0]
        top = levels[0]
        x0, r0 = self._vector("v_x0", n_full), self._vector("v_r0", n_full)
        krylov.scale(w0, b0, x0)  # the first sweep, from 0
        self._extra_sweeps(fine, x0, b0, w0, r0)
        self._apply_fine(fine, x0, b0, w0, 1, r0)
        n_base = self._P0.shape[0]
        top.R.apply(r0, r0, r0, 0, levels[1].b)
        if ext is not None:  # the appended DOFs' share of the restriction
            tail = r0[n_base:]
            ext[1].apply(tail, levels[1].b, tail, 3, levels[1].b)
        for k in range(1, len(levels) - 1):
            lv, nxt = levels[k], levels[k + 1]
            krylov.scale(lv.w, lv.b, lv.x)
            lv.A.apply(lv.x, lv.b, lv.w, 1, lv.r)
            lv.R.apply(lv.r, lv.r, lv.r, 0, nxt.b)
        last = levels[-1]
        krylov.dense_apply(self._coarse_inverse, last.b, last.x2)
        for k in range(len(levels) - 2, 0, -1):
            lv, nxt = levels[k], levels[k + 1]
            lv.P.apply(nxt.x2, lv.x, lv.x, 3, lv.x)
            lv.A.apply(lv.x, lv.b, lv.w, 2, lv.x2)
        head = x0[:n_base] if n_full > n_base else x0
        self._P0_device.apply(levels[1].x2, head, head, 3, head)
        if ext is not None:
            tail = x0[n_base:]
            ext[0].apply(levels[1].x2, tail, tail, 3, tail)
        self._extra_sweeps(fine, x0, b0, w0, r0)
        self._apply_fine(fine, x0, b0, w0, 2, z)

    def _iteration(self, fine, x, r, z, p, ap, s, ext) -> None:
        """One CG iteration, all on the device (no host synchronisation, so it can be captured)."""
        self._apply_fine(fine, p, p, p, 0, ap)
        krylov.dot(p, ap, s["pap"])
        krylov.cg_step(x, r, p, ap, s["rz"], s["pap"], s["rr"])
        self._vcycle(fine, r, z, ext)
        krylov.dot(r, z, s["rz_new"])
        krylov.cg_direction(p, z, s["rz_new"], s["rz"])
        krylov.copy_scalar(s["rz_new"], s["rz"])

    def _kernel_set(self, ext) -> tuple:
        """What decides which kernel modules a CG iteration launches: the hierarchy (its version
        fixes its matrices' layouts) and whether there are appended DOFs (their matrices' layouts
        are fixed, see _prolongation_ext)."""
        return self._version, ext is not None

    def _graph_key_of(self, fine, x, ext, n) -> tuple:
        """What a captured CG iteration depends on beyond the solver's own work vectors (whose
        reallocation drops the graph): the arrays it reads by address and size, the material
        values passed by value, the hierarchy, and the appended DOFs' matrices (whose rebuild
        drops the graph too). Equal keys replay the same launches on the same memory, whether or
        not the arrays are the same Python objects (the corner table is sliced anew per call)."""
        arrays = (fine[0], fine[1], fine[3], fine[4], fine[5], fine[6], x)
        return (self._version, n, self._params_key, tuple((a.ptr, a.shape) for a in arrays),
                None if ext is None else id(self._ext_device))

    def _capture(self, iteration, graph_key) -> None:
        t0 = time.perf_counter()
        with wp.ScopedCapture(device=self.device, force_module_load=False) as capture:
            iteration()
        self._graph, self._graph_key = capture.graph, graph_key
        self.stats.captures += 1
        self.stats.last_phases["capture"] += time.perf_counter() - t0

    def _pcg(self, fine, b, x, ext) -> tuple:
        """CG from x; returns (iterations, relative residual)."""
        n = b.shape[0]
        r, z, p, ap = (self._vector(k, n) for k in ("r", "z", "p", "ap"))
        s = {k: self._vector(k, 1) for k in ("rz", "rz_new", "pap", "rr", "bb")}
        krylov.dot(b, b, s["bb"])
        bnorm = float(np.sqrt(s["bb"].numpy()[0]))
        if bnorm == 0.0:  # no load on the solved DOFs: the solution is 0
            x.zero_()
            return 0, 0.0
        self._apply_fine(fine, x, b, b, 1, r)
        krylov.dot(r, r, s["rr"])
        residual = float(np.sqrt(s["rr"].numpy()[0])) / bnorm
        if residual <= self.rtol:
            return 0, residual
        self._vcycle(fine, r, z, ext)
        wp.copy(p, z)
        krylov.dot(r, z, s["rz"])

        def iteration():
            self._iteration(fine, x, r, z, p, ap, s, ext)

        graph_key = self._graph_key_of(fine, x, ext, n)
        kernels = self._kernel_set(ext)
        iters = 0
        while iters < self.max_iterations:
            if self.use_graph and self._graph is not None and self._graph_key == graph_key:
                for _ in range(self.check_every):
                    wp.capture_launch(self._graph)
                iters += self.check_every
            elif self.use_graph and self._loaded == kernels:
                # Only the arrays changed (a rebuild, new DOFs): the modules are loaded, so capture at once;
                # the loop replays the new graph next (an eager iteration would launch it all twice).
                self._capture(iteration, graph_key)
                continue
            else:
                iteration()  # eager: also loads the kernels' modules before a capture
                iters += 1
                if self.use_graph:
                    self.stats.eager_iterations += 1
                    self._capture(iteration, graph_key)
                    self._loaded = kernels
            residual = float(np.sqrt(s["rr"].numpy()[0])) / bnorm
            if not residual > self.rtol:  # converged, or NaN (reported by the caller)
                break
        return iters, residual
