"""Linear-solver kernels: warp-amg's matrix-free fine level, sparse products and CG updates
(docs/method.md section 13)."""
