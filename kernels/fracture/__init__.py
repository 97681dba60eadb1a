"""Fracture-analysis kernels: the stress split, nodal forces, the separation tensor, scores and
the finiteness check (docs/method.md sections 4-6)."""
