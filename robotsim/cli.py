"""Command line: `robotsim run | check | ...`. Wiring only; user errors become one line and exit status 2."""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn

from . import fileio
from .config import ConfigError, load
from .errors import OutputError, UsageError
from .fileio import committed, kept_since, together, write_json_atomic
from .heap import keep_freed_arrays
from .interrupts import guarded
from .progress import Progress

if TYPE_CHECKING:
    from .simulation import Result
    from .state import Observer
    from .video import VideoWriter
    from .world import World

__all__ = ["main", "UsageError"]


LAPLACIAN_PRINT_LIMIT = 12  # robots; larger Laplacians are left out of the analyze report


# --------------------------------------------------------------------------- helpers


def check_output_path(path: Path, option: str, suffixes: tuple[str, ...]) -> Path:
    """Reject an output path the run could not write, before any work starts."""
    if path.suffix.lower() not in suffixes:
        raise UsageError(f"{option} {path}: must end in {' or '.join(suffixes)}")
    if path.exists() and path.is_dir():
        raise UsageError(f"{option} {path}: is a directory")
    parent = path.parent if str(path.parent) else Path(".")
    probe = parent
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise UsageError(f"{option} {path}: {probe} is a file, not a directory")
    if not os.access(probe, os.W_OK):
        raise UsageError(f"{option} {path}: directory {probe} is not writable")
    try:  # what the permission bits cannot tell (/proc, a read-only mount): make the hidden temporary, then drop it
        fileio.PendingFile(path).discard()
    except OSError as exc:
        raise UsageError(f"{option} {path}: cannot be written: {exc.strerror or exc}") from None
    return path


def parse_sets(assignments: Sequence[str] | None) -> dict[str, object]:
    """`--set KEY=VALUE` options as an overrides dict; VALUE is a TOML value (`2`, `0.1`, `true`, `[1, 2]`,
    `{kind = "ring"}`), and a bare word that is not one is taken as a string (`--set graph.kind=ring`)."""
    import tomllib

    overrides: dict[str, object] = {}
    for text in assignments or ():
        key, sep, value = text.partition("=")
        key = key.strip()
        if not sep or not key:
            raise UsageError(f"--set {text}: expected KEY=VALUE, e.g. --set controller.gain=2")
        try:
            overrides[key] = tomllib.loads(f"value = {value.strip()}")["value"]
        except tomllib.TOMLDecodeError:
            overrides[key] = value.strip()
    return overrides


def info(message: str) -> None:
    print(message, file=sys.stderr)


# --------------------------------------------------------------------------- run


@together()  # the video, summary, log and figure of a run: all of them or, if it fails or is interrupted, none
def cmd_run(args: argparse.Namespace) -> int:
    world = load(args.world, overrides=parse_sets(args.set), overrides_from="--set")
    outputs = _RunOutputs.checked(args, world)
    from .advice import world_warnings
    from .simulation import Simulation

    for warning in world_warnings(world):  # real hazards: printed even with --quiet
        info(f"{world.source}: {warning}")
    from .precompile import in_background

    with in_background() as notice:  # on the first run after an install, a second core compiles kernels too
        progress = None if args.quiet else _run_progress(world, notice)
        sim = Simulation(world)
        writer, observers = (None, []) if outputs.video is None else _video(world, outputs.video)
        try:
            result = sim.run(observers=observers, progress=progress)
            if writer is not None:
                writer.close()
        except BaseException:
            if progress is not None:
                progress.close()  # the interruption message must not land on the bar's line
            if writer is not None:
                writer.abort()
            raise
    summary = result.summary.to_dict()
    write_json_atomic(outputs.summary, summary)
    extra = _write_run_extras(args, world, result, summary, outputs)
    if not args.quiet:
        met = summary.get("convergence_time")
        state = f"converged at t = {met:g} s" if summary["converged"] and met is not None else "not converged"
        where = "" if outputs.video is None else f"{outputs.video}, "
        info(f"{world.name}: {state} (ran {summary['sim_time']:g} s), {_measured_line(summary)}, "
             f"contacts {summary['robot_contacts']} -> {where}{outputs.summary}{extra}")
        info(f"  {summary['convergence']}")
        from .sensed_graph import graph_line

        graph = graph_line(summary.get("measured_graph") or {})
        if graph:
            info(f"  {graph}")
    return 0


