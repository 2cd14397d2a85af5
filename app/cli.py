"""The `asis` command line. The only place (with the server) that turns `AsisError` into text and exit codes.

Exit codes: 0 success; 2 a user error (bad file, bad option, an unreadable input, an output that cannot be
written) with one `asis: …` line on stderr; 1 an internal error (a bug): one `asis: internal error` line, then
the traceback to report; 130 cancelled (Ctrl-C).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import re
import signal
import sys
import tempfile
import time
import traceback
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn

import numpy as np
from rich.console import Console

from pipeline import atomic
from pipeline.decimate import DEFAULT_POINT_BUDGET, cached_preview
from pipeline.distributed import SCHEDULER_ADDRESS, Cluster, connected
from pipeline.errors import AsisError, ScanError, printable
from pipeline.io import SUPPORTED_SUFFIXES, ScanSet, read_scans
from pipeline.progress import Progress
from pipeline.project import Project, create_project, is_project, open_project

DEFAULT_DEMO_FOLDER = Path("examples/demo-project")
NOT_YET: dict[str, str] = {}

err = Console(stderr=True, highlight=False, soft_wrap=True)
out = Console(highlight=False, soft_wrap=True)


def main(argv: Sequence[str] | None = None) -> int:
    arguments = list(sys.argv[1:] if argv is None else argv)
    if arguments and arguments[0] in NOT_YET and not {"-h", "--help"} & set(arguments):
        _complain(f"'{arguments[0]}' is not available yet: {NOT_YET[arguments[0]]} is still being built")
        return 2
    try:
        args = _parser().parse_args(arguments)
    except SystemExit as done:  # --help (0) or a bad option (2, its one line already printed)
        return done.code if isinstance(done.code, int) else 2
    return _run(args)


def _run(args: argparse.Namespace) -> int:
    """Run the command; every failure becomes one line and an exit code (a bug also its traceback)."""
    try:
        return int(args.run(args) or 0)
    except AsisError as error:
        _complain(str(error))
        return 2
    except KeyboardInterrupt:
        _complain("cancelled")
        return 130
    except OSError as error:  # a file the commands did not name themselves: unreadable, a folder, a full disk
        _complain(_os_message(error))
        return 2
    except Exception as error:  # a bug: one line to read, then the traceback to report
        _complain(f"internal error (a bug in asis; please report it with the traceback below): "
                  f"{type(error).__name__}: {error}")
        err.print(_printable(traceback.format_exc()), markup=False, highlight=False, end="")
        return 1


def _os_message(error: OSError) -> str:
    """`FILE: cause` (or `FILE -> OTHER: cause` for a rename), the cause in strerror's words."""
    cause = atomic.os_cause(error)
    if error.filename is None:
        return cause
    names = [os.fsdecode(error.filename)] + ([] if error.filename2 is None else [os.fsdecode(error.filename2)])
    return f"{' -> '.join(names)}: {cause}"


def _complain(message: str) -> None:
    """One `asis: …` line on stderr: control characters of file names and file contents (a newline, a
    terminal escape) are shown escaped, so they can neither split the line nor drive the terminal."""
    err.print(printable(_printable(f"asis: {message}")), markup=False, highlight=False, soft_wrap=True)


def _printable(text: str) -> str:
    """`text` with the undecodable bytes of file names (surrogate escapes) shown as `\\xNN`, so it prints."""
    return text.encode("utf-8", "surrogateescape").decode("utf-8", "backslashreplace")


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (DESIGN.md §4.1) and options that refuse to be given twice."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.register("action", None, _StoreOnce)  # what add_argument uses when no action is named
        self.register("action", "store", _StoreOnce)
        self.register("action", "store_true", _StoreTrueOnce)

    def error(self, message: str) -> NoReturn:
        _complain(f"{message} (see `{self.prog} --help`)")
        self.exit(2)


def _refuse_repeat(action: argparse.Action, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                   option: str | None) -> None:
    """argparse keeps the last of a repeated option; a second value is more likely a mistake than a change."""
    if option is None:
        return  # a positional: argparse calls it once
    given = namespace.__dict__.setdefault("_given", set())
    if action.dest in given:
        raise argparse.ArgumentError(action, "given twice; it takes one value")
    given.add(action.dest)


class _StoreOnce(argparse._StoreAction):
    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any,
                 option_string: str | None = None) -> None:
        _refuse_repeat(self, parser, namespace, option_string)
        super().__call__(parser, namespace, values, option_string)


