"""Write tests/golden/presets.json: the digests of every case of tests/golden/presets.py.

Run from the repository root: ``python tests/golden/make_preset_golden.py``. Regenerate it only
for a change that alters results on purpose, and say why in that commit; every other commit
keeps tests/test_presets_bitwise.py green against the file as it is.
"""

from __future__ import annotations

import json
import platform
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from harness import cholmod_options  # noqa: E402
from presets import run_cases  # noqa: E402


def main() -> int:
    from warp_paper.app.cli import main as cli_main
    from warp_paper.app.warp_init import init_warp

    init_warp()
    import numpy as np
    import scipy
    import warp as wp

    with tempfile.TemporaryDirectory() as tmp:
        cases = run_cases(Path(tmp), cli_main, cholmod_options)
    golden = {
        "how": "python tests/golden/make_preset_golden.py (see tests/golden/presets.py)",
        "platform": {"machine": platform.machine(), "processor": platform.processor(),
                     "python": platform.python_version(), "numpy": np.__version__, "scipy": scipy.__version__,
                     "warp": wp.config.version},
        "cases": cases,
    }
    (HERE / "presets.json").write_text(json.dumps(golden, indent=1, sort_keys=True) + "\n")
    print(f"wrote {HERE / 'presets.json'}: {len(cases)} cases")
    return 0


if __name__ == "__main__":
    sys.exit(main())