@dataclass(frozen=True)
class _RunOutputs:
    """The files `robotsim run` writes, each checked writable before any work starts (None: not asked for)."""

    video: Path | None
    summary: Path
    plot: Path | None
    log: Path | None
    report: Path | None

    @classmethod
    def checked(cls, args: argparse.Namespace, world: World) -> _RunOutputs:
        from .logs import SUFFIXES as LOG_SUFFIXES
        from .plots import SUFFIXES as PLOT_SUFFIXES

        out_dir = Path("out")
        video = None if args.no_video else check_output_path(
            Path(args.output) if args.output else out_dir / f"{world.stem}.mp4", "-o", (".mp4",))
        summary = check_output_path(
            Path(args.summary) if args.summary else out_dir / f"{world.stem}.json", "--summary", (".json",))
        plot = check_output_path(Path(args.plot), "--plot", PLOT_SUFFIXES) if args.plot else None
        log = check_output_path(Path(args.log), "--log", LOG_SUFFIXES) if args.log else None
        report = check_output_path(Path(args.report), "--report", (".html", ".htm")) if args.report else None
        return cls(video, summary, plot, log, report)


def _run_progress(world: World, notice: str | None) -> Progress:
    """The run's progress display; on the first run after an install (`notice`: what to say of it) it first
    says that the kernels compile, at once: compiling prints nothing itself."""
    progress = Progress(world.stem, step_seconds=world.sim.control_dt)
    if notice is not None:
        info(notice)
        progress.waiting("compiling the kernels (once per install)")
    return progress


def _video(world: World, video: Path) -> tuple[VideoWriter, list[Observer]]:
    """The video writer of a run and the observer that draws each frame into it (off-screen)."""
    from .video import VideoWriter, even_size

    width, height = even_size(world.render.width, world.render.height)
    if (width, height) != (world.render.width, world.render.height):
        info(f"note: video size {world.render.width}x{world.render.height} rounded to {width}x{height} "
             f"(H.264 needs multiples of 16)")
    from .render import headless

    headless()  # frames are drawn off-screen: no display, no audio, no pygame banner on stdout
    from .scene import make_renderer, video_observer

    renderer = make_renderer(world, width, height)
    writer = VideoWriter(video, width, height, world.render.fps)
    return writer, [video_observer(writer, renderer, world)]


def _write_run_extras(args: argparse.Namespace, world: World, result: Result, summary: dict,
                      outputs: _RunOutputs) -> str:
    """The log, figure and report a run was asked for; returns their paths as text for the closing line."""
    extra = ""
    if outputs.plot is not None or outputs.log is not None:
        from . import logs

        if result.recorder is None:  # Simulation(world) records unless told not to
            raise RuntimeError("the run kept no record to log or plot")
        arrays = result.recorder.arrays()
        if outputs.log is not None:
            logs.save(outputs.log, arrays, world, summary)
            extra += f", {outputs.log}"
        if outputs.plot is not None:
            from .plots import save_figure

            save_figure(logs.RunLog(arrays, logs.world_dict(world), summary), outputs.plot)
            extra += f", {outputs.plot}"
    if outputs.report is not None:
        from .report import write_report

        video = outputs.video
        command = ["robotsim", "run", str(args.world)] + [f"--set={s}" for s in args.set or ()] \
            + ([] if video is None else ["-o", str(video)]) + (["--no-video"] if video is None else []) \
            + ["--report", str(outputs.report)]
        write_report(outputs.report, world, result, video=video, command=command)
        extra += f", {outputs.report}"
    return extra