class _StoreTrueOnce(argparse._StoreTrueAction):
    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any,
                 option_string: str | None = None) -> None:
        _refuse_repeat(self, parser, namespace, option_string)
        super().__call__(parser, namespace, values, option_string)


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="asis", description="As-is BIM checking: small wall components from registered colour laser scans."
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    init = commands.add_parser("init", help="create a project folder from scan files")
    init.add_argument("project", type=Path)
    init.add_argument("--scan", type=Path, nargs="+", action="extend", required=True, metavar="FILE",
                      help=f"scan files ({', '.join(SUPPORTED_SUFFIXES)}); --scan A B and --scan A --scan B")
    init.add_argument("--library", type=Path, help="object library folder (library.json)")
    init.add_argument("--skip-bad", action="store_true", help="skip unreadable scans instead of stopping")
    init.set_defaults(run=_init)

    info = commands.add_parser("info", help="describe a project or scan files")
    info.add_argument("paths", type=Path, nargs="+", metavar="PROJECT|FILE")
    info.add_argument("--skip-bad", action="store_true", help="report unreadable scans and go on")
    info.set_defaults(run=_info)

    serve = commands.add_parser("serve", help="open the browser app on a project")
    _serve_options(serve)
    serve.add_argument("project", type=Path)
    serve.set_defaults(run=_serve)

    demo = commands.add_parser("demo", help="build the example building (if missing) and serve it")
    demo.add_argument("folder", type=Path, nargs="?", default=DEFAULT_DEMO_FOLDER)
    demo.add_argument("--seed", type=int, default=0)
    _serve_options(demo)
    demo.set_defaults(run=_demo)

    walls = commands.add_parser("walls", help="find walls and build their RGB-D orthoimages (cached)")
    walls.add_argument("project", type=Path)
    walls.add_argument("--preview", type=Path, metavar="DIR", help="write a PNG sheet per wall into DIR")
    walls.add_argument("--force", action="store_true", help="recompute even when the cache is current")
    _cluster_options(walls)
    walls.set_defaults(run=_walls)

    detect = commands.add_parser("detect", help="recognise wall components in scans or a project")
    detect.add_argument("paths", type=Path, nargs="+", metavar="SCAN|PROJECT")
    detect.add_argument("--library", type=Path, help="object library (default: the project's, else the bundled one)")
    detect.add_argument("--out", type=Path, help="detections file (default for a project: PROJECT/detections.json)")
    detect.add_argument("--walls", action="extend", type=_wall_ids, metavar="W1,W3",
                        help="only these walls: --walls W1,W3 or --walls W1 --walls W3")
    detect.add_argument("--skip-bad", action="store_true", help="skip unreadable scans instead of stopping")
    detect.add_argument("--no-finishes", action="store_true",
                        help="do not classify the walls' finishes (plaster, tiles, wood, glass, concrete, wallpaper)")
    detect.add_argument("--no-floors", action="store_true",
                        help="do not classify the storeys' floor finishes (floor tiles, parquet, carpet, vinyl, "
                             "polished concrete)")
    detect.add_argument("--no-unknowns", action="store_true",
                        help="do not propose objects of no library type that stand proud of a wall (type unknown)")
    _cluster_options(detect)
    detect.set_defaults(run=_detect)

    learn = commands.add_parser("learn", help="learn the type classifier from a project's reviews, re-score its "
                                              "open proposals")
    learn.add_argument("project", type=Path)
    learn.set_defaults(run=_learn)

    evaluate = commands.add_parser("evaluate", help="compare a detections file with a truth file")
    evaluate.add_argument("detections", type=Path)
    evaluate.add_argument("--truth", type=Path, required=True)
    evaluate.add_argument("--report", type=Path, metavar="DIR", help="write report.md/html and per-wall PNGs")
    evaluate.add_argument("--library", type=Path, help="library whose types the truth should use")
    evaluate.add_argument("--project", type=Path, help="project whose orthoimages the report draws on")
    evaluate.add_argument("--walls-truth", type=Path, metavar="WALLS_TRUTH.json",
                          help="building truth with finish regions (default: walls_truth.json beside the truth file)")
    evaluate.set_defaults(run=_evaluate)

    library = commands.add_parser("library", help="manage object libraries")
    library_commands = library.add_subparsers(dest="library_command", required=True, metavar="ACTION")
    add_image = library_commands.add_parser("add-image", help="add an object from a PNG, JPEG or SVG front")
    add_image.add_argument("name")
    add_image.add_argument("image", type=Path)
    add_image.add_argument("--size-mm", type=float, nargs=2, required=True, metavar=("W", "H"))
    add_image.add_argument("--depth-mm", type=float, default=2.0, help="protrusion (default 2 mm: a sign)")
    add_image.add_argument("--library", type=Path, required=True, help="library folder (created if missing)")
    add_image.add_argument("--ifc-class", default="IfcSign")
    add_image.add_argument("--predefined-type", default="PICTORAL")
    add_image.set_defaults(run=_library_add_image)
    prior = library_commands.add_parser("from-design", help="add the component types of an as-designed IFC")
    prior.add_argument("design", type=Path)
    prior.add_argument("--map", type=Path, metavar="MAPPING.toml", help="typing rules, as for asis check")
    prior.add_argument("--library", type=Path, required=True, help="library folder to write")
    prior.add_argument("--base", type=Path, help="library to start from (default: the bundled one)")
    prior.set_defaults(run=_library_from_design)
    show = library_commands.add_parser("show", help="list a library's objects (default: the bundled one)")
    show.add_argument("folder", type=Path, nargs="?")
    show.set_defaults(run=_library_show)

    export = commands.add_parser("export", help="export confirmed components as IFC (USD and BCF to come)")
    export.add_argument("project", type=Path, nargs="?", help="project folder (its detections.json)")
    export.add_argument("--detections", type=Path, help="one shot: a detections file instead of a project")
    export.add_argument("--library", type=Path, help="library giving each type its IFC class (default: bundled)")
    export.add_argument("--ifc", type=Path, help="IFC file to write")
    export.add_argument("--schema", choices=("IFC4", "IFC4X3"), default="IFC4")
    export.add_argument("--usd", type=Path, help="USD file to write (.usda, .usdc or .usdz)")
    export.add_argument("--points", type=int, default=0, metavar="N",
                        help="with a project: add N scan points to the USD as a point cloud")
    export.add_argument("--bcf", type=Path, help="BCF file with a topic per exported component")
    export.add_argument("--bcf-version", choices=("2.1", "3.0"), default="3.0")
    export.add_argument("--all", action="store_true", help="proposed detections too, not only confirmed ones")
    export.add_argument("--into", type=Path, metavar="DESIGN.ifc",
                        help="write the components into a copy of this model (its storeys and units) instead")
    export.set_defaults(run=_export)

    align = commands.add_parser("align", help="put the project in the coordinates of its as-designed IFC model")
    align.add_argument("project", type=Path)
    align.add_argument("--design", type=Path, action="append", required=True, metavar="FILE",
                       help="as-designed IFC; repeat for a federated design (walls, slabs, ceilings of all)")
    align.add_argument("--pairs", type=Path, metavar="PAIRS.json",
                       help="three or more [[x, y, z], [X, Y, Z]] point pairs, the project's current frame → "
                            "design, refined by ICP")
    align.add_argument("--transform", type=Path, metavar="MATRIX.json",
                       help="a 4 × 4 matrix from the project's current frame to the design's, used as it is")
    align.set_defaults(run=_align)

    check = commands.add_parser("check", help="Scan-vs-BIM: compare detections with an as-designed IFC model")
    check.add_argument("project", type=Path, nargs="?", help="project folder (its detections.json)")
    check.add_argument("--design", type=Path, action="append", required=True, metavar="FILE",
                       help="as-designed IFC (IFC2X3, IFC4, IFC4X3); repeat for a federated design "
                            "(architecture, electrical, …), each in its own units")
    check.add_argument("--map", type=Path, metavar="MAPPING.toml",
                       help="your typing rules ([[map]] class / type_name / object_type / name → type)")
    check.add_argument("--detections", type=Path, help="one shot: a detections file instead of a project")
    check.add_argument("--out", type=Path, help="report JSON (default for a project: PROJECT/check/report.json)")
    check.add_argument("--report", type=Path, metavar="DIR", help="Markdown/HTML summary with a picture per wall")
    check.add_argument("--library", type=Path, help="library mapping IFC classes to types (default: bundled)")
    check.add_argument("--tolerance-mm", type=float, default=50.0)
    check.add_argument("--bcf", type=Path, help="BCF file with one topic per missing, displaced or extra element "
                       "and per deviation by size")
    check.add_argument("--bcf-version", choices=("2.1", "3.0"), default="3.0")
    check.add_argument("--as-is", type=Path, metavar="OUT.ifc",
                       help="a copy of the design with found elements moved to where they were measured, extra added")
    check.set_defaults(run=_check)

    review = commands.add_parser("review", help="the review journal of a project")
    review_commands = review.add_subparsers(dest="review_command", required=True, metavar="ACTION")
    review_export = review_commands.add_parser("export", help="write the reviewed detections (confirmed/rejected)")
    review_export.add_argument("project", type=Path)
    review_export.add_argument("--out", type=Path, required=True)
    review_export.set_defaults(run=_review_export)

    example = commands.add_parser("example", help="generate an example building project")
    example.add_argument("folder", type=Path)
    example.add_argument("--seed", type=int, default=0)
    example.add_argument("--building", action="store_true",
                         help="a two-storey building of 12-16 rooms and ~30 stations instead of the corridor")
    example.add_argument("--terrace", type=int, metavar="N",
                         help="N such buildings side by side as one project (~19 M points each at 0.3 degrees)")
    example.add_argument("--angular-step-deg", type=float, default=None,
                         help="scanner angular resolution; the corridor's 0.12 gives ~3.7 M points per station, the "
                              "building's 0.3 ~20 M points in all")
    example.add_argument("--stations", type=int, default=None, help="stations along the corridor (default 3)")
    example.add_argument("--georeference", action="store_true",
                         help="place the building at UTM-like coordinates (512000, 5403000, 300)")
    example.set_defaults(run=_example)

    for name, what in NOT_YET.items():
        commands.add_parser(name, help=f"{what} (not available yet)")
    return parser


