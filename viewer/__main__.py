"""``python -m warp_paper.viewer [scenario options]``: the same as ``warp-paper view``.

An alias of the application's command, run as a program (``python -m warp_paper view ...``):
the viewer package imports the simulation core only, never the application that launches it.
"""

import runpy
import sys

if __name__ == "__main__":
    sys.argv = ["warp-paper", "view", *sys.argv[1:]]
    runpy.run_module("warp_paper", run_name="__main__", alter_sys=True)