def _measured_line(summary: dict) -> str:
    """The driven quantity's disagreement beside the prediction, e.g. the meeting point against c."""
    text = f"{summary['quantity']} disagreement {summary['disagreement_final']:.3g} {summary['quantity_unit']}"
    predicted, final = summary.get("predicted_meeting_point"), summary.get("final_meeting_point")
    if predicted is not None and final is not None:
        if summary.get("converged"):
            text += f", meeting point {_point(final)} m (predicted {_point(predicted)})"
        else:  # the points did not meet: their mean is only a centroid
            text += f", points' centroid {_point(final)} m (predicted meeting point {_point(predicted)})"
    if summary.get("predicted_heading") is not None and summary.get("final_heading") is not None:
        text += f", heading {summary['final_heading']:.4g} rad (predicted {summary['predicted_heading']:.4g})"
    floor = summary.get("predicted_noise_disagreement")
    if floor:
        text += f", predicted noise floor {floor:.3g} {summary['quantity_unit']}"
    return text + f", spread {summary['final_spread']:.3g} m"


def _point(values: Sequence[float]) -> str:
    return "(" + ", ".join(f"{v:.4g}" for v in values) + ")"


def cmd_check(args: argparse.Namespace) -> int:
    for path in args.worlds:
        world = load(path)
        from .advice import world_warnings
        from .laws import make_law

        make_law(world)  # a law that cannot be built (its __init__ raises or skips Law's) is a bad world too

        for warning in world_warnings(world):
            info(f"{path}: {warning}")
        if not args.quiet:
            print(f"{path}: ok ({world.robots.count} robots, {world.graph.kind} graph, {world.controller.kind})")
    return 0


# --------------------------------------------------------------------------- sandbox

SANDBOX_WORLDS = ("showcase_ring30.toml", "paper_fig9_rendezvous.toml")  # the first that exists is the default


def default_sandbox_world() -> Path:
    """The shipped world `robotsim sandbox` opens without an argument (from ./worlds or the source tree)."""
    from .catalog import shipped_dir

    shipped = shipped_dir()
    for folder in (Path("worlds"), *([shipped] if shipped is not None else [])):
        for name in SANDBOX_WORLDS:
            if (folder / name).is_file():
                return folder / name
    raise UsageError("sandbox: no default world found; give a world file, e.g. robotsim sandbox worlds/x.toml")


def cmd_sandbox(args: argparse.Namespace) -> int:
    world = load(args.world if args.world else default_sandbox_world())
    if args.frames is not None and args.frames < 1:
        raise UsageError(f"--frames {args.frames}: must be >= 1")
    screenshot = check_output_path(Path(args.screenshot), "--screenshot", (".png",)) if args.screenshot else None
    from .render import quiet

    quiet()  # a real window, but no audio device and no pygame banner on stdout
    from .precompile import in_background
    from .sandbox import NO_DISPLAY, NoDisplayError, Sandbox

    with in_background() as notice:  # on the first run after an install, a second core compiles kernels too
        if notice is not None:
            info(notice)
        try:
            sandbox = Sandbox(world)
        except NoDisplayError:
            raise UsageError(NO_DISPLAY) from None
        try:
            if not sandbox.realtime and args.frames is None:
                raise UsageError("sandbox: without a display (SDL_VIDEODRIVER=dummy) give --frames N")
            sandbox.run(args.frames)
            if screenshot is not None:
                sandbox.save_screenshot(screenshot)
                info(f"{world.name}: {sandbox.frames} frames, t = {sandbox.sim.time:g} s -> {screenshot}")
        finally:
            sandbox.close()
    return 0


# --------------------------------------------------------------------------- parser

COMMANDS: list[Callable[[argparse._SubParsersAction], None]] = []


def command(register: Callable[[argparse._SubParsersAction], None]) -> Callable[[argparse._SubParsersAction], None]:
    """Add a subcommand: `register(subparsers)` adds its parser and sets `func`."""
    COMMANDS.append(register)
    return register