def _serve_options(command: argparse.ArgumentParser) -> None:
    command.add_argument("--host", default="127.0.0.1",
                         help="address to bind; 0.0.0.0 lets anyone on the network edit (default 127.0.0.1)")
    command.add_argument("--port", type=int, default=8080)
    command.add_argument("--point-budget", type=int, default=DEFAULT_POINT_BUDGET,
                         help="points sent to the browser for the scan preview")
    command.add_argument("--allow-origin", action="append", default=[], metavar="ORIGIN", type=_origin,
                         help="web origins besides the server's own that may connect, e.g. the address of an "
                              "authenticating reverse proxy (https://review.example.org)")
    _cluster_options(command)


def _cluster_options(command: argparse.ArgumentParser) -> None:
    where = command.add_mutually_exclusive_group()
    where.add_argument("--workers", type=_worker_count, metavar="N",
                       help="image and detect on N local worker processes (a local Dask cluster)")
    where.add_argument("--scheduler", type=_scheduler_address, metavar="tcp://HOST:PORT",
                       help="image and detect on a running Dask cluster; its workers must see the project folder "
                            "at the same path (README: Running on a cluster)")


def _worker_count(value: str) -> int:
    if not value.isdigit() or int(value) < 1:
        raise argparse.ArgumentTypeError(f"{value!r} is not a number of workers ≥ 1")
    return int(value)


def _scheduler_address(value: str) -> str:
    if not SCHEDULER_ADDRESS.fullmatch(value):
        raise argparse.ArgumentTypeError(f"{value!r} is not a scheduler address like tcp://HOST:8786")
    return value


def _cluster(args: argparse.Namespace) -> Cluster | None:
    if args.workers is None and args.scheduler is None:
        return None
    return Cluster(workers=args.workers, scheduler=args.scheduler)


def _wall_ids(value: str) -> list[str]:
    """`W1,W3` as ["W1", "W3"]: a list in one argument, so a positional after the option stays positional."""
    return [wall.strip() for wall in value.split(",") if wall.strip()]


def _origin(value: str) -> str:
    """A web origin as a browser sends it: scheme, host and optional port, nothing else."""
    if not re.fullmatch(r"https?://[A-Za-z0-9.\-\[\]:]+", value):
        raise argparse.ArgumentTypeError(f"{value!r} is not an origin like https://review.example.org[:PORT]")
    return value


def _terminal_progress() -> Progress:
    """A progress line on stderr, redrawn at most ten times a second."""
    last = [0.0]

    def show(stage: str, fraction: float) -> None:
        now = time.monotonic()
        if now - last[0] < 0.1 and fraction < 1.0:
            return
        last[0] = now
        if err.is_terminal:
            err.print(f"\r{stage}: {fraction:6.1%}", end="", markup=False)
        elif fraction >= 1.0:
            err.print(f"{stage}: done", markup=False)

    return Progress(show)


def _end_progress() -> None:
    if err.is_terminal:
        err.print("\r\033[K", end="")


def _init(args: argparse.Namespace) -> int:
    project, skipped = create_project(args.project, args.scan, library=args.library, skip_bad=args.skip_bad,
                                      progress=_terminal_progress())
    _end_progress()
    _report_skipped(skipped)
    try:
        cached_preview(project, project.load_scans(), DEFAULT_POINT_BUDGET)  # the first `asis serve` starts warm
    except atomic.WriteError as error:  # only a cache: the project itself is complete
        _complain(f"warning: the review preview was not cached ({error}); `asis serve` will compute it")
    out.print(f"created {args.project} with {len(project.record.scans)} scans", markup=False)
    _print_project(project)
    return 2 if skipped else 0


