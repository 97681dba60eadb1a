"""Mesh-table kernels: rows of the device triangle list and node-to-corner table rewritten in
place after a rebuild."""
