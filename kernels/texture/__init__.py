"""Texture kernels: Perlin and turbulence noise for the torn edges (docs/method.md section 8)."""