def _info(args: argparse.Namespace) -> int:
    files = [p for p in args.paths if not is_project(p)]
    for path in args.paths:
        if is_project(path):
            _print_project(open_project(path))
    if not files:
        return 0
    scan_set = read_scans(files, skip_bad=args.skip_bad, progress=_terminal_progress())
    _end_progress()
    _print_scans(scan_set)
    _report_skipped(scan_set.skipped)
    return 2 if scan_set.skipped else 0


def _print_project(project: Project) -> None:
    record = project.record
    out.print(f"project {record.name}  (schema {record.schema_version})", markup=False)
    out.print(f"  offset (world = local + offset): {_fmt(record.offset)} m", markup=False)
    out.print(f"  library: {record.library or 'none'}", markup=False)
    for scan in record.scans:
        origin = "unknown" if scan.origin is None else _fmt(scan.origin)
        colour = "colour" if scan.has_colour else "no colour"
        out.print(f"  {scan.name}: {scan.points:,} points, {colour}, origin {origin}", markup=False)
        for warning in scan.warnings:
            out.print(f"    warning: {warning}", markup=False)


def _print_scans(scan_set: ScanSet) -> None:
    out.print(f"offset (world = local + offset): {_fmt(scan_set.offset)} m", markup=False)
    for scan in scan_set.scans:
        low = scan.xyz.min(axis=0).astype(np.float64) + scan_set.offset
        high = scan.xyz.max(axis=0).astype(np.float64) + scan_set.offset
        origin = "unknown" if scan.origin is None else _fmt(scan.origin + scan_set.offset)
        out.print(f"{scan.name}: {scan.n_points:,} points, {'colour' if scan.has_colour else 'no colour'}",
                  markup=False)
        out.print(f"  bounds: {_fmt(low)} .. {_fmt(high)} m", markup=False)
        out.print(f"  scanner origin: {origin}", markup=False)
        for warning in scan.warnings:
            out.print(f"  warning: {warning}", markup=False)


def _report_skipped(skipped: Sequence[ScanError]) -> None:
    for error in skipped:
        _complain(f"{error} (skipped)")


def _fmt(values: Sequence[float] | np.ndarray) -> str:
    return "(" + ", ".join(f"{float(v) + 0.0:.3f}" for v in values) + ")"  # + 0.0: no "-0.000"


def _walls(args: argparse.Namespace) -> int:
    from pipeline.preview import wall_sheet
    from pipeline.report import encode_png
    from pipeline.survey import project_walls
    from pipeline.wallcache import cached_wall_set

    project = open_project(args.project)
    started = time.monotonic()
    cached = None if args.force else cached_wall_set(project)
    if cached is not None:  # no cluster to start (or reach) for walls already computed
        wall_set, reused = cached, True
    else:
        with connected(_cluster(args)) as connection:
            wall_set, reused = project_walls(project, _terminal_progress(), force=True, cluster=connection)
    _end_progress()
    source = "from the cache" if reused else f"in {time.monotonic() - started:.1f} s"
    floor = "none" if wall_set.floor_z is None else f"{wall_set.floor_z + project.offset[2]:.3f} m"
    ceiling = "none" if wall_set.ceiling_z is None else f"{wall_set.ceiling_z + project.offset[2]:.3f} m"
    out.print(f"{len(wall_set.images)} walls {source}; floor {floor}, ceiling {ceiling}", markup=False)
    previews = contextlib.nullcontext(None) if args.preview is None else atomic.atomic_folder(args.preview)
    with previews as work:
        for image in wall_set.images:  # each wall's images read once, for its line and its sheet
            record = image.record
            openings = ", ".join(f"{o.kind} u {o.u0:.2f}–{o.u1:.2f} v {o.v0:.2f}–{o.v1:.2f}" for o in record.openings)
            out.print(f"  {record.id}: {record.width:.3f} × {record.height:.3f} m, normal {_fmt(record.normal)}, "
                      f"{record.inliers:,} points, fit rms {record.rms_mm:.1f} mm, seen {image.valid.mean():.0%}"
                      + (f"; {openings}" if openings else ""), markup=False)
            if record.id in wall_set.colour_spread:
                raw, normalised = wall_set.colour_spread[record.id]
                out.print(f"      plain wall colour std: {raw:.1f} as scanned → {normalised:.1f} normalised "
                          f"({1 - normalised / max(raw, 1e-9):.0%} less)", markup=False)
            if work is not None:
                sheet = wall_sheet(image, project.record.ortho.pixel_size_m)
                atomic.write_bytes(work / f"{record.id}.png", encode_png(sheet))
    for warning in wall_set.warnings:
        _complain(f"warning: {warning}")
    if args.preview is not None:
        out.print(f"preview sheets in {args.preview}", markup=False)
    return 0


