"""The real GLFW window under Xvfb (GLX on Mesa llvmpipe): a scripted mouse drag tears the sheet.

The test starts its own ``Xvfb`` (bench.common.fresh_xvfb: it picks a free display)
and runs this file as a driver in a subprocess with DISPLAY set, so a hung window cannot hang the
test run. The driver injects input through the window's own GLFW callbacks, once per frame.
"""

import json
import os
import shutil
import subprocess
import sys
from importlib.util import find_spec
from pathlib import Path

import numpy as np
import pytest

DRIVER_TIMEOUT_S = 60
MAX_DRAG_FRAMES = 240


def shows_event(title: str) -> bool:
    """The window title names the last fracture event (or the piece it cut loose)."""
    return "fractured" in title or "came loose" in title


@pytest.mark.gl
@pytest.mark.slow
def test_dragging_a_node_in_the_window_tears_the_sheet(tmp_path):
    """The drag fractures the sheet, the screenshot shows it, and the keys do what they say."""
    if shutil.which("Xvfb") is None:
        pytest.skip("the Xvfb binary is not installed (apt-get install xvfb)")
    if find_spec("glfw") is None or find_spec("moderngl") is None:
        pytest.skip("glfw and moderngl are not installed (pip install 'warp-paper[viewer]')")
    from bench.common import fresh_xvfb

    with fresh_xvfb() as display:
        env = dict(os.environ, DISPLAY=display)
        env.pop("WAYLAND_DISPLAY", None)
        run = subprocess.run([sys.executable, __file__, str(tmp_path)], env=env, capture_output=True, text=True,
                             timeout=DRIVER_TIMEOUT_S)
    assert run.returncode == 0, run.stderr[-3000:]
    report = json.loads(run.stdout.strip().splitlines()[-1])
    assert report["fractures_before_drag"] == 0, "nothing tears the unloaded sheet but the drag"
    assert report["fractures"] >= 1, report
    assert all(word in report["title"] for word in ("steps/s", "nodes", "triangles")), report["title"]
    assert shows_event(report["title"]), report["title"]
    from PIL import Image

    from warp_paper.viewer.renderer import BACKGROUND

    shot = np.asarray(Image.open(report["screenshot"]).convert("RGB"))
    assert shot.shape == (480, 640, 3)
    background = (np.abs(shot.astype(int) - np.round(np.array(BACKGROUND) * 255)) <= 2).all(axis=2)
    assert 0.1 < background.mean() < 0.9, "the screenshot shows the sheet on the background"
    overlays = np.asarray(Image.open(report["overlay_screenshot"]).convert("RGB"))
    assert (np.abs(overlays.astype(int) - shot).max(axis=2) > 40).mean() > 0.05, "keys 1-4 show the overlays"
    assert report["octaves_step"] == -1
    assert report["one_step"], "n steps once while paused"
    assert report["reset"] and report["reset_step"] == 0, "r resets the sheet"
    assert report["reset_cracks"] == 0, "the reset sheet has no crack"
    assert report["texel_ratio"] == pytest.approx(1.15 ** 6), "zooming in refines the torn-edge mask"
    assert report["worker"] == "SimProcess" and report["worker_exit"] is not None, "closing ends the simulation process"
    assert "simulation process failed" in report["failure"] and "divides by zero" in report["failure"]
    assert report["failed_worker_exit"] is not None, "a failed window ends its simulation process too"
    assert report["worker_files"] == [] and report["failed_worker_files"] == [], "no snapshot file is left"


# -- the driver: runs inside the Xvfb display ------------------------------------------------------

def frames_until(condition, limit=120):
    """Yield frames until ``condition()`` holds (at most ``limit``); the generator's value is it."""
    for _ in range(limit):
        if condition():
            return True
        yield
    return condition()


