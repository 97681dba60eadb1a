"""The ``warp-paper`` command line.

Exit codes: 0 done; 2 bad input (one line naming what and where, no traceback, nothing written);
1 an internal error or a simulation that cannot go on.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..errors import InputError, MeshError, SimulationError
from ..version import __version__
from .arguments import add_scenario_options, scenario_from_args
from .log import LEVELS, level_of
from .log import configure as configure_logging
from .sweep import add_sweep_options

__all__ = ["main", "build_parser"]


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line too (exit 2), like every other bad input."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="warp-paper", description="Paper tearing simulation (FEM + separation tensor)",
                     epilog="Benchmarks are not installed: run python -m bench from the repository.")
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="simulate a scenario and write its outputs")
    add_scenario_options(run)
    _add_output_options(run)

    res = sub.add_parser("resume", help="continue a run from a checkpoint (with the run's own output options)")
    res.add_argument("checkpoint", type=Path)
    _add_output_options(res, inherit=True)

    scen = sub.add_parser("scenarios", help="list the preset scenarios (or print one's TOML)")
    scen.add_argument("--show", metavar="NAME", help="print preset NAME's TOML (save it to start a --config file)")

    demo = sub.add_parser("demo", help="the default scene: a window when a display exists, else PNG frames")
    demo.add_argument("--out", type=Path, default=Path("out/demo"),
                      help="where headless frames go (a demo's own earlier output there is replaced)")
    demo.add_argument("--frames", type=int, default=60)
    demo.add_argument("--headless", action="store_true", help="render frames even when a display exists")
    _add_overlay_option(demo)

    view = sub.add_parser("view", help="the interactive viewer (or --headless frames)")
    add_scenario_options(view)
    view.add_argument("--headless", action="store_true")
    view.add_argument("--frames", type=int, default=60)
    view.add_argument("--out", type=Path)
    view.add_argument("--overwrite", action="store_true")
    view.add_argument("--steps-per-frame", type=int, default=1)
    _add_overlay_option(view)

    fig = sub.add_parser("figure", help="the paper's texture figures (noise comparison, a prescribed cut at two "
                                        "resolutions) and load-displacement curves of runs")
    fig.add_argument("name", choices=["noise", "prescribed-cut", "mesh-independence", "curve"],
                     help="noise: the paper's noise comparison; prescribed-cut (formerly mesh-independence): one "
                          "drawn cut rendered from an 8 x 8 and a 24 x 24 grid; curve: load against displacement "
                          "of the runs RUN_DIR ..., fracture events marked")
    fig.add_argument("runs", nargs="*", type=Path, metavar="RUN_DIR", help="curve: the --out directories of runs")
    fig.add_argument("--out", type=Path, required=True,
                     help="directory for the figure's files (others there are kept); curve: the image file "
                          "(.png, .svg, .pdf), its data beside it with .json")
    fig.add_argument("--region", help="curve: the load region to follow, e.g. load.loads[1] (default: the first)")
    fig.add_argument("--overwrite", action="store_true", help="replace this figure's files in --out")

    sweep = sub.add_parser("sweep", help="run the product of --vary lists, one run each, on Dask (sweep.py)")
    add_scenario_options(sweep)
    add_sweep_options(sweep)
    _add_log_options(parser, top=True)
    for command in sub.choices.values():  # also after the command: warp-paper run ... -v
        _add_log_options(command, top=False)
    return parser


def _add_log_options(p: argparse.ArgumentParser, top: bool) -> None:
    """-v/--verbose and --log-level (log.py); a command's own copies set nothing unless given."""
    unset = {} if top else {"default": argparse.SUPPRESS}
    p.add_argument("-v", "--verbose", action="count", **(unset or {"default": 0}),
                   help="log more to stderr: -v each fracture and the run's outputs, -vv each step's timings")
    p.add_argument("--log-level", type=str.lower, choices=LEVELS, metavar="LEVEL", **unset,
                   help=f"log messages of LEVEL and above ({', '.join(LEVELS)}; default warning)")


def _add_overlay_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--overlay", default="", metavar="LIST",
                   help="overlays to draw, a comma list of wireframe, stress, glyphs, nodes (the window's keys 1-4)")


