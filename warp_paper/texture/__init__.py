"""Torn-edge textures (docs/method.md section 8): the crack geometry (polylines and mitred strips),
the torn-edge mask atlas, and the paper's texture figures."""
