"""Output directories: the marker, --overwrite of warp-paper's own files only, refused places,
the lock, stale temporary files and the umask (warp_paper/app/outdir.py)."""

import errno
import json
import os
import pathlib
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from warp_paper.app.cli import main
from warp_paper.app.outdir import LOCK, MARKER, claim
from warp_paper.errors import InputError
from warp_paper.files import atomic_write_text

SMALL = ["--grid", "6", "--steps", "2", "--quiet"]


def run(*args) -> int:
    return main([str(a) for a in args])


def tree(root: pathlib.Path) -> dict:
    """Every file under ``root`` (relative path -> bytes), to show that nothing changed."""
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def stderr_lines(text: str) -> list:
    """A subprocess's stderr lines, without Warp's start-up warning about a missing CUDA driver
    (printed by Warp itself on a machine without a GPU, before warp-paper runs)."""
    return [line for line in text.strip().splitlines() if not line.startswith("Warp CUDA warning")]


def one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    return err


def test_a_new_output_directory_carries_the_marker(tmp_path):
    out = tmp_path / "a" / "b"
    assert run("run", *SMALL, "--out", out) == 0
    marker = json.loads((out / MARKER).read_text())
    assert marker["command"] == "run" and "--grid 6" in marker["command_line"] and marker["version"]
    assert marker["created"]


def test_a_foreign_file_survives_overwrite(tmp_path, capsys):
    out = tmp_path / "proj"
    out.mkdir()
    (out / "config.toml").write_text("mine")
    before = tree(out)
    assert run("run", *SMALL, "--out", out, "--overwrite") == 2
    err = one_line_error(capsys)
    assert "not a warp-paper output directory" in err and "--overwrite" in err
    assert tree(out) == before, "a refused --out is left exactly as it was"


def test_overwrite_removes_only_what_warp_paper_wrote(tmp_path):
    out = tmp_path / "out"
    assert run("run", "--grid", "6", "--steps", "4", "--quiet", "--out", out, "--save-states",
               "--checkpoint-every", "2") == 0
    (out / "notes.txt").write_text("mine")
    (out / "states" / "mine.npz").write_text("mine too")
    (out / "plots").mkdir()
    (out / "plots" / "summary.json").write_text("not warp-paper's: it is in a folder warp-paper never writes")
    assert run("run", "--grid", "6", "--steps", "2", "--quiet", "--out", out, "--overwrite", "--save-states") == 0
    assert (out / "notes.txt").read_text() == "mine"
    assert (out / "states" / "mine.npz").read_text() == "mine too"
    assert (out / "plots" / "summary.json").exists()
    assert sorted(p.name for p in (out / "states").iterdir()) == ["mine.npz", "step_00000.npz", "step_00001.npz"]
    assert not (out / "checkpoints").exists(), "the earlier run's checkpoints are gone with it"
    assert json.loads((out / "summary.json").read_text())["steps_run"] == 2


def test_a_marked_directory_still_needs_overwrite(tmp_path, capsys):
    out = tmp_path / "out"
    assert run("run", *SMALL, "--out", out) == 0
    before = tree(out)
    assert run("run", *SMALL, "--out", out) == 2
    assert "pass --overwrite" in one_line_error(capsys)
    assert tree(out) == before


def test_an_empty_existing_directory_is_used(tmp_path):
    out = tmp_path / "empty"
    out.mkdir()
    assert run("run", *SMALL, "--out", out) == 0
    assert (out / MARKER).is_file()


@pytest.mark.parametrize("where", [".", "..", "home", "/"])
@pytest.mark.parametrize("overwrite", [False, True])
def test_the_working_directory_its_parents_home_and_root_are_refused(tmp_path, monkeypatch, capsys, where,
                                                                     overwrite):
    home, work = tmp_path / "home", tmp_path / "home" / "work"
    work.mkdir(parents=True)
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.chdir(work)
    (work / "thesis.txt").write_text("precious")
    out = {"home": str(home), "/": "/"}.get(where, where)
    before = tree(home)
    assert run("run", *SMALL, "--out", out, *(["--overwrite"] if overwrite else [])) == 2
    err = one_line_error(capsys)
    assert "--out" in err and ("current directory" in err or "home directory" in err or "root directory" in err)
    assert tree(home) == before


def test_a_symlink_with_overwrite_is_refused(tmp_path, capsys):
    real = tmp_path / "real"
    assert run("run", *SMALL, "--out", real) == 0
    link = tmp_path / "link"
    link.symlink_to(real)
    before = tree(real)
    assert run("run", *SMALL, "--out", link, "--overwrite") == 2
    assert "symbolic link" in one_line_error(capsys)
    assert tree(real) == before


def test_out_under_a_file_is_refused(tmp_path, capsys):
    (tmp_path / "report.pdf").write_text("x")
    assert run("run", *SMALL, "--out", tmp_path / "report.pdf" / "run") == 2
    assert "a file" in one_line_error(capsys)
    assert run("run", *SMALL, "--out", tmp_path / "report.pdf") == 2
    assert "not a directory" in one_line_error(capsys)


def test_a_missing_parent_that_cannot_be_created_is_refused(capsys):
    assert run("run", *SMALL, "--out", "/proc/warp-paper-test/run") == 2
    assert "cannot create" in one_line_error(capsys)
    assert not os.path.exists("/proc/warp-paper-test")


def test_a_read_only_file_system_is_refused_and_nothing_is_left(tmp_path, monkeypatch, capsys):
    real_mkdir = pathlib.Path.mkdir

    def mkdir(self, *args, **kwargs):
        if self.name == "leaf":
            raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(self))
        return real_mkdir(self, *args, **kwargs)

    monkeypatch.setattr(pathlib.Path, "mkdir", mkdir)
    assert run("run", *SMALL, "--out", tmp_path / "new" / "leaf") == 2
    assert "Read-only file system" in one_line_error(capsys)
    assert not (tmp_path / "new").exists(), "the parent created for it is removed again"


