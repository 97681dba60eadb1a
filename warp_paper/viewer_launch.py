"""``warp-paper view`` and ``warp-paper demo``: the window when a display exists, PNG frames
rendered headless (EGL) otherwise. The viewer is imported only here, inside the functions, so the
core never imports moderngl or glfw."""

from __future__ import annotations

import os
from pathlib import Path

from .model import InputError

__all__ = ["launch", "demo", "has_display"]

DEMO_SCENARIO = "paper-fig1b"


def has_display() -> bool:
    """True when an X11 or Wayland display is named in the environment."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _check_counts(args) -> None:
    if not (isinstance(args.frames, int) and args.frames >= 1):
        raise InputError(f"--frames must be an integer >= 1, got {args.frames!r}")
    spf = getattr(args, "steps_per_frame", 1)
    if not (isinstance(spf, int) and spf >= 1):
        raise InputError(f"--steps-per-frame must be an integer >= 1, got {spf!r}")


def launch(args) -> int:
    """``warp-paper view``: the interactive window, or with --headless frames to --out."""
    from .cli import scenario_from_args

    _check_counts(args)
    if args.headless and args.out is None:
        raise InputError("view --headless needs --out DIR for its frames")
    if not args.headless and not has_display():
        raise InputError("view: no display (DISPLAY and WAYLAND_DISPLAY are unset); "
                         "use --headless --out DIR to render frames")
    scenario = scenario_from_args(args)
    if args.headless:
        return _render_headless(scenario, Path(args.out), args.frames, args.steps_per_frame,
                                claim_args=("view", getattr(args, "argv", ()), args.overwrite))
    from warp_paper.viewer.gpu import GLUnavailable

    try:
        return _open_window(scenario, args.steps_per_frame)
    except GLUnavailable as exc:
        raise InputError(f"view: {exc}; use --headless --out DIR to render frames") from None


def demo(args) -> int:
    """``warp-paper demo``: the paper's Fig. 1(b) scene in a window, or as frames in --out."""
    from .config import build, load_config

    _check_counts(args)
    scenario = build(*load_config(DEMO_SCENARIO))
    if not args.headless and has_display():
        from warp_paper.viewer.gpu import GLUnavailable

        try:
            return _open_window(scenario, 1)
        except GLUnavailable as exc:
            print(f"warp-paper demo: no window ({exc}); rendering frames instead", flush=True)
    return _render_headless(scenario, Path(args.out), args.frames, 1, claim_args=("demo", getattr(args, "argv", ()), False))


def _open_window(scenario, steps_per_frame: int) -> int:
    from warp_paper.viewer.window import ViewerWindow

    return ViewerWindow(scenario.simulator(), steps_per_frame=steps_per_frame, seed=scenario.seed).run()


def _render_headless(scenario, out: Path, frames: int, steps_per_frame: int, claim_args: tuple) -> int:
    """Render to ``out``, claimed (outdir.claim) with claim_args = (command, argv, overwrite)."""
    from warp_paper.viewer.gpu import GLUnavailable
    from warp_paper.viewer.headless import render_frames
    from warp_paper.viewer.session import SimSession

    from .outdir import claim

    command, argv, overwrite = claim_args
    session = SimSession(scenario.simulator(), steps_per_frame)
    try:
        with claim(out, command, argv, overwrite=overwrite):
            result = render_frames(session, frames, out, seed=scenario.seed)
    except GLUnavailable as exc:
        print(f"warp-paper: cannot render headless: {exc}", flush=True)
        return 1
    video = f", video {result.video}" if result.video else ""
    print(f"wrote {len(result.frames)} frames to {out}/ (frame_00000.png ...){video}; "
          f"{result.fracture_count} fracture events; renderer {result.renderer}", flush=True)
    if result.halted:
        print(f"warp-paper: simulation {result.message}", flush=True)
    return 1 if result.halted else 0
