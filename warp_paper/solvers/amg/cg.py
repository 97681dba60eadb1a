"""warp-amg's conjugate-gradient loop on the device, preconditioned by the V-cycle.

CG keeps alpha, beta and the residual norm on the device, so an iteration needs no host
synchronisation: on a GPU one iteration is captured as a CUDA graph and replayed, the host reading
the residual every ``check_every`` iterations. A graph reads its arrays by address, so it is
replayed only while nothing it reads was reallocated (the work vectors drop it when they are) and
its key (:meth:`PreconditionedCG.graph_key`) is unchanged.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Optional

import numpy as np
import warp as wp

from warp_paper.kernels.solvers import krylov
from warp_paper.kernels.solvers.krylov import Product

from .fine import FineLevel
from .hierarchy import AppendedRows, Hierarchy
from .vectors import DeviceVectors

__all__ = ["CGSettings", "CGVectors", "PreconditionedCG"]

_SCALARS = ("rz", "rz_new", "pap", "rr", "bb")


@dataclass
class CGSettings:
    """rtol: stop at |b - K u| <= rtol |b|. max_iterations: per loop. check_every: iterations
    between residual checks when graphs replay. use_graph: capture and replay an iteration.
    sweeps: the V-cycle's fine-level sweeps each side."""

    rtol: float
    max_iterations: int
    check_every: int
    use_graph: bool
    sweeps: int


@dataclass(eq=False)
class CGVectors:
    """The vectors of one CG loop: r, z, p, Ap over the DOFs, and the device scalars."""

    r: wp.array
    z: wp.array
    p: wp.array
    ap: wp.array
    s: dict

    @classmethod
    def of(cls, vectors: DeviceVectors, n: int) -> "CGVectors":
        """The solver's CG vectors for n DOFs (the scalars: rz, rz_new, pap, rr, bb)."""
        return cls(*(vectors.get(k, n) for k in ("r", "z", "p", "ap")), {k: vectors.get(k, 1) for k in _SCALARS})


class PreconditionedCG:
    """The CG loop and its captured graph (module docstring).

    stats: the solver's AMGStats, whose eager_iterations, captures and last_phases['capture'] this
    loop counts.
    """

    def __init__(self, device: wp.Device, settings: CGSettings, stats):
        self.device, self.settings, self.stats = device, settings, stats
        self.graph = None
        self._graph_key: Optional[tuple] = None
        self._loaded: Optional[tuple] = None  # the kernel set whose modules an eager iteration has loaded

    def drop_graph(self) -> None:
        """Forget the captured iteration (an array it reads was reallocated)."""
        self.graph = None

    @staticmethod
    def graph_key(hierarchy_version: int, params_key: tuple, fine: FineLevel, x: wp.array, ext, n: int,
                  appended_version: int) -> tuple:
        """What a captured CG iteration depends on beyond the work vectors (whose reallocation
        drops the graph): the arrays it reads by address and size, the material values passed by
        value, the hierarchy, and the appended DOFs' matrices. Equal keys replay the same launches
        on the same memory, whether or not the arrays are the same Python objects (the corner
        table is sliced anew per call)."""
        arrays = fine.addressed() + (x,)
        return (hierarchy_version, n, params_key, tuple((a.ptr, a.shape) for a in arrays),
                None if ext is None else appended_version)

    def run(self, hierarchy: Hierarchy, vectors: DeviceVectors, fine: FineLevel, b: wp.array, x: wp.array,
            ext: Optional[AppendedRows], graph_key: tuple, kernels: tuple) -> tuple:
        """CG from x for K x = b; returns (iterations, relative residual). ``kernels``: what
        decides which kernel modules an iteration launches (a graph is captured at once, without
        an eager iteration, once they are loaded)."""
        n = b.shape[0]
        work = CGVectors.of(vectors, n)
        bnorm = self._start(hierarchy, vectors, fine, b, x, ext, work)
        if bnorm is None:
            return 0, 0.0
        residual = _norm(work.s["rr"]) / bnorm
        if residual <= self.settings.rtol:
            return 0, residual
        # The iteration begins with the V-cycle (:meth:`iteration`): from p = 0 its first direction
        # is z itself, so the first V-cycle is the graph's too, not an eager one before the loop.
        work.p.zero_()
        work.s["rz"].fill_(1.0)
        return self._loop(lambda: self.iteration(hierarchy, vectors, fine, x, work, ext), work, bnorm, residual,
                          graph_key, kernels)

    def _start(self, hierarchy, vectors, fine, b, x, ext, work) -> Optional[float]:
        """|b|, and the first residual r = b - K x (None, x = 0, when b = 0: no load on the solved DOFs).
        Both are launched before |b| is read, so the host waits for the device once."""
        krylov.dot(b, b, work.s["bb"])
        fine.apply(x, b, b, Product.RESIDUAL, work.r)
        krylov.dot(work.r, work.r, work.s["rr"])
        bnorm = _norm(work.s["bb"])
        if bnorm == 0.0:
            x.zero_()
            return None
        return bnorm

    def _loop(self, iteration, work: CGVectors, bnorm: float, residual: float, graph_key: tuple,
              kernels: tuple) -> tuple:
        settings = self.settings
        iters = 0
        while iters < settings.max_iterations:
            if settings.use_graph and self.graph is not None and self._graph_key == graph_key:
                for _ in range(settings.check_every):
                    wp.capture_launch(self.graph)
                iters += settings.check_every
            elif settings.use_graph and self._loaded == kernels:
                # Only the arrays changed (a rebuild, new DOFs): the modules are loaded, so capture at once;
                # the loop replays the new graph next (an eager iteration would launch it all twice).
                self._capture(iteration, graph_key)
                continue
            else:
                iteration()  # eager: also loads the kernels' modules before a capture
                iters += 1
                if settings.use_graph:
                    self.stats.eager_iterations += 1
                    self._capture(iteration, graph_key)
                    self._loaded = kernels
            residual = _norm(work.s["rr"]) / bnorm
            if not residual > settings.rtol:  # converged, or NaN (reported by the caller)
                break
        return iters, residual

    def iteration(self, hierarchy: Hierarchy, vectors: DeviceVectors, fine: FineLevel, x: wp.array, work: CGVectors,
                   ext) -> None:
        """One CG iteration, all on the device (no host synchronisation, so it can be captured):
        z = M r, the direction p = z + (r.z / rz) p, then x and r along it (|r|^2 into rr). It
        starts from the preconditioning, so that a converged loop leaves no V-cycle unused."""
        s = work.s
        hierarchy.vcycle(fine, work.r, work.z, ext, vectors, self.settings.sweeps)
        krylov.dot(work.r, work.z, s["rz_new"])
        krylov.cg_direction(work.p, work.z, s["rz_new"], s["rz"])
        krylov.copy_scalar(s["rz_new"], s["rz"])
        fine.apply(work.p, work.p, work.p, Product.MULTIPLY, work.ap)
        krylov.dot(work.p, work.ap, s["pap"])
        krylov.cg_step(x, work.r, work.p, work.ap, s["rz"], s["pap"], s["rr"])

    def _capture(self, iteration, graph_key: tuple) -> None:
        t0 = time.perf_counter()
        with wp.ScopedCapture(device=self.device, force_module_load=False) as capture:
            iteration()
        self.graph, self._graph_key = capture.graph, graph_key
        self.stats.captures += 1
        self.stats.last_phases["capture"] += time.perf_counter() - t0


def _norm(squared: wp.array) -> float:
    return float(np.sqrt(squared.numpy()[0]))
