"""The element models in one place (docs/method.md section 2): their names, and the per-launch
material parameters every kernel takes.

- ``truss``: the paper's truss triangle, every edge a bar of stiffness E A / l;
- ``cst``: the linear constant-strain triangle in plane stress (E, nu, thickness t).

The kernels (warp_paper.kernels.fem.material) know the models by their ids TRUSS and CST; this
module maps the names a configuration uses onto them.
"""

from __future__ import annotations

from warp_paper.kernels.fem.material import make_material_params

from ..model import Material

__all__ = ["ELEMENTS", "element_params"]

ELEMENTS = ("truss", "cst")
"""The element models, by the name ``run.element`` takes."""


def element_params(scalar, material: Material, element: str):
    """The kernels' MaterialParams struct of ``material`` for ``element``, in the Warp ``scalar``."""
    return make_material_params(scalar, material.E, material.A, material.t, material.nu, element)