def drag_script(window, report):
    """Pull the top-centre node up and to the right until the sheet fractures, release, save a
    screenshot; then try the keys: overlays on, octaves, pause, one step, reset."""
    import glfw

    yield from frames_until(lambda: window.worker.ready, 1200)  # the simulation process has started
    for _ in range(3):
        yield
    report["fractures_before_drag"] = window.worker.status.fracture_count
    snap = window.worker.snapshot
    node = int(np.argmin(np.hypot(snap.node_position[:, 0] - 0.1, snap.node_position[:, 1] - 0.2)))
    x, y = window.camera.to_pixel(snap.node_position[node])
    window.on_cursor_pos(None, x, y)
    window.on_mouse_button(None, glfw.MOUSE_BUTTON_LEFT, glfw.PRESS, 0)
    for frame in range(MAX_DRAG_FRAMES):
        window.on_cursor_pos(None, x + 0.5 * frame, y - 2.0 * frame)
        yield
        if window.worker.status.fracture_count:
            break
    report["drag_frames"] = frame
    window.on_mouse_button(None, glfw.MOUSE_BUTTON_LEFT, glfw.RELEASE, 0)
    for _ in range(5):
        yield
    window.on_char(None, ord("s"))
    report["fractures"] = window.worker.status.fracture_count
    yield from frames_until(lambda: shows_event(window.glfw.get_window_title(window.window)))
    report["title"] = window.glfw.get_window_title(window.window)
    report["screenshot"] = str(window.screenshots[-1])
    report["renderer"] = window.ctx.info["GL_RENDERER"]
    yield from try_keys(window, report)
    window.close()
    yield


def try_keys(window, report):
    """Overlays 1-4 and a second screenshot, +/- octaves, space, n, r, a zoom; into ``report``."""
    for key in "1234":
        window.on_char(None, ord(key))
    octaves = window.torn.octaves
    window.on_char(None, ord("-"))
    report["octaves_step"] = window.torn.octaves - octaves
    yield
    yield
    window.on_char(None, ord("s"))
    report["overlay_screenshot"] = str(window.screenshots[-1])
    window.on_char(None, ord(" "))
    yield from frames_until(lambda: not window.worker.busy, 600)
    paused_at = window.worker.snapshot.step
    window.on_char(None, ord("n"))
    report["one_step"] = (yield from frames_until(lambda: window.worker.snapshot.step == paused_at + 1))
    window.on_char(None, ord("r"))
    report["reset"] = (yield from frames_until(lambda: window.worker.status.resets == 1))
    report["reset_step"] = window.worker.snapshot.step
    report["reset_cracks"] = window.worker.snapshot.crack_edges.count
    texel = window.torn.texel_world_size
    window.on_scroll(None, 0.0, 6.0)  # zoom in 1.15^6 = 2.3 times
    yield
    report["texel_ratio"] = texel / window.torn.texel_world_size


def shared_files(pid: int) -> list:
    """The snapshot files in shared memory the simulation process ``pid`` left behind."""
    from warp_paper.viewer.transport import SHARED_DIR, file_prefix

    return [str(path) for path in SHARED_DIR.glob(file_prefix(pid) + "*")]


def drive(out_dir: Path) -> int:
    """An unloaded 12 x 12 sheet, bottom edge fixed, in a 640 x 480 window driven by drag_script;
    then a window on a simulation that fails in its third step."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # a script in its own process: no fixtures
    from helpers import make_scenario
    from test_viewer_worker import FailingSimulator

    from warp_paper.app.warp_init import init_warp
    from warp_paper.viewer.window import ViewerWindow

    init_warp()
    scenario = make_scenario("paper-fig1b", "mesh.grid=12", "load.loads=[]")
    report = {}
    window = ViewerWindow(scenario.simulator(), size=(640, 480), screenshot_dir=out_dir,
                          script=lambda w: drag_script(w, report), prepare=init_warp)
    code = window.run()
    report.update(worker=type(window.worker).__name__, worker_exit=window.worker.returncode,
                  worker_files=shared_files(window.worker.pid))
    failing_sim = FailingSimulator(scenario.model, scenario.control, scenario.settings.run, scenario.settings.solver)
    failing = ViewerWindow(failing_sim, size=(320, 240), prepare=init_warp)
    try:
        failing.run()
        report["failure"] = "none"
    except RuntimeError as exc:
        report["failure"] = str(exc)
    report.update(failed_worker_exit=failing.worker.returncode, failed_worker_files=shared_files(failing.worker.pid))
    print(json.dumps(report))
    return code


if __name__ == "__main__":
    sys.exit(drive(Path(sys.argv[1])))
