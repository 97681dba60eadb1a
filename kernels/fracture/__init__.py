"""Fracture-analysis kernels: the stress split, nodal forces, the separation tensor, scores, the
finiteness check (docs/method.md sections 4-6) and the gather of a few nodes' forces (section 23)."""
