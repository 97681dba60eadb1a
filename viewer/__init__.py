"""The warp-paper viewer (``warp_paper.viewer``): a moderngl renderer of the tearing sheet, a GLFW
window that steps the simulation (in a process of its own) while it draws, and headless (EGL)
frame rendering.

The viewer owns no simulation data: it draws :class:`~.snapshot.SceneSnapshot` copies of a
Simulator's arrays. Import from the modules (this package imports nothing, so the modules that
need no OpenGL load without moderngl):

- ``snapshot``: what is drawn; ``session``: stepping the Simulator for a viewer; ``worker`` (a
  thread) and ``sim_process`` (a process, with ``transport`` carrying its snapshots): the
  window's simulation workers;
- ``renderer`` (with ``shaders``, ``gpu``): how it is drawn; ``torn``: torn-edge strips and mask;
  ``glyphs`` and ``legend``: overlays; ``grain``: paper grain; ``camera``: the 2D view;
- ``view``: a window's frames without the window (drawn only on change); ``window``: the GLFW
  window; ``headless``: PNG frames and a video on an EGL context.
"""
