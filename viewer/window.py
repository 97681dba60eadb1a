"""The interactive GLFW window: the simulation steps in a worker (its own process by default,
:mod:`.sim_process`) while this thread draws.

Input goes through the callbacks below (GLFW calls them; a test script may call them too, which
is how the window test drags a node). The mouse drags the nearest free node with a spring
(Simulator.set_drag), so a user can tear the sheet by hand.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Callable, Optional

import numpy as np

from warp_paper.errors import GLUnavailable
from warp_paper.viewer.gpu import share_cores_with_the_simulation
from warp_paper.viewer.renderer import RenderOptions
from warp_paper.viewer.session import default_drag_stiffness
from warp_paper.viewer.view import SheetView
from warp_paper.viewer.worker import start_worker

__all__ = ["ViewerWindow", "KEYS", "help_text"]

FRAME_S = 1.0 / 60.0      # frame cap (Xvfb and some drivers have no vsync)
PICK_RADIUS_PX = 40.0     # a press farther than this from every free node drags nothing
ZOOM_STEP = 1.15
TITLE_EVERY_S = 0.25
KEYS = (
    ("space", "pause / run the simulation"), ("n", "one step"), ("r", "reset the sheet"),
    ("1", "wireframe"), ("2", "stress colour map and legend"), ("3", "separation-tensor glyphs"),
    ("4", "fixed and loaded nodes, crack tips"), ("g", "paper grain"), ("t", "torn-edge textures"),
    ("+ / -", "more / fewer noise octaves"), ("s", "save a screenshot"), ("h", "print these keys"),
    ("q / esc", "quit"), ("left drag", "pull the nearest node (tears the sheet)"),
    ("right drag", "pan"), ("scroll", "zoom"),
)


def help_text() -> str:
    return "\n".join(f"  {k:<11} {what}" for k, what in KEYS)


class ViewerWindow:
    """A window on one Simulator. Raises GLUnavailable when no OpenGL 3.3 window can be made.

    steps_per_frame: most steps per batch; a batch runs at most every BATCH_S and stops after
    budget_s, in the simulation worker, while this thread draws at up to 60 frames per second.
    steps, until: the run's length and stop condition (see SimSession); the sheet stays as it
    is once the run is over, until r resets it. options: the overlays drawn at the start.
    worker: where the simulation steps (:data:`~.worker.WORKERS`; see :func:`~.worker.start_worker`);
    prepare: what a simulation process runs first (a picklable callable, the application's Warp
    start-up).
    script: optional ``script(window)`` generator, advanced once per frame (scripted input).
    """

    def __init__(self, sim, size=(960, 720), steps_per_frame: int = 1, paused: bool = False, seed: int = 0,
                 screenshot_dir: Path = Path("."), drag_stiffness: Optional[float] = None,
                 budget_s: float = 1.0 / 30.0, script: Optional[Callable] = None, steps: Optional[int] = None,
                 until: str = "steps", options: Optional[RenderOptions] = None, worker: str = "process",
                 prepare: Optional[Callable] = None):
        self.glfw = _open_glfw()
        share_cores_with_the_simulation(worker)
        self.window, self.ctx = _create_window(self.glfw, size)
        width, height = self.glfw.get_framebuffer_size(self.window)
        self.worker = start_worker(sim, worker, paused, prepare, steps_per_frame=steps_per_frame,
                                   budget_s=budget_s, steps=steps, until=until)
        try:
            self.view = SheetView(self.ctx, width, height, self.worker, options, seed)
        except BaseException:
            self.worker.stop()
            raise
        self.drag_stiffness = drag_stiffness or default_drag_stiffness(sim, self.worker.snapshot.edge_length)
        self.screenshot_dir = Path(screenshot_dir)
        self.screenshots: list = []
        self._script = script(self) if script else None
        self._cursor = np.zeros(2)
        self._drag_node: Optional[int] = None
        self._drag_sent = None
        self._pan_from: Optional[np.ndarray] = None
        self._title_at, self._title_step = time.perf_counter(), 0
        self._install_callbacks()

    @property
    def camera(self):
        return self.view.camera

    @property
    def options(self) -> RenderOptions:
        return self.view.options

    @property
    def torn(self):
        return self.view.torn

    # -- main loop ---------------------------------------------------------------------------
    def run(self) -> int:
        """Draw until the window closes; returns 0. The simulation worker is stopped on the way
        out, however the loop ends."""
        glfw = self.glfw
        print("warp-paper viewer: press h for the keys", flush=True)
        try:
            while not glfw.window_should_close(self.window):
                start = time.perf_counter()
                glfw.poll_events()
                self._advance_script()
                self._send_drag()
                if self.view.tick(start):
                    self.ctx.copy_framebuffer(self.ctx.screen, self.view.renderer.target)
                    glfw.swap_buffers(self.window)
                self._update_title()
                rest = FRAME_S - (time.perf_counter() - start)
                if rest > 0:
                    glfw.wait_events_timeout(rest)
        finally:
            self.worker.stop()
            self.view.release()
            glfw.destroy_window(self.window)
            glfw.terminate()
        return 0

    def close(self) -> None:
        """Close the window after this frame."""
        self.glfw.set_window_should_close(self.window, True)

    def _advance_script(self) -> None:
        if self._script is not None and next(self._script, StopIteration) is StopIteration:
            self._script = None

    def _update_title(self) -> None:
        """Steps per second (achieved, and what one batch could do), size, step, last event."""
        now = time.perf_counter()
        if now - self._title_at < TITLE_EVERY_S:
            return
        s, status = self.worker.snapshot, self.worker.status
        rate = max(s.step - self._title_step, 0) / (now - self._title_at)
        self._title_at, self._title_step = now, s.step
        parts = ["warp-paper", f"{rate:.0f} steps/s (up to {status.steps_per_second:.0f})",
                 f"{s.node_count} nodes", f"{s.tri_count} triangles", f"step {s.step}"]
        parts += [s.message] if s.message else []
        parts += ["starting the simulation"] if not self.worker.ready else []
        parts += ["halted, press r to reset"] if status.halted else []
        parts += ["press r to reset"] if status.finished else []
        parts += ["paused"] if self.worker.paused else []
        self.glfw.set_window_title(self.window, " | ".join(parts))

    # -- actions -------------------------------------------------------------------------------
    def save_screenshot(self) -> Path:
        """Write the last drawn frame as a PNG in screenshot_dir; returns its path."""
        from PIL import Image

        self.screenshot_dir.mkdir(parents=True, exist_ok=True)
        step = self.worker.snapshot.step
        path = self.screenshot_dir / f"warp-paper-step{step:05d}-{len(self.screenshots):03d}.png"
        Image.fromarray(self.view.renderer.read()).save(path)
        self.screenshots.append(path)
        print(f"screenshot: {path}", flush=True)
        return path

    def change_octaves(self, delta: int) -> None:
        """More or fewer turbulence octaves n in the torn edges (docs/method.md section 8, the paper's Fig. 12)."""
        self.view.set_octaves(self.torn.octaves + delta)
        print(f"noise octaves: {self.torn.octaves}", flush=True)

    def _toggle(self, name: str) -> None:
        setattr(self.options, name, not getattr(self.options, name))

    def _actions(self) -> dict:
        w = self.worker
        return {
            " ": w.toggle_pause, "n": lambda: w.submit("advance", 1), "r": lambda: w.submit("reset"),
            "1": lambda: self._toggle("wireframe"), "2": lambda: self._toggle("stress"),
            "3": lambda: self._toggle("glyphs"), "4": lambda: self._toggle("nodes"),
            "g": lambda: self._toggle("grain"), "t": lambda: self._toggle("torn"),
            "+": lambda: self.change_octaves(1), "=": lambda: self.change_octaves(1),
            "-": lambda: self.change_octaves(-1), "s": self.save_screenshot,
            "h": lambda: print("keys:\n" + help_text(), flush=True), "q": self.close,
        }

    # -- input callbacks (GLFW calls these; scripts may too) -------------------------------------
    def _install_callbacks(self) -> None:
        g, w = self.glfw, self.window
        g.set_char_callback(w, self.on_char)
        g.set_key_callback(w, self.on_key)
        g.set_mouse_button_callback(w, self.on_mouse_button)
        g.set_cursor_pos_callback(w, self.on_cursor_pos)
        g.set_scroll_callback(w, self.on_scroll)
        g.set_framebuffer_size_callback(w, self.on_framebuffer_size)
        g.set_window_refresh_callback(w, self.on_refresh)

    def on_char(self, window, codepoint: int) -> None:
        action = self._actions().get(chr(codepoint).lower())
        if action is not None:
            action()

    def on_key(self, window, key, scancode, action, mods) -> None:
        if key == self.glfw.KEY_ESCAPE and action == self.glfw.PRESS:
            self.close()

    def on_cursor_pos(self, window, x: float, y: float) -> None:
        """Cursor in window coordinates; kept in framebuffer pixels (they differ on HiDPI)."""
        framebuffer = np.array(self.glfw.get_framebuffer_size(self.window))
        scale = framebuffer / np.maximum(self.glfw.get_window_size(self.window), 1)
        cursor = np.array([x, y]) * scale
        if self._pan_from is not None:
            self.camera.pan(*(cursor - self._pan_from))
            self._pan_from = cursor
        self._cursor = cursor

    def on_mouse_button(self, window, button, action, mods) -> None:
        g = self.glfw
        if button == g.MOUSE_BUTTON_LEFT:
            self._drag_node = self._pick_node() if action == g.PRESS else None
        elif button == g.MOUSE_BUTTON_RIGHT:
            self._pan_from = self._cursor.copy() if action == g.PRESS else None

    def on_scroll(self, window, dx: float, dy: float) -> None:
        self.camera.zoom(ZOOM_STEP ** dy, *self._cursor)

    def on_framebuffer_size(self, window, width: int, height: int) -> None:
        if width and height:
            self.view.resize(width, height)

    def on_refresh(self, window) -> None:
        """The window's contents were damaged: draw the next frame even if nothing changed."""
        self.view.invalidate()

    def _pick_node(self) -> Optional[int]:
        """The free node nearest the cursor, if one lies within PICK_RADIUS_PX."""
        snap = self.worker.snapshot
        dist = np.linalg.norm(snap.node_position - self.camera.to_world(*self._cursor), axis=1)
        dist[snap.node_fixed] = np.inf
        node = int(np.argmin(dist))
        return node if dist[node] <= PICK_RADIUS_PX * self.camera.pixel_size() else None

    def _send_drag(self) -> None:
        """Pass the drag to the simulation worker once per frame (cursor events come faster)."""
        want = None if self._drag_node is None else (self._drag_node, tuple(self.camera.to_world(*self._cursor)))
        if want == self._drag_sent:
            return
        self._drag_sent = want
        if want is None:
            self.worker.submit("set_drag", None)
        else:
            self.worker.submit("set_drag", want[0], want[1], self.drag_stiffness)


def _open_glfw():
    try:
        import glfw
    except ImportError as exc:
        raise GLUnavailable(f"glfw is not installed ({exc}); pip install 'warp-paper[viewer]'") from None
    glfw.ERROR_REPORTING = "ignore"  # failures are reported below, as GLUnavailable
    if not glfw.init():
        raise GLUnavailable("GLFW could not initialise (no display: set DISPLAY or WAYLAND_DISPLAY)")
    return glfw


def _create_window(glfw, size):
    """(GLFW window, moderngl context) of an OpenGL 3.3 core window, current on this thread."""
    glfw.window_hint(glfw.CONTEXT_VERSION_MAJOR, 3)
    glfw.window_hint(glfw.CONTEXT_VERSION_MINOR, 3)
    glfw.window_hint(glfw.OPENGL_PROFILE, glfw.OPENGL_CORE_PROFILE)
    glfw.window_hint(glfw.OPENGL_FORWARD_COMPAT, True)
    window = glfw.create_window(int(size[0]), int(size[1]), "warp-paper", None, None)
    if not window:
        glfw.terminate()
        raise GLUnavailable("GLFW could not create an OpenGL 3.3 core window")
    glfw.make_context_current(window)
    glfw.swap_interval(1)
    import moderngl

    try:
        return window, moderngl.create_context(require=330)
    except Exception as exc:  # moderngl raises plain Exceptions for an unusable context
        glfw.destroy_window(window)
        glfw.terminate()
        raise GLUnavailable(f"the window's OpenGL context is unusable: {exc}") from None
