"""The application around the simulation: scenario configuration and presets, runs with their
outputs (state files, checkpoints, exports, summary), output directories, sweeps, the viewer's
launcher and the ``warp-paper`` command line."""