def _detect(args: argparse.Namespace) -> int:
    from pipeline.box_read import scans_boxes
    from pipeline.classify.learned import Classifier, project_classifier
    from pipeline.finishes.cache import save_finish_map
    from pipeline.finishes.floors import FloorRun, detect_floors
    from pipeline.finishes.summary import finish_shares
    from pipeline.freestanding import on_wall_set
    from pipeline.library import load_library
    from pipeline.models import DetectParams, FinishParams, OrthoParams, UnknownParams, WallParams
    from pipeline.run import detect
    from pipeline.stages import project_stages
    from pipeline.survey import project_walls
    from pipeline.wallcache import cache_folder, save_wall_set
    from pipeline.wallimages import build_wall_images

    started = time.monotonic()
    progress = _terminal_progress()
    cluster = _cluster(args)
    project_mode = len(args.paths) == 1 and is_project(args.paths[0])
    classifier: Classifier | None = None  # scan files: the library's (`detect` reads or trains it)
    if not project_mode and args.out is None:
        raise AsisError("--out FILE.json is needed when detecting on scan files")
    if not project_mode and args.scheduler is not None:
        raise AsisError("--scheduler needs a PROJECT: the cluster's workers read its wall cache "
                        "(`asis init` makes one from scan files)")
    with tempfile.TemporaryDirectory(prefix="asis-walls-") as scratch, connected(cluster) as connection:
        if project_mode:
            project = open_project(args.paths[0])
            library = load_library(args.library or project.library_folder)
            wall_set, _ = project_walls(project, progress, cluster=connection)
            out_path = args.out or project.folder / "detections.json"
            cache = cache_folder(project)
            classifier, learned_warnings = project_classifier(project.folder, library, wall_set.pixel_size_m)
            wall_set.warnings.extend(learned_warnings)
        else:
            library = load_library(args.library)
            scan_set = read_scans(args.paths, skip_bad=args.skip_bad, progress=progress)
            _report_skipped(scan_set.skipped)
            wall_set = build_wall_images(scan_set.scans, scan_set.offset, progress=progress)
            out_path = args.out
            cache = Path(scratch)
            if cluster is not None:  # the local workers read the orthoimages from files, as from a project
                save_wall_set(cache, wall_set, WallParams(), OrthoParams())
        walls_seconds = time.monotonic() - started
        _end_progress()
        for warning in wall_set.warnings:
            _complain(f"warning: {warning}")
        params = DetectParams()
        finish_params = None if args.no_finishes else FinishParams()
        unknowns = None if args.no_unknowns else UnknownParams()
        if project_mode:  # on a cluster, the stages side by side
            run, found_floors = project_stages(project, wall_set, library, params=params, walls=args.walls,
                                               cache=cache, classifier=classifier, finishes=finish_params,
                                               unknowns=unknowns, floors=not args.no_floors, cluster=connection,
                                               progress=progress)
            floors = found_floors or FloorRun()
        else:  # the scans are in this process's memory, with no tile store: types decided on the orthoimages
            run = detect(wall_set, library, params=params, walls=args.walls, progress=progress, cluster=connection,
                         cache=cache, classifier=classifier, finishes=finish_params, unknowns=unknowns)
            if library.free_standing and args.walls is None:
                standing = on_wall_set(wall_set, scans_boxes(scan_set.scans), library, offset=scan_set.offset,
                                       progress=progress)
                run.detections.extend(standing.detections)
                run.stage_seconds["free-standing"] = standing.seconds
            floors = FloorRun()
            if finish_params is not None and not args.no_floors and args.walls is None:
                floors = detect_floors(scans_boxes(scan_set.scans), wall_set, world_offset=scan_set.offset,
                                       params=finish_params, gains=wall_set.gains,
                                       progress=progress)  # the gains the walls were imaged with, as in a project
                run.stage_seconds["floors"] = floors.seconds
                run.warnings.extend(floors.warnings)
    _end_progress()
    for warning in run.warnings:
        _complain(f"warning: {warning}")
    document = run.document(params, library).model_copy(update={"floors": floors.records})
    atomic.write_text(out_path, document.model_dump_json(indent=1) + "\n")
    if project_mode and finish_params is not None:
        for finish_map in run.finishes.values():
            save_finish_map(cache, finish_map, finish_params.model_dump())
    for wall in run.walls:
        found = [d for d in run.detections if d.wall == wall.id]
        kinds = ", ".join(f"{n}× {k}" for k, n in sorted(Counter(d.type for d in found).items()))
        finished = run.finishes.get(wall.id)
        shares = "" if finished is None else f"; finishes {finish_shares(finished)}"
        out.print(f"  {wall.id}: {len(found)} detections" + (f" ({kinds})" if kinds else "") + shares,
                  markup=False)
    for record, floor_map in zip(floors.records, floors.maps):
        shares = finish_shares(floor_map)
        out.print(f"  floor of {record.storey}: {len(record.regions)} regions; {shares}", markup=False)
    on_floor = Counter(d.type for d in run.detections if d.wall is None)
    if on_floor:
        out.print("  free-standing: " + ", ".join(f"{n}× {k}" for k, n in sorted(on_floor.items())), markup=False)
    for wall_id, reason in run.skipped.items():
        _complain(f"skipped wall {wall_id}: {reason}")
    stages = ", ".join(f"{stage} {seconds:.2f} s" for stage, seconds in run.stage_seconds.items())
    on = "" if cluster is None else f" on a {cluster.name}"
    out.print(f"{len(run.detections)} detections on {len(run.walls)} walls written to {out_path} "
              f"(walls and orthoimages {walls_seconds:.1f} s; {stages}{on}; total {time.monotonic() - started:.1f} s)",
              markup=False)
    return 0


def _learn(args: argparse.Namespace) -> int:
    from app.project_session import ProjectSession
    from app.store import JOURNAL_FILE

    project = open_project(args.project)
    if not (project.folder / JOURNAL_FILE).is_file():
        raise AsisError(f"{project.folder}: no review journal ({JOURNAL_FILE}) to learn from: review detections "
                        "first (`asis serve`)")
    if not (project.folder / "detections.json").is_file():
        raise AsisError(f"{project.folder}: no detections to learn from: run `asis detect {project.folder}` first")
    session = ProjectSession(project)
    try:
        message = session.learn_from_reviews(_terminal_progress())
    finally:
        session.close()
    _end_progress()
    out.print(message, markup=False)
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    import json

    from pipeline.evaluate import TruthFile, evaluate, read_json_model
    from pipeline.evaluate_unknowns import evaluate_unknowns
    from pipeline.library import load_library
    from pipeline.models import UNKNOWN, DetectionsFile
    from pipeline.report import report_backgrounds, write_report

    detections = read_json_model(args.detections, DetectionsFile, "detections file")
    truth = read_json_model(args.truth, TruthFile, "truth file")
    known = None if args.library is None else set(load_library(args.library).names)
    evaluation = evaluate(detections, truth, known)
    for warning in evaluation.warnings:
        _complain(f"warning: {warning}")
    summary = evaluation.summary()
    walls_truth = args.walls_truth or args.truth.resolve().parent / "walls_truth.json"
    if args.walls_truth is not None and not walls_truth.is_file():
        raise AsisError(f"{walls_truth}: no such file")
    floors = None
    if walls_truth.is_file():
        from pipeline.evaluate_finishes import has_floor_truth
        from pipeline.finishes.summary import FLOORS_NOT_DETECTED, evaluate_file_finishes, evaluate_file_floors
        from pipeline.models import BuildingTruth

        building = read_json_model(walls_truth, BuildingTruth, "walls truth")
        project_folder = args.project or args.detections.resolve().parent
        finishes = evaluate_file_finishes(detections, building, project_folder) if detections.finishes else None
        if finishes is not None:
            summary["finishes"] = finishes
        if has_floor_truth(building) and not detections.floors:
            summary["floors"] = {"evaluated": False, "reason": FLOORS_NOT_DETECTED}
            _complain(f"warning: floor finishes not evaluated: {FLOORS_NOT_DETECTED}")
        elif has_floor_truth(building):
            floors = evaluate_file_floors(detections, building, project_folder)
            summary["floors"] = floors.summary()
    kinds = {o.type for o in truth.objects} | {d.type for d in detections.detections}
    if UNKNOWN in kinds:
        summary["unknowns"] = evaluate_unknowns(detections, truth).summary()
    if any(obj.box is not None for obj in truth.objects) or any(d.box is not None for d in detections.detections):
        from pipeline.evaluate_freestanding import evaluate_free_standing

        summary["free_standing"] = evaluate_free_standing(detections, truth).summary()
    print(json.dumps(summary, indent=1))
    if args.report is not None:
        backgrounds, pixel_size = report_backgrounds(args.project or args.detections.resolve().parent)
        write_report(args.report, evaluation, detections, backgrounds, pixel_size, finishes=summary.get("finishes"),
                     floors=floors if floors is not None else summary.get("floors"))
        _complain(f"report in {args.report}")
    return 0


