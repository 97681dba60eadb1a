"""``warp-paper view`` and ``warp-paper demo``: the window when a display exists, PNG frames
rendered headless (EGL) otherwise. The viewer is imported only here, inside the functions, so the
core never imports moderngl or glfw."""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import InputError

__all__ = ["launch", "demo", "has_display", "OVERLAYS", "parse_overlays"]

OVERLAYS = ("wireframe", "stress", "glyphs", "nodes")
"""The overlays --overlay switches on: the window's keys 1-4 (viewer.renderer.RenderOptions)."""


def parse_overlays(text: str) -> tuple:
    """The --overlay comma list (e.g. 'stress,glyphs') as a tuple of overlay names."""
    names = tuple(n.strip() for n in (text or "").split(",") if n.strip())
    for name in names:
        if name not in OVERLAYS:
            raise InputError(f"--overlay: unknown overlay {name!r}; choose from {', '.join(OVERLAYS)}")
    return names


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
    from .arguments import scenario_from_args

    _check_counts(args)
    overlays = parse_overlays(args.overlay)
    if args.headless and args.out is None:
        raise InputError("view --headless needs --out DIR for its frames")
    if not args.headless and not has_display():
        raise InputError("view: no display (DISPLAY and WAYLAND_DISPLAY are unset); "
                         "use --headless --out DIR to render frames")
    scenario = scenario_from_args(args)
    if args.headless:
        return _render_headless(scenario, Path(args.out), args.frames, args.steps_per_frame,
                                claim_args=("view", getattr(args, "argv", ()), args.overwrite), overlays=overlays)
    from ..errors import GLUnavailable

    try:
        return _open_window(scenario, args.steps_per_frame, overlays)
    except GLUnavailable as exc:
        raise InputError(f"view: {exc}; use --headless --out DIR to render frames") from None


def demo(args) -> int:
    """``warp-paper demo``: the paper's Fig. 1(b) scene in a window, or as frames in --out."""
    from .config import build, load_config

    _check_counts(args)
    overlays = parse_overlays(args.overlay)
    scenario = build(*load_config())  # the default scenario
    if not args.headless and has_display():
        from ..errors import GLUnavailable

        try:
            return _open_window(scenario, 1, overlays)
        except GLUnavailable as exc:
            print(f"warp-paper demo: no window ({exc}); rendering frames instead", flush=True)
    return _render_headless(scenario, Path(args.out), args.frames, 1,
                            claim_args=("demo", getattr(args, "argv", ()), False), overlays=overlays)


def _render_options(overlays: tuple):
    from warp_paper.viewer.renderer import RenderOptions

    return RenderOptions(**{name: True for name in overlays})


def _open_window(scenario, steps_per_frame: int, overlays: tuple = ()) -> int:
    from warp_paper.viewer.window import ViewerWindow

    from .warp_init import init_warp

    return ViewerWindow(scenario.simulator(), steps_per_frame=steps_per_frame, seed=scenario.seed,
                        steps=scenario.steps, until=scenario.until, options=_render_options(overlays),
                        prepare=init_warp).run()


def _render_headless(scenario, out: Path, frames: int, steps_per_frame: int, claim_args: tuple,
                     overlays: tuple = ()) -> int:
    """Render to ``out``, claimed (outdir.claim) with claim_args = (command, argv, overwrite)."""
    from warp_paper.viewer.headless import render_frames
    from warp_paper.viewer.session import SimSession

    from ..errors import GLUnavailable
    from .outdir import claim

    command, argv, overwrite = claim_args
    session = SimSession(scenario.simulator(), steps_per_frame, steps=scenario.steps, until=scenario.until)
    try:
        with claim(out, command, argv, overwrite=overwrite):
            result = render_frames(session, frames, out, seed=scenario.seed, options=_render_options(overlays))
    except GLUnavailable as exc:
        print(f"warp-paper: cannot render headless: {exc}", flush=True)
        return 1
    video = f", video {result.video}" if result.video else ""
    print(f"wrote {len(result.frames)} frames to {out}/ (frame_00000.png ...){video}; "
          f"{result.fracture_count} fracture events; renderer {result.renderer}", flush=True)
    if result.halted:
        print(f"warp-paper: simulation {result.message}", flush=True)
    elif result.end:
        print(f"the run is over ({result.end}): no frames after it", flush=True)
    return 1 if result.halted else 0
