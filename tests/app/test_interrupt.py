"""Ctrl-C / SIGTERM during run and resume (warp_paper/app/interrupt.py), and a disk that fills up
during a run: a clean stop, a summary that says so, the last checkpoint intact."""

import errno
import json
import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from warp_paper.app.checkpoint import load_checkpoint
from warp_paper.app.cli import main
from warp_paper.app.outdir import is_temporary
from warp_paper.files import atomic_write_text

# tau out of reach: nothing tears, so the run cannot end before it is interrupted.
ENDLESS = ["--scenario", "pull-apart", "--grid", "12", "--steps", "1000000", "--set", "material.tau=1e30",
           "--checkpoint-every", "3", "--save-states", "--quiet"]


def stderr_lines(text: str) -> list:
    """stderr without Warp's start-up warning about a missing CUDA driver (Warp prints it itself)."""
    return [line for line in text.strip().splitlines() if not line.startswith("Warp CUDA warning")]


def start(args: list) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "warp_paper", *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=dict(os.environ, PYTHONUNBUFFERED="1"))


def signal_after(proc: subprocess.Popen, path: Path, sig) -> tuple:
    """Send ``sig`` once ``path`` exists; returns (exit code, stdout, stderr)."""
    deadline = time.monotonic() + 300
    while not path.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(sig)
    try:
        out, err = proc.communicate(timeout=300)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise
    return proc.returncode, out, err


def no_temporaries(out: Path) -> bool:
    return not any(is_temporary(p.name) for p in out.rglob("*"))


def test_sigint_exits_130_with_a_summary_and_a_resume_command_that_goes_on(tmp_path):
    out = tmp_path / "run"
    code, _, err = signal_after(start(["run", *ENDLESS, "--out", out]), out / "checkpoints" / "step_00003.npz",
                                signal.SIGINT)
    assert code == 130, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True and summary["signal"] == "SIGINT"
    assert summary["steps_run"] == summary["final"]["step"] >= 3
    assert len(list((out / "states").glob("step_*.npz"))) == summary["steps_run"]
    assert no_temporaries(out)
    last = stderr_lines(err)[-1]
    assert "interrupted (SIGINT)" in last and "warp-paper resume" in last and "Traceback" not in err
    command = shlex.split(last.split("go on with: ", 1)[1])
    assert command[:2] == ["warp-paper", "resume"] and Path(command[2]).parent == out / "checkpoints"
    checkpoint = load_checkpoint(command[2])
    # The printed command continues the run in its own directory; SIGTERM stops it the same way.
    step = checkpoint["meta"]["state_step"]
    code, _, err = signal_after(start(command[1:] + ["--quiet"]), out / "checkpoints" / f"step_{step + 3:05d}.npz",
                                signal.SIGTERM)
    assert code == 130, err
    again = json.loads((out / "summary.json").read_text())
    assert again["signal"] == "SIGTERM" and again["final"]["step"] >= step + 3
    assert again["steps"][:step] == summary["steps"][:step]


def test_sigint_without_checkpoints_says_there_is_nothing_to_resume(tmp_path):
    out = tmp_path / "run"
    args = [a for a in ENDLESS if a not in ("--checkpoint-every", "3")]
    code, _, err = signal_after(start(["run", *args, "--out", out]), out / "states" / "step_00002.npz",
                                signal.SIGINT)
    assert code == 130
    assert "no checkpoint to resume from" in stderr_lines(err)[-1]
    assert json.loads((out / "summary.json").read_text())["interrupted"] is True


def test_a_second_interrupt_drops_the_step_in_progress(tmp_path, monkeypatch, capsys):
    from warp_paper.simulation import Simulator

    real_step = Simulator.step

    def step(self, *args, **kwargs):
        if self.state.step == 4:
            raise KeyboardInterrupt  # what the handler raises on a second signal
        return real_step(self, *args, **kwargs)

    monkeypatch.setattr(Simulator, "step", step)
    out = tmp_path / "run"
    assert main(["run", "--grid", "6", "--steps", "10", "--checkpoint-every", "2", "--out", str(out), "--quiet"]) == 130
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] and summary["step_dropped"] and summary["steps_run"] == 4
    assert "go on with: warp-paper resume" in capsys.readouterr().err
    assert no_temporaries(out)


def test_a_full_disk_stops_the_run_with_exit_1_and_keeps_the_last_checkpoint(tmp_path, monkeypatch, capsys):
    out = tmp_path / "run"
    real_write = os.write
    target = out / "checkpoints"

    def write(fd, data):
        # The checkpoint of step 4 is the first file that does not fit.
        name = os.readlink(f"/proc/self/fd/{fd}")
        if name.startswith(str(target / ".step_00004.npz.")):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real_write(fd, data)

    monkeypatch.setattr(os, "write", write)
    code = main(["run", "--grid", "6", "--steps", "10", "--checkpoint-every", "2", "--out", str(out), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 1 and len(err.splitlines()) == 1, err
    assert "disk full" in err and "step_00004.npz" in err
    assert sorted(p.name for p in target.iterdir()) == ["step_00002.npz"]
    assert load_checkpoint(target / "step_00002.npz")["meta"]["state_step"] == 2
    summary = json.loads((out / "summary.json").read_text())
    assert "No space left" in summary["error"]
    assert no_temporaries(out)


def test_a_failed_write_leaves_the_old_file_whole_and_no_temporary(tmp_path, monkeypatch):
    path = tmp_path / "summary.json"
    atomic_write_text(path, "the old summary")

    def full(fd, data):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "write", full)
    with pytest.raises(OSError) as info:
        atomic_write_text(path, "the new summary" * 1000)
    monkeypatch.undo()
    assert info.value.errno == errno.ENOSPC and info.value.filename == str(path)
    assert path.read_text() == "the old summary"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["summary.json"]


def test_a_disk_full_before_the_run_starts_is_bad_input(tmp_path, monkeypatch, capsys):
    real_open = os.open

    def full(path, flags, *args):
        if str(path).endswith(".warp-paper.lock"):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        return real_open(path, flags, *args)

    monkeypatch.setattr(os, "open", full)
    out = tmp_path / "run"
    assert main(["run", "--grid", "6", "--steps", "2", "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "No space left" in err
    assert not out.exists()
    np.testing.assert_equal(sorted(os.listdir(tmp_path)), [])
