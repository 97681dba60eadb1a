"""The README's set-up and test commands are what CI runs, and the set-up installs into the
repository's virtual environment, never into the system's Python."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent  # tests/ is at the root


def readme_commands() -> list:
    readme = (ROOT / "README.md").read_text()
    block = re.search(r"## Install and quick start.*?```bash\n(.*?)```", readme, re.S).group(1)
    return [line.split("#")[0].strip() for line in block.splitlines() if line.strip()]


def test_ci_runs_the_readmes_test_command():
    commands = readme_commands()
    assert commands == ["bash .ci/setup && .venv/bin/warp-paper demo",
                        "bash .ci/setup && .venv/bin/ruff check . && .venv/bin/python -m pytest -q"]
    lines = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()]
    assert commands[1] in lines
    assert "export WARP_PAPER_REQUIRE_ALL=1" in lines


def test_setup_installs_into_the_repositorys_venv():
    setup = (ROOT / ".ci" / "setup").read_text()
    assert "PIP_BREAK_SYSTEM_PACKAGES" not in setup and "--break-system-packages" not in setup
    assert '"$PYTHON" -m venv .venv' in setup
    installs = [line for line in setup.splitlines() if "pip install" in line]
    assert installs and all(line.strip().startswith(".venv/bin/python -m pip") for line in installs)