@command
def _run_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="run a world file to an MP4 video and a JSON summary")
    p.add_argument("world", help="world file (.toml) or a shipped world's name (robotsim worlds)")
    p.add_argument("-o", "--output", help="video path (default out/<world>.mp4)")
    p.add_argument("--summary", help="summary JSON path (default out/<world>.json)")
    p.add_argument("--no-video", action="store_true", help="skip the video (numbers only, fast)")
    p.add_argument("--plot", metavar="FIG.png", help="also draw the paper's figure types (.png, .pdf or .svg)")
    p.add_argument("--log", metavar="RUN.npz", help="also write the recorded run (.npz or .csv) for numpy/pandas")
    p.add_argument("--report", metavar="PAGE.html", help="also write a self-contained report page (video, plots, "
                                                       "theory against measurement, world, versions)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a world key before validation, e.g. --set controller.gain=2 --set "
                        "robots[0].count=50 (VALUE is a TOML value; repeatable)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar or final line")
    p.add_argument("-v", "--verbose", action="store_true", help="with an error in your own law, print its full "
                                                               "traceback before the one line")
    p.set_defaults(func=cmd_run)


def _number(value: object, digits: int = 4) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.{digits}g}"
    return str(value)


def format_report(data: dict) -> str:
    """The plain-text `robotsim analyze` report."""
    from .theory import margin_lines

    lines = [f"{data['world']} ({data['source']})",
             f"  {data['robots']} robots, {data['graph_kind']} graph "
             f"({'directed' if data['directed'] else 'undirected'}, "
             f"{data['edges']} edges), controller {data['controller']}, gain {_number(data['gain'])}"]
    if data["laplacian"] is not None and data["robots"] <= LAPLACIAN_PRINT_LIMIT:
        lines.append("  Laplacian L = D - A (row i: robot i's in-neighbours):")
        for row in data["laplacian"]:
            lines.append("    [" + " ".join(f"{v:6.3g}" for v in row) + " ]")
    eig = data["eigenvalues"]
    if eig is not None:
        shown = eig if len(eig) <= 16 else eig[:8] + ["..."] + eig[-4:]
        text = ", ".join(x if isinstance(x, str) else (f"{x[0]:.4g}{x[1]:+.4g}j" if isinstance(x, list) else f"{x:.4g}")
                         for x in shown)
        lines.append(f"  eigenvalues: {text}")
    lines.append(f"  algebraic connectivity lambda_2 = {_number(data['algebraic_connectivity'])}, "
                 f"lambda_max = {_number(data['lambda_max'])}")
    if data["fiedler_vector"] is not None and data["robots"] <= LAPLACIAN_PRINT_LIMIT:
        lines.append("  Fiedler vector: [" + ", ".join(f"{v:.3g}" for v in data["fiedler_vector"]) + "]")
    connectivity = ("strongly connected" if data["strongly_connected"] else
                    "has a directed spanning tree" if data["has_spanning_tree"] else
                    f"no spanning tree; {len(data['components'])} component(s)")
    roots = data["roots"]
    roots_text = ("every robot" if len(roots) == data["robots"] and len(roots) > 1 else
                  str(roots) if len(roots) <= 16 else f"{roots[:16]} ... ({len(roots)} robots)")
    lines.append(f"  connectivity: {connectivity}; roots: {roots_text}; "
                 f"{'balanced' if data['balanced'] else 'not balanced'}")
    if data.get("gain") is None:
        lines.append(f"  law '{data['law']}' declares no gain g of x' = -g L x: no linear predictions")
    elif data["consensus_weights"] is not None and data["predicted_consensus"] is not None:
        p = data["consensus_weights"]
        lines.append("  consensus weights p: [" + ", ".join(f"{v:.3g}" for v in p[:16])
                     + (", ..." if len(p) > 16 else "") + "]")
        lines.append(f"  predicted consensus ({data['consensus_quantity']}): c = sum p_i x_i(0) = "
                     f"{[round(v, 4) for v in data['predicted_consensus']]} "
                     f"(plain average {[round(v, 4) for v in data['average']]})")
    lines.append(f"  time constant 1 / (gain Re lambda_2) = {_number(data['time_constant'])} s; "
                 f"100x smaller disagreement after {_number(data['shrink_100x_time'])} s")
    lines.append("  predicted rate of ln(disagreement) for this world's discrete law: "
                 f"{_number(data['predicted_rate'])} 1/s")
    if data.get("predicted_noise_disagreement"):
        lines.append(f"  noise {data['noise']:g} m: predicted steady-state disagreement "
                     f"{data['predicted_noise_disagreement']:.3g} m (RMS)")
    lines.extend(margin_lines(data))
    if data["leader"] is not None:
        root = "root of a spanning tree" if data["leader_is_root"] else "NOT a root"
        lines.append(f"  leader robot {data['leader']}: {root}")
    for note in data["notes"]:
        lines.append(f"  note: {note}")
    for warning in data["warnings"]:
        lines.append(f"  WARNING: {warning}")
    return "\n".join(lines)


