"""warp-amg's fine level: the product with K over every DOF, matrix-free.

The fine level runs over all 2N DOFs, as blockdiag(K_ff, I): a DOF that is not solved for (mask
0) has an identity row. One thread per node gathers the rows of its triangles' element matrices,
recomputed from the positions through the node-to-corner table (kernels/solvers/krylov.py), so a
moved node or a rebuild needs no reassembly.
"""

from __future__ import annotations

from dataclasses import dataclass

import warp as wp

from warp_paper.kernels.solvers import krylov
from warp_paper.kernels.solvers.krylov import Product

__all__ = ["FineLevel"]


@dataclass(eq=False)
class FineLevel:
    """The device arrays of one fine-level operator.

    positions: (N,) float64 vec2 [m]. triangles: (M, 3) int32. params: the float64 material
    parameters. corner_count, corners: the node-to-corner table (count (N,), table (N, W)).
    mask: (2N,) int32, 1 where the DOF is solved for. weight: (2N,) the damped Jacobi weights
    omega / rho(D^-1 A) / diag(K) of the fine sweeps.
    """

    positions: wp.array
    triangles: wp.array
    params: krylov.Params
    corner_count: wp.array
    corners: wp.array
    mask: wp.array
    weight: wp.array

    def apply(self, v: wp.array, b: wp.array, w: wp.array, mode: Product, out: wp.array) -> None:
        """``out`` = the product ``mode`` of K with ``v`` (b, w as the mode reads them)."""
        krylov.fine_apply(self.positions, self.triangles, self.params, self.corner_count, self.corners, self.mask,
                          v, b, w, mode, out)

    def set_weight(self, omega_over_rho: float) -> None:
        """weight = omega_over_rho / diag(blockdiag(K_ff, I))."""
        krylov.fine_diagonal(self.positions, self.triangles, self.params, self.corner_count, self.corners, self.mask,
                             omega_over_rho, self.weight)

    def addressed(self) -> tuple:
        """The arrays a captured CG iteration reads by address (the graph's key holds them)."""
        return (self.positions, self.triangles, self.corner_count, self.corners, self.mask, self.weight)
