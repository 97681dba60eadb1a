"""The warp-paper viewer (``warp_paper.viewer``): a moderngl renderer of the tearing sheet, a GLFW
window that steps the simulation while it draws, and headless (EGL) frame rendering.

The viewer owns no simulation data: it draws :class:`~.snapshot.SceneSnapshot` copies of a
Simulator's arrays. Import from the modules (this package imports nothing, so the modules that
need no OpenGL load without moderngl):

- ``snapshot``: what is drawn; ``session`` and ``worker``: stepping the Simulator for a viewer;
- ``renderer`` (with ``shaders``, ``gpu``): how it is drawn; ``torn``: torn-edge strips and mask;
  ``glyphs`` and ``legend``: overlays; ``grain``: paper grain; ``camera``: the 2D view;
- ``window``: the GLFW window; ``headless``: PNG frames and a video on an EGL context.
"""