def cmd_analyze(args: argparse.Namespace) -> int:
    from .theory import analyze_world

    world = load(args.world)
    data = analyze_world(world)
    if data.get("fiedler_vector") is not None and data.get("connected") is False:
        # lambda_2 = 0 on a graph in pieces: any vector constant on each component is "the" eigenvector, so the
        # one computed says nothing the components do not (swarm_1000: 1000 entries for one isolated robot)
        data["fiedler_vector"] = None
        data["notes"] = [*data.get("notes", []), f"no Fiedler vector: the graph is not connected "
                         f"({len(data.get('components') or [])} components, lambda_2 = 0), so the eigenvector of "
                         f"lambda_2 only restates the components"]
    if args.json:
        print(json.dumps(data, indent=2))
    else:
        print(format_report(data))
    return 0


@command
def _analyze_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("analyze", help="what consensus theory predicts for a world: spectrum, c, rates, bounds")
    p.add_argument("world", help="world file (.toml) or a shipped world's name (robotsim worlds)")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=cmd_analyze)


def cmd_plot(args: argparse.Namespace) -> int:
    from . import logs
    from .plots import SUFFIXES as PLOT_SUFFIXES
    from .plots import save_figure

    source = Path(args.run)
    if source.suffix.lower() not in logs.SUFFIXES:
        raise UsageError(f"{source}: a run log must end in .npz or .csv (write one with robotsim run --log)")
    output = check_output_path(Path(args.output) if args.output else source.with_suffix(".png"), "-o",
                               PLOT_SUFFIXES)
    try:
        run = logs.load(source)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    save_figure(run, output)
    if not args.quiet:
        info(f"{run.summary.get('world', source.stem)} -> {output}")
    return 0


def cmd_laws(args: argparse.Namespace) -> int:
    from .laws import available, find, unavailable

    if args.names:  # a MODULE:NAME is looked for in the current folder, then on sys.path
        laws, broken = {name: find(name, os.getcwd(), where="robotsim laws") for name in args.names}, {}
    else:
        laws, broken = available(), unavailable()
    for name in sorted(laws):
        law = laws[name]
        print(f"{name}: {law.doc()}")
        print(f"  drives: {law.drives_text()}; common keys: gain (1/s), lookahead (m), period (s)")
        for parameter in law.parameters:
            print(f"  {parameter.describe()}")
    for name in sorted(broken):  # installed, but it cannot be loaded: listed with why
        print(f"{name}: cannot be loaded ({broken[name]})")
    if not args.quiet and not args.names:
        print("your own: [controller] kind = \"MODULE:NAME\" (MODULE.py beside the world file), "
              "robotsim.laws.register, or the entry-point group robotsim.laws (see docs/laws.md)")
    return 0


