"""A CPU user sees no Warp start-up noise (its greeting, the native no-driver line) and no meshio
warning per exported PLY file: stderr of a small run with every export is empty."""

import os
import subprocess
import sys

import pytest


def warp_paper(*args, cwd):
    return subprocess.run([sys.executable, "-m", "warp_paper", *map(str, args)], cwd=cwd, capture_output=True,
                          text=True, timeout=300)


def test_a_small_run_with_exports_writes_nothing_to_stderr(tmp_path):
    out = warp_paper("run", "--scenario", "pull-apart", "--grid", "8", "--steps", "3", "--out", "r",
                     "--export", "ply,obj,vtu", "--save-states", "--checkpoint-every", "2", "--quiet", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert "CUDA driver" not in out.stderr and "Warning" not in out.stderr
    assert out.stderr == "" and out.stdout == ""
    assert len(list((tmp_path / "r" / "export").glob("step_*.ply"))) == 3
    resumed = warp_paper("resume", "r/checkpoints/step_00002.npz", "--out", "r2", "--quiet", cwd=tmp_path)
    assert resumed.returncode == 0 and resumed.stderr == "", resumed.stderr


def test_the_start_up_filter_drops_only_the_no_driver_line(capfd):
    from warp_paper.app.warp_init import NO_DRIVER_LINE, native_stderr_without

    capfd.readouterr()
    with native_stderr_without(NO_DRIVER_LINE):
        os.write(2, f"native: keep this\nWarp CUDA warning: {NO_DRIVER_LINE}. GPU execution will not be available.\n"
                    "and this\n".encode())
    assert capfd.readouterr().err == "native: keep this\nand this\n"


def test_the_filter_passes_the_output_on_when_start_up_fails(capfd):
    from warp_paper.app.warp_init import native_stderr_without

    capfd.readouterr()
    with pytest.raises(RuntimeError, match="no start"):
        with native_stderr_without("never"):
            os.write(2, b"why it failed\n")
            raise RuntimeError("no start")
    assert capfd.readouterr().err == "why it failed\n"
