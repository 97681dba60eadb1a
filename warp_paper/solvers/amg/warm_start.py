"""warp-amg's warm start: CG begins from the last solution, followed through rebuilds."""

from __future__ import annotations

from typing import Optional

import numpy as np
import warp as wp

from warp_paper.kernels.solvers import krylov

from .vectors import DeviceVectors

__all__ = ["WarmStart"]


class WarmStart:
    """The last solution and the starting values of the DOFs rebuilds appended since.

    previous: host (2N,) last solution, None when lost (a failed solve, a rebuild that could not
    be followed): the next solve then starts from 0. Its device copy stays in the solver's CG
    vector ``x_cg``, which is CG's next starting iterate.
    """

    def __init__(self):
        self.previous: Optional[np.ndarray] = None
        self._appended: list[np.ndarray] = []

    def known_dofs(self) -> int:
        """DOFs with a starting value: the last solution's and those appended since."""
        if self.previous is None:
            return 0
        return self.previous.shape[0] + sum(a.shape[0] for a in self._appended)

    def follow(self, S, n_old: int) -> None:
        """A rebuild appended DOFs of values ``S`` (2k, n_old) times the old ones: they start at
        their sources' interpolated values."""
        prev, known = self.previous, self.known_dofs()
        if prev is not None and known == n_old:
            start = S[:, : prev.shape[0]] @ prev
            if known > prev.shape[0]:
                start += S[:, prev.shape[0]:] @ np.concatenate(self._appended)
            self._appended.append(start)
        else:
            self.previous, self._appended = None, []  # lost track: the next solve starts from 0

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