@command
def _laws_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("laws", help="list every available consensus law with its parameters, defaults and units")
    p.add_argument("names", nargs="*", metavar="LAW", help="describe only these (a name or MODULE:NAME, MODULE.py "
                                                          "in the current folder or on sys.path)")
    p.add_argument("-q", "--quiet", action="store_true", help="only the laws, without the line on writing your own")
    p.set_defaults(func=cmd_laws)


@command
def _plot_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plot", help="draw the paper's figure types from a run log (robotsim run --log)")
    p.add_argument("run", help="run log (.npz or .csv)")
    p.add_argument("-o", "--output", help="figure path (.png, .pdf or .svg; default beside the log)")
    p.add_argument("-q", "--quiet", action="store_true", help="no line naming the figure written")
    p.set_defaults(func=cmd_plot)


def cmd_worlds(args: argparse.Namespace) -> int:
    from .catalog import copy_worlds, describe, shipped_dir, shipped_worlds

    worlds = shipped_worlds()
    if not worlds:
        raise UsageError("worlds: no shipped worlds found in this installation")
    if args.copy:
        destination = Path(args.copy)
        if destination.exists() and not destination.is_dir():
            raise UsageError(f"--copy {destination}: is not a directory")
        try:
            written, kept = copy_worlds(destination)
        except OSError as exc:
            raise UsageError(f"--copy {destination}: {exc.strerror or exc}") from None
        if not args.quiet:
            count = f"{len(written)} world{'' if len(written) == 1 else 's'}"
            names = ", ".join(p.name for p in kept[:4]) + (f" and {len(kept) - 4} more" if len(kept) > 4 else "")
            note = f"; kept the {len(kept)} already there ({names})" if kept else ""
            info(f"{count} -> {destination}/ (edit them, then robotsim run {destination}/NAME.toml){note}")
        return 0
    width = max(len(name) for name in worlds)
    for name, path in worlds.items():
        print(f"{name:<{width}}  {describe(path)}")
    if not args.quiet:
        info(f"{len(worlds)} worlds in {shipped_dir()}; run one by name: robotsim run {next(iter(worlds))}")
    return 0


@command
def _worlds_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("worlds", help="list the shipped worlds (any command takes their names), or copy them")
    p.add_argument("--copy", metavar="DIR",
                   help="copy the shipped world files into DIR for editing (files already there are kept)")
    p.add_argument("-q", "--quiet", action="store_true", help="no closing line (how many worlds, where)")
    p.set_defaults(func=cmd_worlds)


@command
def _check_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("check", help="validate world files or shipped worlds' names; exit 2 on the first bad one")
    p.add_argument("worlds", nargs="+", metavar="world",
                   help="world file (.toml) or a shipped world's name (robotsim worlds)")
    p.add_argument("-q", "--quiet", action="store_true", help="no 'ok' line per world (warnings still print)")
    p.set_defaults(func=cmd_check)


@command
def _sandbox_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sandbox", help="open a world in a window: drive, drag, add and remove robots live (H: help)")
    p.add_argument("world", nargs="?", help=f"world file (.toml; default worlds/{SANDBOX_WORLDS[0]} or "
                                             f"{SANDBOX_WORLDS[-1]})")
    p.add_argument("--frames", type=int, help="run this many frames, then exit (smoke tests, docs)")
    p.add_argument("--screenshot", help="save the last frame as this PNG")
    p.set_defaults(func=cmd_sandbox)


def _sweep_metrics(args: argparse.Namespace, sweep: object) -> tuple[str, ...]:
    """The metrics `--plot` draws, each checked against the columns runs.csv will have (before any run), the error
    naming where a bad name came from: `--metrics` or the sweep file's `metrics`."""
    from .sweep import Sweep
    from .sweep.columns import check_metrics, sweep_columns

    assert isinstance(sweep, Sweep)
    columns = sweep_columns(sweep)
    check_metrics(sweep.metrics, columns, f"{args.sweep}: metrics")
    if not args.metrics:
        return sweep.metrics
    chosen = tuple(m.strip() for m in args.metrics.split(",") if m.strip())
    if not chosen:
        raise UsageError(f"--metrics {args.metrics!r}: give summary names, e.g. --metrics converged,final_spread")
    check_metrics(chosen, columns, "--metrics")
    return chosen