def _export(args: argparse.Namespace) -> int:
    from pipeline.bim.ifc import build_ifc, write_ifc
    from pipeline.bim.usd import point_sample, write_usd
    from pipeline.evaluate import read_json_model
    from pipeline.library import load_library
    from pipeline.models import DetectionsFile
    from pipeline.report import report_backgrounds

    if args.ifc is None and args.usd is None and args.bcf is None:
        raise AsisError("nothing to export: give --ifc OUT.ifc, --usd OUT.usda and/or --bcf OUT.bcf")
    if args.points < 0 or (args.points and (args.usd is None or args.project is None)):
        raise AsisError("--points N takes N ≥ 0 and goes with a PROJECT and --usd OUT")
    if (args.project is None) == (args.detections is None):
        raise AsisError("give either a PROJECT or --detections FILE.json")
    library_folder = args.library
    project = None
    if args.project is not None:
        project = open_project(args.project)
        source = project.folder / "detections.json"
        library_folder = library_folder or project.library_folder
        name = project.record.name
    else:
        source, name = args.detections, args.detections.stem
    document = read_json_model(source, DetectionsFile, "detections file")
    current = document.detections
    journal = None if project is None else project.folder / "review.sqlite"
    if journal is not None and journal.exists() and not journal.is_file():
        raise AsisError(f"{journal}: not a review journal (not a file); the reviewed states cannot be read")
    if journal is not None and journal.is_file():
        from app.review import Review, reviewed_finishes, reviewed_floors
        from app.store import ReviewStore

        store = ReviewStore(journal, read_only=True)
        current = Review(store, current, document.walls).elements()
        document = document.model_copy(update={"finishes": reviewed_finishes(document.finishes, store),
                                               "floors": reviewed_floors(document.floors, store)})
    statuses = ("confirmed", "proposed") if args.all else ("confirmed",)
    chosen = [d for d in current if d.status in statuses]
    library = load_library(library_folder)
    walls = document.walls
    if args.ifc is not None and args.into is not None:
        from pipeline.bim.ifc import add_into

        added = add_into(args.into, args.ifc, walls, chosen, library, project_name=name)
        out.print(f"wrote {args.ifc}: {args.into.name} with {added} as-is components added", markup=False)
    elif args.ifc is not None:
        write_ifc(args.ifc, build_ifc(walls, chosen, library, schema=args.schema, project_name=name,
                                      finishes=document.finishes, floors=document.floors))
        out.print(f"wrote {args.ifc}: {len(walls)} walls, {len(chosen)} components{_finish_count(document)} "
                  f"({args.schema})", markup=False)
    if args.usd is not None:
        textures = {} if project is None else report_backgrounds(project.folder)[0]
        points = None
        if project is not None and args.points > 0:
            points = point_sample(project.load_scans(), project.offset, args.points)
        write_usd(args.usd, walls, chosen, library, textures=textures, points=points, project_name=name,
                  finishes=document.finishes, floors=document.floors)
        out.print(f"wrote {args.usd}: {len(walls)} walls ({len(textures)} textured), {len(chosen)} components"
                  f"{_finish_count(document)}", markup=False)
    if args.bcf is not None:
        from pipeline.bim.bcf import detection_issues, write_bcf

        topics = write_bcf(args.bcf, detection_issues(chosen, name), walls, version=args.bcf_version,
                           project_name=name)
        out.print(f"wrote {args.bcf}: {topics} BCF {args.bcf_version} topics", markup=False)
    if not chosen:
        _complain("warning: no confirmed detections (review them, or export proposed ones with --all)")
    return 0


def _finish_count(document) -> str:
    """", 212 finish regions" when the detections file carries finishes (they are exported with the walls)."""
    regions = sum(len(f.regions) for f in document.finishes)
    floor_regions = sum(len(f.regions) for f in document.floors)
    return (f", {regions} finish regions" if regions else "") + (
        f", {floor_regions} floor finish regions" if floor_regions else "")