def _add_output_options(p: argparse.ArgumentParser, inherit: bool = False) -> None:
    """Output flags; with ``inherit`` (resume) unset ones keep the checkpointed run's values."""
    p.add_argument("--out", type=Path, help="output directory (summary.json, states/, checkpoints/, export/)")
    p.add_argument("--save-states", action="store_true", help="write states/step_XXXXX.npz for each step")
    p.add_argument("--save-every", type=int, default=None if inherit else 1,
                   help="with --save-states/--export: every k-th step")
    p.add_argument("--checkpoint-every", type=int, default=None if inherit else 0,
                   help="write a checkpoint every K steps")
    p.add_argument("--export", default="", help="comma list of obj, ply, vtu (meshes per saved step), png "
                                               "(frames per saved step, joined into run.mp4 or run.gif) and "
                                               "usd (one stage: export/run.usda or .usdc; usda, usdc force one)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace warp-paper's earlier output in --out (only a directory warp-paper made)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def cmd_run(args) -> int:
    from .outdir import claim
    from .runner import Run

    scenario = scenario_from_args(args)
    options = _options(args)
    run = Run(scenario, options)  # builds the simulator: every check happens before --out is touched
    with claim(options.out_dir, "run", args.argv, overwrite=options.overwrite):
        return _execute(run, args)


def _options(args):
    from .runner import RunOptions

    return RunOptions(out_dir=args.out, save_states=args.save_states, save_every=args.save_every,
                      checkpoint_every=args.checkpoint_every, export=_export_formats(args.export, ()),
                      overwrite=args.overwrite)


def _export_formats(text: str, unset):
    """The --export comma list as a tuple of formats, or ``unset`` where the flag was not given."""
    return tuple(f for f in text.split(",") if f) if text else unset


def _execute(run, args) -> int:
    from ..simulation.progress import RunProgress
    from .interrupt import EXIT_INTERRUPTED, interrupted_line, stopping_on_signals

    progress = RunProgress(run.scenario.steps, initial=run.simulator.state.step, enabled=not args.quiet)
    try:
        with stopping_on_signals(run):
            summary = run.execute(progress)
    except SimulationError as exc:
        progress.close()
        print(f"warp-paper: simulation stopped: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:
        progress.close()
        print(f"warp-paper: cannot write the outputs: {_os_reason(exc)}", file=sys.stderr)
        return 1
    progress.close()
    if summary["interrupted"]:
        print(interrupted_line(summary, run.options.out_dir), file=sys.stderr)
        return EXIT_INTERRUPTED
    final = summary["final"]
    where = f"; outputs in {run.options.out_dir}" if run.options.out_dir else ""
    if not args.quiet:
        print(f"{summary['steps_run']} steps, {len(summary['events'])} fracture events, {final['nodes']} nodes, "
              f"{final['triangles']} triangles, {final['pieces']} piece(s){where}")
    return 0


def _os_reason(exc: OSError) -> str:
    """'disk full (No space left on device) writing PATH' and the like, in one line."""
    import errno

    what = {errno.ENOSPC: "disk full", errno.EDQUOT: "disk quota exceeded",
            errno.EROFS: "read-only file system"}.get(exc.errno)
    reason = f"{what} ({exc.strerror})" if what else (exc.strerror or str(exc))
    return f"{reason} writing {exc.filename}" if exc.filename else reason


def cmd_resume(args) -> int:
    from .outdir import claim
    from .runner import load_checkpoint, resume, resume_options

    if args.out is None:
        raise InputError("resume needs --out DIR")
    checkpoint = load_checkpoint(args.checkpoint)
    options = resume_options(checkpoint, args.out, {
        "save_states": args.save_states or None, "save_every": args.save_every,
        "checkpoint_every": args.checkpoint_every, "export": _export_formats(args.export, None),
        "overwrite": args.overwrite})
    run = resume(checkpoint, options)
    # --out naming the run's own directory (OUT/checkpoints/step_*.npz) continues the run there.
    in_place = Path(args.checkpoint).resolve().parent == Path(options.out_dir).resolve() / "checkpoints"
    with claim(options.out_dir, "resume", args.argv, overwrite=options.overwrite, keep=[args.checkpoint],
               continue_run=in_place):
        return _execute(run, args)


def cmd_scenarios(args) -> int:
    from .config import build, list_presets, load_config
    from .config_text import show_config

    if args.show is not None:
        scenario = build(*load_config(args.show))  # an unknown name is an InputError naming the presets
        print(show_config(scenario.settings), end="")
        return 0
    presets = list_presets()
    width = max(map(len, presets)) + 2
    for name, desc in presets.items():
        print(f"{name:<{width}}{desc}")
    print(f"{'custom':<{width}}your own TOML file: warp-paper run --config FILE (copy a preset to start)")
    return 0


def cmd_view(args) -> int:
    from .viewer_launch import launch

    return launch(args)


def cmd_demo(args) -> int:
    from .viewer_launch import demo

    return demo(args)


def cmd_figure(args) -> int:
    from . import figures_cli
    from .outdir import claim

    if args.name == "curve":
        from .figure_curve import run_curve_figure

        return run_curve_figure(args.runs, args.out, args.region, args.overwrite)
    if args.runs or args.region is not None:
        what = f"RUN_DIR {str(args.runs[0])!r}" if args.runs else "--region"
        raise InputError(f"figure {args.name} takes no {what} (only figure curve reads runs)")
    # A figure's own files are checked before the claim, so a refused figure touches nothing.
    figures_cli.check_out_dir(Path(args.out), figures_cli.figure_files(args.name), args.overwrite)
    with claim(args.out, "figure", args.argv, overwrite=args.overwrite):
        return figures_cli.run_figure(args.name, args.out, args.overwrite)


def cmd_sweep(args) -> int:
    from .sweep import require_dask, run_sweep

    require_dask()
    return run_sweep(args, scenario_from_args(args))


COMMANDS = {"run": cmd_run, "resume": cmd_resume, "scenarios": cmd_scenarios, "view": cmd_view, "demo": cmd_demo,
            "figure": cmd_figure, "sweep": cmd_sweep}


WARP_COMMANDS = ("run", "resume", "view", "demo")
"""The commands that start Warp (quietly, through warp_init); the others need no Warp."""


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else [str(a) for a in argv]
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # argparse: --help (0), or a bad option (2) after printing its one line
        return exc.code
    args.argv = argv
    configure_logging(level_of(args.verbose, args.log_level))
    if args.command in WARP_COMMANDS:
        from .warp_init import init_warp

        init_warp()
    try:
        return COMMANDS[args.command](args)
    except (InputError, MeshError) as exc:
        print(f"warp-paper: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # before a run started, or a third Ctrl-C
        from .interrupt import EXIT_INTERRUPTED

        print("\nwarp-paper: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except MemoryError:
        print(f"warp-paper: out of memory in '{args.command}' (a smaller mesh, or --max-nodes lower than the "
              "machine's memory, refuses such a size before it starts)", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