def cmd_sweep(args: argparse.Namespace) -> int:
    from .sweep import load_sweep, run_sweep

    sweep = load_sweep(args.sweep)  # every run resolved and validated: nothing starts on a bad sweep
    metrics = _sweep_metrics(args, sweep)
    if args.dry_run:
        print(f"{args.sweep}: {len(sweep.runs)} runs of {sweep.world_path} ({sweep.mode}, {sweep.seeds} seed"
              f"{'s' if sweep.seeds != 1 else ''} per point), every world valid, metrics {', '.join(metrics)}")
        for run in sweep.runs:
            print(f"  run {run.index}: {run.describe()}")
        return 0
    out = Path(args.output) if args.output else Path("out") / sweep.stem
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers {args.workers}: must be >= 1")
    if args.retries < 0:
        raise UsageError(f"--retries {args.retries}: must be >= 0")
    scheduler = args.scheduler or os.environ.get("DASK_SCHEDULER_ADDRESS") or None
    if scheduler and args.workers is not None:
        raise UsageError(f"--workers {args.workers}: only for the local cluster; the cluster at {scheduler} "
                         f"(--scheduler or DASK_SCHEDULER_ADDRESS) has its own workers")
    if scheduler and args.serial:
        raise UsageError(f"--serial: runs in this process, not on the cluster at {scheduler}")
    plot_path = None
    if args.plot is not None:
        from .plots import SUFFIXES as PLOT_SUFFIXES

        plot_path = check_output_path(Path(args.plot) if args.plot else out / "sweep.png", "--plot", PLOT_SUFFIXES)
    outcome = run_sweep(sweep, out, workers=args.workers, scheduler=scheduler, serial=args.serial,
                        resume=args.resume, force=args.force, logs=args.logs, retries=args.retries,
                        dashboard=args.dashboard, progress=not args.quiet, info=info)
    if outcome.status != "complete":
        info(f"{sweep.stem}: interrupted; {outcome.ok + outcome.failed} of {outcome.total} runs recorded in "
             f"{outcome.runs_csv} (robotsim sweep {args.sweep} -o {out} --resume continues)")
        return outcome.exit_status
    extra = ""
    if plot_path is not None:
        from .sweep.plots import plot_sweep

        plot_sweep(out / "runs.csv", sweep, plot_path, metrics=metrics)
        extra = f", {plot_path}"
    resumed = f" ({outcome.resumed} from before)" if outcome.resumed else ""
    # always the last line, -q or not: a sweep whose runs all failed must not pass for a quiet success
    info(f"{sweep.stem}: {outcome.ok} ok, {outcome.failed} failed of {outcome.total} runs{resumed} -> "
         f"{outcome.runs_csv}, {outcome.sweep_json}{extra}")
    return SWEEP_FAILED if outcome.failed else 0


SWEEP_FAILED = 1  # exit status of a sweep that ran to its end with at least one failed run
SWEEP_EPILOG = """exit status: 0 every run ok; 1 the sweep ran to its end but at least one run failed (runs.csv's
status and error columns say which and why); 2 a bad sweep file, world, metric or option (nothing run);
130, 143, 129 stopped by SIGINT, SIGTERM, SIGHUP (--resume continues); 141 its output pipe was closed."""


