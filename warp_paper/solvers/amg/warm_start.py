"""warp-amg's warm start: CG begins from the last solution, followed through rebuilds, or from the
best combination of the solutions since the last rebuild (docs/method.md section 13.4)."""

from __future__ import annotations

from typing import Optional

import numpy as np
import warp as wp

from warp_paper.kernels.solvers import krylov
from warp_paper.kernels.solvers.krylov import Product

from ..history import DEPTH, projected
from .fine import FineLevel
from .vectors import DeviceVectors

__all__ = ["WarmStart"]


class WarmStart:
    """The last solution and the starting values of the DOFs rebuilds appended since, and device
    copies of the last ``depth`` (at most 3) solutions since the last rebuild, from which
    :meth:`project` makes CG's start.

    previous: host (2N,) last solution, None when lost (a failed solve, a rebuild that could not
    be followed): the next solve then starts from 0. Its device copy stays in the solver's CG
    vector ``x_cg``, which is CG's next starting iterate. kept: the device copies (2N,), newest
    last. A rebuild drops them: after a tear the projection's launches and its synchronisation
    cost more than it saves (the released stress around the new crack is in no past solution:
    docs/method.md section 13.4).
    """

    def __init__(self, depth: int = DEPTH):
        if not 1 <= depth <= 3:
            raise ValueError(f"warp-amg keeps 1 to 3 solutions, not {depth}")
        self.previous: Optional[np.ndarray] = None
        self._appended: list[np.ndarray] = []
        self.depth = depth
        self.kept: list[wp.array] = []
        self._kept_mask: Optional[wp.array] = None  # the DOF mask the kept solutions are zero outside
        self._products: list[wp.array] = []  # K times each kept solution (the projection's)
        self._dots: Optional[wp.array] = None

    def keep(self, x: wp.array, mask: wp.array) -> None:
        """Keep a device copy of the solution ``x`` (zero where ``mask`` is), dropping the oldest
        beyond ``depth``."""
        if self._kept_mask is not mask:
            self.kept, self._kept_mask = [], mask
        self.kept = [*self.kept[1 - self.depth:], wp.clone(x)] if self.depth > 1 else [wp.clone(x)]

    def known_dofs(self) -> int:
        """DOFs with a starting value: the last solution's and those appended since."""
        if self.previous is None:
            return 0
        return self.previous.shape[0] + sum(a.shape[0] for a in self._appended)

    def follow(self, S, n_old: int) -> None:
        """A rebuild appended DOFs of values ``S`` (2k, n_old) times the old ones: they start at
        their sources' interpolated values. The kept solutions are dropped (class docstring)."""
        prev, known = self.previous, self.known_dofs()
        if prev is not None and known == n_old:
            start = S[:, : prev.shape[0]] @ prev
            if known > prev.shape[0]:
                start += S[:, prev.shape[0]:] @ np.concatenate(self._appended)
            self._appended.append(start)
        else:
            self.previous, self._appended = None, []  # lost track: the next solve starts from 0
        self.kept = []

    def iterate(self, vectors: DeviceVectors, n_full: int, mask: wp.array) -> wp.array:
        """CG's first iterate: the previous solution, still on the device in the last solve's
        vector, grown by the values :meth:`follow` gave the appended DOFs (only those are
        uploaded), else 0; zero at the unsolved DOFs, so that CG leaves them exactly 0."""
        held = vectors.held("x_cg")
        if self.previous is None or held is None:
            x = vectors.get("x_cg", n_full)
            x.zero_()
        elif held.shape[0] == n_full:
            x = held  # it holds the last solution
        else:
            x = wp.zeros(n_full, dtype=wp.float64, device=vectors.device)
            k = min(held.shape[0], n_full)
            wp.copy(x, held, count=k)
            if self._appended and n_full > k:
                tail = np.concatenate(self._appended)[: n_full - k]
                wp.copy(x, wp.array(tail, dtype=wp.float64, device="cpu"), dest_offset=k, count=tail.shape[0])
            vectors.put("x_cg", x)
        self._appended = []
        krylov.zero_unmasked(x, mask)
        return x

    def project(self, fine: FineLevel, b: wp.array, x: wp.array) -> bool:
        """Make ``x`` the combination of the kept solutions best in K's energy norm for K x = b
        (V' K V c = V' b: the dot products in one pass, downloaded, the small system solved on the
        host); True when it did. Left as it is without two kept solutions of x's size and mask
        (``fine``'s), or where rounding leaves no usable direction."""
        n = x.shape[0]
        kept = self.kept if self._kept_mask is fine.mask else []
        if len(kept) < 2 or kept[0].shape[0] != n:
            return False
        m = len(kept)
        if len(self._products) != m or self._products[0].shape[0] != n:
            self._products = [wp.empty(n, dtype=wp.float64, device=x.device) for _ in range(m)]
            self._dots = wp.zeros(9, dtype=wp.float64, device=x.device)
        for v, kv in zip(kept, self._products):
            fine.apply(v, v, v, Product.MULTIPLY, kv)
        pad = lambda a: [*a, *a[-1:] * (3 - m)]  # noqa: E731  (three slots, the last repeated)
        krylov.gram3(pad(kept), pad(self._products), b, self._dots)
        o = self._dots.numpy()
        G = np.array([[o[0], o[1], o[2]], [o[1], o[3], o[4]], [o[2], o[4], o[5]]])[:m, :m]
        c = projected(G, o[6:6 + m])
        if c is None:
            return False
        krylov.combine3([*c, *[0.0] * (3 - m)], pad(kept), x)
        return True
