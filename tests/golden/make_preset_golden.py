"""Write tests/golden/presets.json: the digests of every case of tests/golden/presets.py.

Run from the repository root: ``python tests/golden/make_preset_golden.py``. Regenerate it only
for a change that alters results on purpose, and say why in that commit; every other commit
keeps tests/test_presets_bitwise.py green against the file as it is.

The cases always run with NumPy's AVX-512 loops switched off and the BLAS pools at a fixed thread
count (see tests/golden/presets.py): run plainly, the script starts itself again in such a
child. With ``--digests FILE`` (what the bitwise test calls) it writes only the digests, as JSON,
to FILE, running the cases in ``--root`` (a fresh temporary directory without it).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from harness import cholmod_options  # noqa: E402
from presets import GOLDEN_THREADS, is_pinned, numpy_avx512_targets, pinned_environ, run_cases  # noqa: E402


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--digests", type=Path, help="write only the digests, as JSON, to this file")
    parser.add_argument("--root", type=Path, help="the directory the cases run in (default: a temporary one)")
    args = parser.parse_args(argv)
    if not is_pinned():
        if os.environ.get("WARP_PAPER_GOLDEN_CHILD"):
            raise SystemExit(f"the child is not pinned: NumPy runs {numpy_avx512_targets()} of its AVX-512 targets")
        env = pinned_environ() | {"WARP_PAPER_GOLDEN_CHILD": "1"}
        return subprocess.run([sys.executable, __file__, *(argv if argv is not None else sys.argv[1:])],
                              env=env).returncode

    from warp_paper.app.cli import main as cli_main
    from warp_paper.app.warp_init import init_warp

    init_warp()
    import numpy as np
    import scipy
    import warp as wp

    with contextlib.ExitStack() as stack:
        root = args.root or Path(stack.enter_context(tempfile.TemporaryDirectory()))
        cases = run_cases(root, cli_main, cholmod_options)
    if args.digests is not None:
        args.digests.write_text(json.dumps(cases, sort_keys=True))
        return 0
    golden = {
        "how": "python tests/golden/make_preset_golden.py (see tests/golden/presets.py)",
        "platform": {"machine": platform.machine(), "processor": platform.processor(),
                     "python": platform.python_version(), "numpy": np.__version__, "scipy": scipy.__version__,
                     "warp": wp.config.version, "numpy_avx512": "off",
                     "blas_threads": GOLDEN_THREADS},
        "cases": cases,
    }
    (HERE / "presets.json").write_text(json.dumps(golden, indent=1, sort_keys=True) + "\n")
    print(f"wrote {HERE / 'presets.json'}: {len(cases)} cases")
    return 0


if __name__ == "__main__":
    sys.exit(main())