@command
def _sweep_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sweep", help="run a sweep file (parameters x seeds) on Dask; one CSV row per run",
                       epilog=SWEEP_EPILOG)
    p.add_argument("sweep", help="sweep file (.toml)")
    p.add_argument("-o", "--output", metavar="DIR", help="output folder (default out/<sweep>/): runs.csv, sweep.json")
    p.add_argument("--workers", type=int, help="local worker processes (default: one per core)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="an existing Dask scheduler, e.g. tcp://10.0.0.5:8786 (default $DASK_SCHEDULER_ADDRESS; "
                        "else a local cluster)")
    p.add_argument("--serial", action="store_true", help="run in this process, no Dask (debugging)")
    p.add_argument("--dry-run", action="store_true",
                   help="validate every run's world and the metric names and list the runs; run nothing")
    p.add_argument("--resume", action="store_true", help="keep the runs already in DIR/runs.csv, run the rest")
    p.add_argument("--force", action="store_true", help="start over even if DIR/runs.csv exists")
    p.add_argument("--logs", action="store_true", help="also bring back each run's recording: DIR/logs/run-NNNNN.npz")
    p.add_argument("--retries", type=int, default=2,
                   help="times a run is retried when its worker dies (default 2), then recorded failed; on "
                        "--scheduler, that scheduler's allowed-failures decides")
    p.add_argument("--plot", nargs="?", const="", metavar="FIG.png",
                   help="draw metrics against each axis, mean and 5-95%% band over seeds (default DIR/sweep.png)")
    p.add_argument("--metrics", metavar="A,B", help="runs.csv columns to plot (default the sweep's metrics); "
                                                    "checked before any run")
    shown = p.add_mutually_exclusive_group()
    shown.add_argument("--dashboard", action="store_true", default=None,
                       help="start the Dask dashboard, and say so if bokeh is missing (default: started when "
                            "bokeh is installed, silently skipped when not)")
    shown.add_argument("--no-dashboard", dest="dashboard", action="store_false", help="do not start it")
    p.add_argument("-q", "--quiet", action="store_true",
                   help="no progress; the last line (the counts, or what stopped it) is always printed")
    p.set_defaults(func=cmd_sweep, dashboard=None)


BARE_HINT = ("give a command: robotsim run paper_fig9_rendezvous (a shipped world; robotsim worlds lists them), "
             "robotsim check FILE.toml, robotsim sandbox; robotsim --help lists every command, "
             "robotsim COMMAND --help its options")


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, exit 2, like every other user error
        raise UsageError(f"{self.prog}: {message}")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="robotsim", description="Physics-based multi-robot consensus simulator.")
    from . import __version__

    parser.add_argument("--version", action="version", version=f"robotsim {__version__}")
    sub = parser.add_subparsers(dest="command", parser_class=_Parser, metavar="COMMAND")
    for register in COMMANDS:
        register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """The command line: user errors are one line and exit 2, an output that could not be finished one line and
    exit 1; signals and closed pipes see robotsim.interrupts."""
    return guarded(_main, argv)


def _main(argv: Sequence[str] | None) -> int:
    already = len(committed())
    keep_freed_arrays()  # this process runs simulations: each step's fresh arrays reuse the last step's memory
    args = None
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        if args.command is None:  # bare `robotsim`: what it can do and where to start, not an error line
            parser.print_usage(sys.stderr)
            print(BARE_HINT, file=sys.stderr)
            return 2
        return args.func(args)
    except (ConfigError, UsageError) as exc:
        if getattr(args, "verbose", False) and exc.__cause__ is not None:  # the user's code raised: its traceback
            import traceback

            traceback.print_exception(exc.__cause__, file=sys.stderr)
        print(str(exc), file=sys.stderr)
        return 2
    except BrokenPipeError:
        raise  # (robotsim.interrupts: a closed pipe ends the command quietly)
    except (OutputError, OSError) as exc:  # the disk full, a folder removed mid-run, the encoder gone
        if fileio.stop_requested is not None:  # a signal stopped the encoder or the write: its line, not this one
            raise
        if isinstance(exc, OSError) and exc.filename is not None:
            reason = f"cannot write {fileio.shown_path(exc.filename)}: {exc.strerror or exc}"
        else:
            reason = str(exc)
        print(f"robotsim: {reason}; {kept_since(already)}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