def _check(args: argparse.Namespace) -> int:
    import json

    from pipeline.bim.check import check, detection_colours
    from pipeline.bim.federation import read_federation
    from pipeline.bim.typing import read_mapping
    from pipeline.evaluate import read_json_model
    from pipeline.library import load_library
    from pipeline.models import DetectionsFile
    from pipeline.report import report_backgrounds

    if args.as_is is not None and len(args.design) > 1:
        raise AsisError("--as-is copies one design file: give the one that holds the components")
    if args.tolerance_mm <= 0:
        raise AsisError(f"--tolerance-mm must be positive, got {args.tolerance_mm:g}")
    if (args.project is None) == (args.detections is None):
        raise AsisError("give either a PROJECT or --detections FILE.json")
    if args.project is not None:
        project = open_project(args.project)
        args.detections = project.folder / "detections.json"
        args.out = args.out or project.folder / "check" / "report.json"
        args.library = args.library or project.library_folder
    if args.out is None:
        raise AsisError("--out REPORT.json is needed with --detections")
    name = args.detections.stem
    detections = read_json_model(args.detections, DetectionsFile, "detections file")
    library = load_library(args.library)
    mapping = None if args.map is None else read_mapping(args.map, library)
    design = read_federation(args.design, library, mapping=mapping)
    backgrounds: dict[str, np.ndarray] = {}
    pixel_size, colours = 0.005, None
    if args.project is not None or args.report is not None:
        backgrounds, pixel_size = report_backgrounds(args.project or args.detections.resolve().parent)
    if args.project is not None:
        colours = detection_colours(detections, backgrounds, pixel_size)
    result = check(design, detections, args.tolerance_mm, colours)
    atomic.write_text(args.out, json.dumps(result.report(), indent=1) + "\n")
    if args.as_is is not None:
        from pipeline.bim.check import as_is_moves
        from pipeline.bim.ifc import as_is_copy

        moves, extra = as_is_moves(result, design, detections)
        as_is_copy(args.design[0], args.as_is, moves, detections.walls, extra, library,
                   project_name=name)
        out.print(f"as-is copy of the design in {args.as_is} ({len(moves)} moved, {len(extra)} added)",
                  markup=False)
    if args.bcf is not None:
        from pipeline.bim.bcf import check_issues, element_centres, write_bcf

        issues = check_issues(result, element_centres(design, detections), name)
        topics = write_bcf(args.bcf, issues, detections.walls,
                           version=args.bcf_version, project_name=name)
        out.print(f"{topics} BCF {args.bcf_version} topics in {args.bcf}", markup=False)
    out.print(f"{' + '.join(design.files)} ({design.schema}): {len(design.components)} designed components — "
              f"{len(result.found)} found, {len(result.displaced)} displaced, {len(result.missing)} missing, "
              f"{len(result.not_seen)} not seen; {len(result.extra)} extra detections; "
              f"{len(result.not_checked)} design elements of no library type not checked; report in {args.out}",
              markup=False)
    objects = {key: len(result.objects[key]) for key in ("matched", "size_mismatched", "missing_from_design",
                                                        "not_found_in_scan")}
    if any(objects.values()):
        out.print(f"objects by size: {objects['matched']} matched, {objects['size_mismatched']} of another size, "
                  f"{objects['missing_from_design']} missing from the design; {objects['not_found_in_scan']} "
                  f"designed furnishing{'s' if objects['not_found_in_scan'] != 1 else ''} not found in the scan",
                  markup=False)
    for reason in result.skipped:
        _complain(f"skipped {reason}")
    for warning in result.warnings:
        _complain(f"warning: {warning}")
    if args.report is not None:
        from pipeline.bim.check_report import write_check_report

        write_check_report(args.report, result, design, detections, backgrounds, pixel_size)
        out.print(f"summary in {args.report / 'check.md'}", markup=False)
    return 0


def _align(args: argparse.Namespace) -> int:
    from app.store import ReviewStore
    from pipeline.bim.project_frame import align_project

    project = open_project(args.project)
    journal = project.folder / "review.sqlite"
    if journal.is_file() and ReviewStore(journal, read_only=True).decisions():
        raise AsisError(f"{project.folder.name}: has review decisions made in the scans' frame; align a project "
                        "before reviewing it (its decisions would no longer meet their detections)")
    done = align_project(project, args.design, pairs=args.pairs, transform=args.transform,
                         progress=_terminal_progress())
    _end_progress()
    alignment = done.alignment
    matched = [w for w in alignment.walls if w.residual_mm is not None]
    rms = "no wall matched" if alignment.rms_mm is None else f"RMS {alignment.rms_mm:.1f} mm"
    out.print(f"aligned to {' + '.join(d.name for d in args.design)} ({done.method}): turned "
              f"{alignment.yaw_deg:+.3f}°, moved {_fmt(alignment.translation)} m; {rms} over {len(matched)} of "
              f"{len(alignment.walls)} walls, {alignment.overlap:.0%} of the scanned wall area on designed walls",
              markup=False)
    worst = sorted(matched, key=lambda w: -(w.residual_mm or 0.0))[:5]
    if worst:
        out.print("  largest residuals: " + ", ".join(f"{w.id} {w.residual_mm:.1f} mm" for w in worst),
                  markup=False)
    out.print(f"plan picture {done.plan}, per-wall residuals {done.report}; the next command reads the scans in "
              "the design's coordinates", markup=False)
    for aside in done.set_aside:
        _complain(f"{aside.name}: kept from the scans' frame" + (
            "; run asis detect again" if aside.name.startswith("detections") else
            "; truth.json was carried into the design's frame" if aside.name.startswith("truth.") else ""))
    return 0


def _review_export(args: argparse.Namespace) -> int:
    from app.review import Review, reviewed_finishes, reviewed_floors
    from app.store import ReviewStore
    from pipeline.evaluate import read_json_model
    from pipeline.models import DetectionsFile

    project = open_project(args.project)
    document = read_json_model(project.folder / "detections.json", DetectionsFile, "detections file")
    store = ReviewStore(project.folder / "review.sqlite", read_only=True)
    review = Review(store, document.detections, document.walls)
    reviewed = [d for d in review.elements() if d.status in ("confirmed", "rejected")]
    result = document.model_copy(update={"detections": reviewed,
                                         "finishes": reviewed_finishes(document.finishes, store),
                                         "floors": reviewed_floors(document.floors, store)})
    atomic.write_text(args.out, result.model_dump_json(indent=1) + "\n")
    confirmed = sum(d.status == "confirmed" for d in reviewed)
    out.print(f"wrote {args.out}: {confirmed} confirmed, {len(reviewed) - confirmed} rejected", markup=False)
    return 0


def _library_add_image(args: argparse.Namespace) -> int:
    from pipeline.library import add_image

    entry = add_image(args.library, args.name, args.image, tuple(args.size_mm), depth_mm=args.depth_mm,
                      ifc_class=args.ifc_class, predefined_type=args.predefined_type)
    out.print(f"added {entry.name} ({entry.size_mm[0]:g} × {entry.size_mm[1]:g} mm, {entry.ifc_class}) to "
              f"{args.library}", markup=False)
    return 0


