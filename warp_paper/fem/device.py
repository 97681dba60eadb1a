"""The Warp device a simulation runs on, resolved once from its name.

A configuration names the device as text (``run.device``: 'cpu', 'cuda' or 'cuda:N', unset for
the GPU when there is one). :func:`resolve_device` turns that name into a ``wp.Device`` once, when
a :class:`~warp_paper.simulation.Simulator` is made; everything below it receives the device and
asks it (``device.is_cuda``, ``device.is_cpu``), never the name. This module is the one place
that reads device names.
"""

from __future__ import annotations

from typing import Optional

import warp as wp

from ..errors import InputError

__all__ = ["check_device_name", "resolve_device", "names_any_gpu"]


def check_device_name(name: Optional[str]) -> None:
    """Refuse a device name that is not 'cpu', 'cuda' or 'cuda:N' (None, unset, is fine)."""
    if name is not None and not (isinstance(name, str) and (name == "cpu" or name.startswith("cuda"))):
        raise InputError(f"run.device must be 'cpu' or 'cuda', got {name!r}")


def resolve_device(name: Optional[str]) -> wp.Device:
    """The Warp device called ``name``: None picks the GPU when Warp sees one, else the CPU.
    A CUDA name on a machine without a GPU is bad input."""
    check_device_name(name)
    wp.init()
    if name is None:
        return wp.get_device("cuda" if wp.is_cuda_available() else "cpu")
    if name.startswith("cuda") and not wp.is_cuda_available():
        raise InputError(f"run.device = {name!r}, but Warp sees no CUDA device here; use 'cpu'")
    return wp.get_device(name)


def names_any_gpu(name: Optional[str]) -> bool:
    """Whether ``name`` leaves the GPU to choose: 'cuda' or unset (a numbered 'cuda:N' and 'cpu'
    name one device). A sweep hands such runs one GPU each."""
    return name in (None, "cuda")
