"""Every preset's state files, checkpoints and summary are bitwise those of tests/golden/presets.json
(made by tests/golden/make_preset_golden.py): a refactor changes no result. It compares bits,
not tolerances; a change that alters results on purpose regenerates the file and says why. The
cases run in a child interpreter with NumPy's AVX-512 loops off, as the file was made (see
tests/golden/presets.py), so a CPU with AVX-512 gives the bits of one without."""

import json
from pathlib import Path

from golden.presets import run_cases_pinned

GOLDEN = Path(__file__).parent / "golden" / "presets.json"


def test_every_preset_run_is_bitwise_the_golden_one(tmp_path):
    golden = json.loads(GOLDEN.read_text())
    digests = run_cases_pinned(tmp_path)
    assert sorted(digests) == sorted(golden["cases"])
    for case, files in golden["cases"].items():
        got = digests[case]
        assert sorted(got) == sorted(files), f"{case}: files {sorted(set(got) ^ set(files))} differ"
        for name, arrays in files.items():
            for array, expected in arrays.items():
                assert got[name].get(array) == expected, (
                    f"{case}: {name} [{array}] differs from {GOLDEN.name} (made on {golden['platform']}); "
                    f"regenerate it with {golden['how']} only for a change of results on purpose")