def _library_from_design(args: argparse.Namespace) -> int:
    from pipeline.bim.design import read_design
    from pipeline.bim.prior import library_from_design
    from pipeline.bim.typing import read_mapping
    from pipeline.library import load_library

    base = load_library(args.base)
    mapping = None if args.map is None else read_mapping(args.map, base)
    added = library_from_design(read_design(args.design, base, mapping=mapping), base, args.library)
    out.print(f"{args.library}: {len(base.entries)} objects from {base.folder}, {len(added)} from "
              f"{args.design.name}" + "".join(f"\n  {e.name}: {e.size_mm[0]:g} × {e.size_mm[1]:g} × "
                                              f"{e.size_mm[2]:g} mm" for e in added), markup=False)
    return 0


def _library_show(args: argparse.Namespace) -> int:
    from pipeline.library import load_library

    library = load_library(args.folder)
    out.print(f"{library.folder}: {len(library.entries)} objects", markup=False)
    for entry in library.entries:
        spaces = " + ".join(k for k, v in (("colour", entry.colour), ("depth", entry.depth)) if v) or "none"
        out.print(f"  {entry.name}: {entry.size_mm[0]:g} × {entry.size_mm[1]:g} × {entry.size_mm[2]:g} mm, "
                  f"{entry.ifc_class}.{entry.predefined_type}, templates: {spaces}", markup=False)
    return 0


def _serve(args: argparse.Namespace) -> int:
    return _run_server(open_project(args.project), args)


def _run_server(project: Project, args: argparse.Namespace) -> int:
    from app.server import App  # viser is heavy: only the serving commands pay for importing it

    if args.host not in ("127.0.0.1", "localhost", "::1"):
        _complain(f"warning: serving on {args.host}: anyone who can reach this address can view and edit "
                  "the project; put it behind an authenticating reverse proxy (see README)")
    app = App(project, host=args.host, port=args.port, point_budget=args.point_budget,
              allowed_origins=args.allow_origin, cluster=_cluster(args))
    # A service manager stops the server with SIGTERM: exit normally, so the journal is closed and the
    # reader processes and their temporary folders go too (Python runs no clean-up on a bare SIGTERM).
    signal.signal(signal.SIGTERM, _stop)
    out.print(f"asis: serving {project.record.name} on {app.url}", markup=False)
    try:
        while True:
            time.sleep(3600)
    finally:
        app.stop()


def _stop(_signal: int, _frame: object) -> NoReturn:
    raise SystemExit(0)


def _demo(args: argparse.Namespace) -> int:
    if not is_project(args.folder):
        _build_example(args.folder, seed=args.seed)
    return _run_server(open_project(args.folder), args)


def _example(args: argparse.Namespace) -> int:
    if args.folder.exists() and (not args.folder.is_dir() or any(args.folder.iterdir())):
        raise AsisError(f"{args.folder}: not empty; the example is written into a new folder")
    if args.angular_step_deg is not None and not 0.05 <= args.angular_step_deg <= 10:
        raise AsisError(f"--angular-step-deg {args.angular_step_deg:g}: must be between 0.05 and 10 degrees")
    if (args.building or args.terrace is not None) and args.stations is not None:
        raise AsisError("--stations: the building places its own stations (1-3 per room); leave it out")
    if args.terrace is not None:
        if args.terrace < 1:
            raise AsisError(f"--terrace {args.terrace}: a terrace needs at least one house")
        if args.georeference:
            raise AsisError("--georeference: not available for a terrace; leave it out")
        _build_terrace(args.folder, houses=args.terrace, seed=args.seed, angular_step_deg=args.angular_step_deg)
        return 0
    if args.building:
        _build_building(args.folder, seed=args.seed, angular_step_deg=args.angular_step_deg,
                        georeference=args.georeference)
        return 0
    _build_example(args.folder, seed=args.seed, angular_step_deg=args.angular_step_deg or 0.12,
                   stations=3 if args.stations is None else args.stations, georeference=args.georeference)
    return 0


def _build_building(folder: Path, *, seed: int, angular_step_deg: float | None, georeference: bool) -> Project:
    from examples.building import generate_building
    from examples.building.write import BUILDING_STEP_DEG

    started = time.monotonic()
    out.print(f"asis: building the two-storey example building in {folder} ...", markup=False)
    project = generate_building(folder, preview_budget=DEFAULT_POINT_BUDGET, progress=_terminal_progress(),
                                seed=seed, angular_step_deg=angular_step_deg or BUILDING_STEP_DEG,
                                georeference=georeference)
    _end_progress()
    _report_built(project, started)
    return project


def _build_terrace(folder: Path, *, houses: int, seed: int, angular_step_deg: float | None) -> Project:
    from examples.building import generate_terrace
    from examples.building.write import BUILDING_STEP_DEG

    started = time.monotonic()
    out.print(f"asis: building a terrace of {houses} example buildings in {folder} ...", markup=False)
    project = generate_terrace(folder, houses=houses, seed=seed, angular_step_deg=angular_step_deg or BUILDING_STEP_DEG,
                               progress=_terminal_progress())  # no preview now: it would hold every house's points
    _end_progress()
    _report_built(project, started)
    return project


def _build_example(folder: Path, *, seed: int, angular_step_deg: float = 0.12, stations: int = 3,
                   georeference: bool = False) -> Project:
    from examples.building import generate_example

    started = time.monotonic()
    out.print(f"asis: building the example corridor in {folder} ...", markup=False)
    project = generate_example(folder, preview_budget=DEFAULT_POINT_BUDGET,  # the first `asis serve` starts warm
                               progress=_terminal_progress(), seed=seed, angular_step_deg=angular_step_deg,
                               stations=stations, georeference=georeference)
    _end_progress()
    _report_built(project, started)
    return project


def _report_built(project: Project, started: float) -> None:
    points = sum(s.points for s in project.record.scans)
    out.print(f"asis: {len(project.record.scans)} stations, {points:,} points in {time.monotonic() - started:.1f} s",
              markup=False)


if __name__ == "__main__":
    sys.exit(main())
