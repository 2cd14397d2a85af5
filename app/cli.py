"""The `asis` command line. The only place (with the server) that turns `AsisError` into text and exit codes.

Exit codes: 0 success, 2 a user error (bad file, bad option) with one line on stderr, 130 cancelled (Ctrl-C).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import cv2
import numpy as np
from rich.console import Console

from pipeline import atomic
from pipeline.errors import AsisError
from pipeline.io import SUPPORTED_SUFFIXES, ScanSet, read_scans
from pipeline.progress import Progress
from pipeline.project import Project, create_project, is_project, open_project

DEFAULT_DEMO_FOLDER = Path("examples/demo-project")
NOT_YET = {
    "detect": "the detection pipeline",
    "evaluate": "evaluation against a truth file",
    "export": "IFC / USD / BCF export",
    "check": "Scan-vs-BIM checking",
}

err = Console(stderr=True, highlight=False, soft_wrap=True)
out = Console(highlight=False, soft_wrap=True)


def main(argv: Sequence[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except AsisError as error:
        err.print(f"asis: {error}", markup=False, soft_wrap=True)
        return 2
    except KeyboardInterrupt:
        err.print("asis: cancelled", markup=False)
        return 130


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="asis", description="As-is BIM checking: small wall components from registered colour laser scans."
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    init = commands.add_parser("init", help="create a project folder from scan files")
    init.add_argument("project", type=Path)
    init.add_argument("--scan", type=Path, nargs="+", required=True, metavar="FILE",
                      help=f"scan files ({', '.join(SUPPORTED_SUFFIXES)})")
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
    walls.set_defaults(run=_walls)

    example = commands.add_parser("example", help="generate an example building project")
    example.add_argument("folder", type=Path)
    example.add_argument("--seed", type=int, default=0)
    example.add_argument("--angular-step-deg", type=float, default=0.12,
                         help="scanner angular resolution; 0.12 gives ~3.7 M points per station")
    example.add_argument("--stations", type=int, default=3)
    example.add_argument("--georeference", action="store_true",
                         help="place the building at UTM-like coordinates (512000, 5403000, 300)")
    example.set_defaults(run=_example)

    for name, what in NOT_YET.items():
        later = commands.add_parser(name, help=f"{what} (not available yet)")
        later.add_argument("rest", nargs=argparse.REMAINDER)
        later.set_defaults(run=_not_yet(name, what))
    return parser


def _serve_options(command: argparse.ArgumentParser) -> None:
    command.add_argument("--host", default="127.0.0.1",
                         help="address to bind; 0.0.0.0 lets anyone on the network edit (default 127.0.0.1)")
    command.add_argument("--port", type=int, default=8080)
    command.add_argument("--point-budget", type=int, default=2_000_000,
                         help="points sent to the browser for the scan preview")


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
    project, scan_set = create_project(args.project, args.scan, library=args.library, skip_bad=args.skip_bad,
                                       progress=_terminal_progress())
    _end_progress()
    _report_skipped(scan_set)
    out.print(f"created {args.project} with {len(project.record.scans)} scans", markup=False)
    _print_project(project)
    return 2 if scan_set.skipped else 0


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
    _report_skipped(scan_set)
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


def _report_skipped(scan_set: ScanSet) -> None:
    for error in scan_set.skipped:
        err.print(f"asis: {error} (skipped)", markup=False, soft_wrap=True)


def _fmt(values: Sequence[float] | np.ndarray) -> str:
    return "(" + ", ".join(f"{float(v) + 0.0:.3f}" for v in values) + ")"  # + 0.0: no "-0.000"


def _walls(args: argparse.Namespace) -> int:
    from pipeline.preview import wall_sheet
    from pipeline.wallcache import project_walls

    project = open_project(args.project)
    started = time.monotonic()
    wall_set, reused = project_walls(project, _terminal_progress(), force=args.force)
    _end_progress()
    source = "from the cache" if reused else f"in {time.monotonic() - started:.1f} s"
    floor = "none" if wall_set.floor_z is None else f"{wall_set.floor_z + project.offset[2]:.3f} m"
    ceiling = "none" if wall_set.ceiling_z is None else f"{wall_set.ceiling_z + project.offset[2]:.3f} m"
    out.print(f"{len(wall_set.images)} walls {source}; floor {floor}, ceiling {ceiling}", markup=False)
    for image in wall_set.images:
        record = image.record
        openings = ", ".join(f"{o.kind} u {o.u0:.2f}–{o.u1:.2f} v {o.v0:.2f}–{o.v1:.2f}" for o in record.openings)
        out.print(f"  {record.id}: {record.width:.3f} × {record.height:.3f} m, normal {_fmt(record.normal)}, "
                  f"{record.inliers:,} points, fit rms {record.rms_mm:.1f} mm, seen {image.valid.mean():.0%}"
                  + (f"; {openings}" if openings else ""), markup=False)
        if record.id in wall_set.colour_spread:
            raw, normalised = wall_set.colour_spread[record.id]
            out.print(f"      plain wall colour std: {raw:.1f} as scanned → {normalised:.1f} normalised "
                      f"({1 - normalised / max(raw, 1e-9):.0%} less)", markup=False)
    for warning in wall_set.warnings:
        err.print(f"asis: warning: {warning}", markup=False)
    if args.preview is not None:
        args.preview.mkdir(parents=True, exist_ok=True)
        for image in wall_set.images:
            sheet = wall_sheet(image, project.record.ortho.pixel_size_m)
            ok, png = cv2.imencode(".png", sheet)
            atomic.write_bytes(args.preview / f"{image.record.id}.png", png.tobytes())
        out.print(f"preview sheets in {args.preview}", markup=False)
    return 0


def _serve(args: argparse.Namespace) -> int:
    return _run_server(open_project(args.project), args)


def _run_server(project: Project, args: argparse.Namespace) -> int:
    from app.server import App  # viser is heavy: only the serving commands pay for importing it

    if args.host not in ("127.0.0.1", "localhost", "::1"):
        err.print(f"asis: warning: serving on {args.host}: anyone who can reach this address can view and edit "
                  "the project; put it behind an authenticating reverse proxy (see README)", markup=False)
    app = App(project, host=args.host, port=args.port, point_budget=args.point_budget)
    out.print(f"asis: serving {project.record.name} on {app.url}", markup=False)
    try:
        while True:
            time.sleep(3600)
    finally:
        app.stop()


def _demo(args: argparse.Namespace) -> int:
    if not is_project(args.folder):
        _build_example(args.folder, seed=args.seed)
    return _run_server(open_project(args.folder), args)


def _example(args: argparse.Namespace) -> int:
    if args.folder.exists() and any(args.folder.iterdir()):
        raise AsisError(f"{args.folder}: not empty; the example is written into a new folder")
    _build_example(args.folder, seed=args.seed, angular_step_deg=args.angular_step_deg,
                   stations=args.stations, georeference=args.georeference)
    return 0


def _build_example(folder: Path, **options: object) -> Project:
    from examples.building import generate_example

    started = time.monotonic()
    out.print(f"asis: building the example corridor in {folder} ...", markup=False)
    project = generate_example(folder, progress=_terminal_progress(), **options)  # type: ignore[arg-type]
    _end_progress()
    points = sum(s.points for s in project.record.scans)
    out.print(f"asis: {len(project.record.scans)} stations, {points:,} points in {time.monotonic() - started:.1f} s",
              markup=False)
    return project


def _not_yet(name: str, what: str) -> Callable[[argparse.Namespace], int]:
    def run(_: argparse.Namespace) -> int:
        raise AsisError(f"'{name}' is not available yet: {what} is still being built")

    return run


if __name__ == "__main__":
    sys.exit(main())
