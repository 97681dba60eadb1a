"""Finite-element kernels: material parameters, element stiffness and element stress
(docs/method.md sections 2-3)."""
