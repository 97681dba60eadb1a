"""The finite-element layer: the reduced stiffness pattern (docs/method.md section 2)."""
