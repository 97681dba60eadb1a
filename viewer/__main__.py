"""``python -m warp_paper.viewer [scenario options]``: the same as ``warp-paper view``."""

import sys

from warp_paper.cli import main

if __name__ == "__main__":
    sys.exit(main(["view", *sys.argv[1:]]))