def test_a_directory_without_write_permission_is_refused(tmp_path, monkeypatch, capsys):
    out = tmp_path / "locked"
    out.mkdir()
    real_open = os.open

    def deny(path, flags, *args):
        if str(path).startswith(str(out)):
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(path))
        return real_open(path, flags, *args)

    monkeypatch.setattr(os, "open", deny)
    assert run("run", *SMALL, "--out", out) == 2
    assert "Permission denied" in one_line_error(capsys)
    assert list(out.iterdir()) == []


def test_demo_never_deletes_a_directory_it_did_not_create(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    docs = tmp_path / "mydocs"
    docs.mkdir()
    (docs / "thesis.txt").write_text("four years of work")
    assert run("demo", "--frames", "2", "--out", docs) == 2
    assert "not a warp-paper output directory" in one_line_error(capsys)
    assert tree(docs) == {"thesis.txt": b"four years of work"}


def test_demo_replaces_only_a_demos_marked_output(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    out = tmp_path / "runs"
    assert run("run", *SMALL, "--out", out) == 0
    assert run("demo", "--frames", "2", "--out", out) == 2, "a run's output is not the demo's to replace"
    assert "demo replaces only a demo's own output" in one_line_error(capsys)


def test_figure_output_is_replaced_only_with_overwrite_and_foreign_files_stay(tmp_path, capsys):
    out = tmp_path / "figs"
    assert run("figure", "noise", "--out", out) == 0
    (out / "caption.txt").write_text("mine")
    assert run("figure", "noise", "--out", out) == 2
    assert "pass --overwrite" in capsys.readouterr().err
    assert run("figure", "noise", "--out", out, "--overwrite") == 0
    assert (out / "caption.txt").read_text() == "mine" and (out / "noise.png").is_file()


def test_a_held_lock_refuses_a_second_command_naming_the_holder(tmp_path, capsys):
    out = tmp_path / "out"
    with claim(out, "run", ["run", "--scenario", "hole"]):
        assert run("run", *SMALL, "--out", out, "--overwrite") == 2
        err = one_line_error(capsys)
        assert f"pid {os.getpid()}" in err and "warp-paper run --scenario hole" in err
    assert run("run", *SMALL, "--out", out, "--overwrite") == 0, "released at the end of the first"


def test_a_second_process_into_the_same_out_exits_2_naming_the_first(tmp_path, capsys):
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "warp_paper", "run", "--grid", "12", "--steps", "100000", "--quiet",
           "--set", "material.tau=1e30", "--out", str(out)]
    first = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while first.poll() is None and time.monotonic() < deadline:
            if (out / LOCK).is_file() and (out / LOCK).read_text():
                break
            time.sleep(0.05)
        assert first.poll() is None, "the first run ended before the second started"
        second = subprocess.run([sys.executable, "-m", "warp_paper", "run", *SMALL, "--out", str(out),
                                 "--overwrite"], capture_output=True, text=True, timeout=300)
        assert second.returncode == 2, second.stderr
        err = stderr_lines(second.stderr)
        assert len(err) == 1 and f"pid {first.pid}" in err[0] and "--steps 100000" in err[0], err
        assert first.poll() is None, "the first run is not disturbed"
    finally:
        first.send_signal(signal.SIGKILL)
        first.wait()


def test_stale_temporary_files_are_removed_when_a_run_resumes_in_place(tmp_path):
    out = tmp_path / "out"
    assert run("run", "--grid", "6", "--steps", "4", "--quiet", "--out", out, "--save-states",
               "--checkpoint-every", "2") == 0
    stale = [out / ".summary.json.k2j3h4.tmp", out / "states" / ".step_00003.npz.a8f7d6.tmp",
             out / "checkpoints" / ".step_00004.npz.x1y2z3.tmp", out / "export" / ".step_00001.vtu.tmp.vtu"]
    (out / "export").mkdir()
    for p in stale:
        p.write_bytes(b"half a file")
    mine = [out / ".my-hidden.tmp.txt.bak", out / ".notes.tmp", out / ".draft.x1y2.tmp", out / "states" / ".a.b.tmp"]
    for p in mine:
        p.write_text("not warp-paper's")
    assert run("resume", out / "checkpoints" / "step_00002.npz", "--out", out, "--quiet") == 0
    assert not any(p.exists() for p in stale)
    assert all(p.exists() for p in mine)
    assert json.loads((out / "summary.json").read_text())["steps_run"] == 4


@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o027, 0o640), (0o002, 0o664), (0o077, 0o600)])
def test_output_files_follow_the_umask(tmp_path, umask, mode):
    old = os.umask(umask)
    try:
        out = tmp_path / "out"
        assert run("run", *SMALL, "--out", out, "--save-states", "--checkpoint-every", "1") == 0
        atomic_write_text(tmp_path / "plain.txt", "x")
    finally:
        os.umask(old)
    files = [out / "summary.json", out / MARKER, out / LOCK, tmp_path / "plain.txt",
             *(out / "states").iterdir(), *(out / "checkpoints").iterdir()]
    assert {oct(f.stat().st_mode & 0o777) for f in files} == {oct(mode)}


def test_a_claim_refused_for_a_foreign_directory_writes_nothing_there(tmp_path):
    out = tmp_path / "x"
    out.mkdir()
    (out / "a.txt").write_text("a")
    with pytest.raises(InputError, match="not a warp-paper output directory"):
        claim(out, "figure", [], overwrite=True)
    assert sorted(os.listdir(out)) == ["a.txt"]
    np.testing.assert_equal(tree(out), {"a.txt": b"a"})
