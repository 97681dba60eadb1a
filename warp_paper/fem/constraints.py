"""Whether fixed DOFs hold a piece of the sheet (docs/method.md section 20).

A piece is held when its prescribed DOFs stop its three rigid motions u = (a - w y, b + w x): a
fixed x DOF at (x, y) constrains [1, 0, -y] . (a, b, w), a fixed y DOF [0, 1, x]. Two nodes fixed
in both DOFs always do; rollers (one DOF fixed) do when their constraint rows have rank 3.
"""

from __future__ import annotations

import numpy as np

__all__ = ["piece_held_by_dofs"]


def piece_held_by_dofs(piece: np.ndarray, node_fixed_dof: np.ndarray, node_position: np.ndarray) -> np.ndarray:
    """(P,) bool: the pieces (labels ``piece`` (N,) in [0, P)) whose fixed DOFs (N, 2) stop all three
    rigid motions, tested on the 3 x 3 Gram matrix of each piece's constraint rows."""
    count = int(piece.max()) + 1
    p = node_position - node_position.mean(axis=0)
    scale = float(np.abs(p).max()) or 1.0
    p = p / scale
    gram = np.zeros((count, 3, 3))
    for dof in (0, 1):
        at = np.flatnonzero(node_fixed_dof[:, dof])
        rows = np.zeros((at.size, 3))
        rows[:, dof] = 1.0
        rows[:, 2] = -p[at, 1] if dof == 0 else p[at, 0]
        np.add.at(gram, piece[at], rows[:, :, None] * rows[:, None, :])
    smallest = np.linalg.eigvalsh(gram)[:, 0]
    return smallest > 1e-12 * np.maximum(np.trace(gram, axis1=1, axis2=2), 1.0)
