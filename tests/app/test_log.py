"""Messages through the ``warp_paper`` logger (-v, -vv, --log-level; warp_paper/app/log.py) and
the tqdm progress bar (warp_paper/simulation/progress.py): on a terminal with the time left, off
where stderr is a file or a pipe; the one-line errors unchanged."""

import io
import logging
import subprocess
import sys

import pytest

from warp_paper.app import log
from warp_paper.app.cli import main
from warp_paper.simulation import progress


class Terminal(io.StringIO):
    def isatty(self):
        return True


RUN = ["run", "--scenario", "pull-apart", "--grid", "8", "--steps", "4"]


@pytest.fixture(autouse=True)
def quiet_logger():
    """Each test starts and ends with the CLI's default level (a test's -v must not leak)."""
    log.configure(logging.WARNING)
    yield
    log.configure(logging.WARNING)


def test_verbose_logs_each_fracture_and_the_outputs(tmp_path, capsys):
    assert main(["-v", *RUN, "--out", str(tmp_path / "r"), "--checkpoint-every", "2"]) == 0
    err = capsys.readouterr().err.splitlines()
    assert err[0].startswith("warp-paper: info: pull-apart: 64 nodes, 98 triangles, truss paper mode, solver cholmod")
    fractures = [line for line in err if " fractured (v = " in line]
    assert len(fractures) == 4 and fractures[0].startswith("warp-paper: info: step 0: node ")
    assert any("checkpoint" in line and "step_00002.npz" in line for line in err)
    assert err[-1].startswith(f"warp-paper: info: wrote {tmp_path / 'r' / 'summary.json'} (4 steps")
    assert not any(": debug: " in line for line in err)


@pytest.mark.parametrize("flags", [["-vv"], ["--log-level", "DEBUG"], ["--log-level", "debug"]])
def test_debug_adds_each_steps_timings_and_the_flags_go_before_or_after_the_command(flags, capsys):
    assert main([*flags, *RUN, "--quiet"]) == 0
    before = capsys.readouterr().err
    assert main([*RUN, "--quiet", *flags]) == 0
    after = capsys.readouterr().err
    for err in (before, after):
        assert err.count("warp-paper: debug: step ") == 4 and "ms: prepare " in err


def test_the_default_level_prints_no_message_and_an_error_stays_one_line(capsys):
    assert main([*RUN, "--quiet"]) == 0
    assert capsys.readouterr().err == ""
    assert main(["-vv", "run", "--set", "material.tau=-1", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("warp-paper: error: material.tau ") and len(err.splitlines()) == 1, err


def test_a_bad_log_level_is_a_one_line_usage_error(capsys):
    assert main(["--log-level", "loud", "scenarios"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "invalid choice: 'loud'" in err


def test_the_library_installs_no_handler_of_its_own():
    code = ("import logging, warp_paper, warp_paper.app.runner, warp_paper.app.log as l; "
            "assert not l.LOGGER.handlers and l.LOGGER.propagate, l.LOGGER.handlers")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr


def test_the_progress_bar_on_a_terminal_counts_steps_with_the_time_left(monkeypatch, scenario):
    terminal = Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    monkeypatch.setattr(progress, "BAR_DELAY_S", 0.0)
    sim = scenario("pull-apart", mesh_grid=8).simulator()
    sim.run(5, progress=True)
    text = terminal.getvalue()
    assert "5/5" in text and "step/s" in text and "events=5" in text and "nodes=" in text
    assert "<00:00" in text  # tqdm's elapsed<remaining


def test_no_bar_where_stderr_is_not_a_terminal_or_with_quiet(monkeypatch):
    monkeypatch.setattr(progress, "BAR_DELAY_S", 0.0)
    piped = io.StringIO()
    monkeypatch.setattr(sys, "stderr", piped)
    assert main(RUN) == 0
    assert piped.getvalue() == ""
    terminal = Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    assert main([*RUN, "--quiet"]) == 0
    assert terminal.getvalue() == ""
    assert main(RUN) == 0
    assert "4/4" in terminal.getvalue()


def test_a_resumed_run_counts_from_its_checkpoint(monkeypatch, tmp_path):
    assert main([*RUN, "--checkpoint-every", "2", "--out", str(tmp_path / "r"), "--quiet"]) == 0
    monkeypatch.setattr(progress, "BAR_DELAY_S", 0.0)
    terminal = Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    assert main(["resume", str(tmp_path / "r" / "checkpoints" / "step_00002.npz"), "--out",
                 str(tmp_path / "o")]) == 0
    text = terminal.getvalue()
    assert "2/4" in text and "4/4" in text and "0/4" not in text


def test_a_log_message_during_a_bar_is_written_above_it(monkeypatch):
    terminal = Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    monkeypatch.setattr(progress, "BAR_DELAY_S", 0.0)
    log.configure(logging.INFO)
    bar = progress.RunProgress(10)
    bar.bar.update(3)
    log.LOGGER.info("a message")
    bar.close()
    text = terminal.getvalue()
    assert "warp-paper: info: a message\n" in text and text.index("a message") < text.rindex("3/10")
