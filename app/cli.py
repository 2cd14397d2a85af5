"""The `asis` command line. The only place (with the server) that turns `AsisError` into text and exit codes.

Exit codes: 0 success, 2 a user error (bad file, bad option) with one line on stderr, 130 cancelled (Ctrl-C).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
from rich.console import Console

from pipeline import atomic
from pipeline.decimate import DEFAULT_POINT_BUDGET, cached_preview
from pipeline.errors import AsisError
from pipeline.io import SUPPORTED_SUFFIXES, ScanSet, read_scans
from pipeline.progress import Progress
from pipeline.project import Project, create_project, is_project, open_project

DEFAULT_DEMO_FOLDER = Path("examples/demo-project")
NOT_YET: dict[str, str] = {}

err = Console(stderr=True, highlight=False, soft_wrap=True)
out = Console(highlight=False, soft_wrap=True)


def main(argv: Sequence[str] | None = None) -> int:
    parser = _parser()
    arguments = list(sys.argv[1:] if argv is None else argv)
    if arguments and arguments[0] in NOT_YET and not {"-h", "--help"} & set(arguments):
        err.print(f"asis: '{arguments[0]}' is not available yet: {NOT_YET[arguments[0]]} is still being built",
                  markup=False)
        return 2
    args = parser.parse_args(arguments)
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

    detect = commands.add_parser("detect", help="recognise wall components in scans or a project")
    detect.add_argument("paths", type=Path, nargs="+", metavar="SCAN|PROJECT")
    detect.add_argument("--library", type=Path, help="object library (default: the project's, else the bundled one)")
    detect.add_argument("--out", type=Path, help="detections file (default for a project: PROJECT/detections.json)")
    detect.add_argument("--walls", help="only these walls, comma-separated (W1,W3)")
    detect.add_argument("--skip-bad", action="store_true", help="skip unreadable scans instead of stopping")
    detect.set_defaults(run=_detect)

    evaluate = commands.add_parser("evaluate", help="compare a detections file with a truth file")
    evaluate.add_argument("detections", type=Path)
    evaluate.add_argument("--truth", type=Path, required=True)
    evaluate.add_argument("--report", type=Path, metavar="DIR", help="write report.md/html and per-wall PNGs")
    evaluate.add_argument("--library", type=Path, help="library whose types the truth should use")
    evaluate.add_argument("--project", type=Path, help="project whose orthoimages the report draws on")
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

    check = commands.add_parser("check", help="Scan-vs-BIM: compare detections with an as-designed IFC model")
    check.add_argument("project", type=Path, nargs="?", help="project folder (its detections.json)")
    check.add_argument("--design", type=Path, required=True, help="as-designed IFC (IFC2X3, IFC4, IFC4X3)")
    check.add_argument("--detections", type=Path, help="one shot: a detections file instead of a project")
    check.add_argument("--out", type=Path, help="report JSON (default for a project: PROJECT/check/report.json)")
    check.add_argument("--report", type=Path, metavar="DIR", help="Markdown/HTML summary with a picture per wall")
    check.add_argument("--library", type=Path, help="library mapping IFC classes to types (default: bundled)")
    check.add_argument("--tolerance-mm", type=float, default=50.0)
    check.add_argument("--bcf", type=Path, help="BCF file with one topic per missing, displaced or extra element")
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
    example.add_argument("--angular-step-deg", type=float, default=0.12,
                         help="scanner angular resolution; 0.12 gives ~3.7 M points per station")
    example.add_argument("--stations", type=int, default=3)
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
    cached_preview(project, project.load_scans(), DEFAULT_POINT_BUDGET)  # the first `asis serve` starts warm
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


def _detect(args: argparse.Namespace) -> int:
    from pipeline.library import load_library
    from pipeline.models import DetectParams
    from pipeline.run import detect
    from pipeline.wallcache import project_walls
    from pipeline.wallimages import build_wall_images

    started = time.monotonic()
    progress = _terminal_progress()
    project_mode = len(args.paths) == 1 and is_project(args.paths[0])
    if project_mode:
        project = open_project(args.paths[0])
        library = load_library(args.library or project.library_folder)
        wall_set, _ = project_walls(project, progress)
        out_path = args.out or project.folder / "detections.json"
    else:
        if args.out is None:
            raise AsisError("--out FILE.json is needed when detecting on scan files")
        library = load_library(args.library)
        scan_set = read_scans(args.paths, skip_bad=args.skip_bad, progress=progress)
        _report_skipped(scan_set)
        wall_set = build_wall_images(scan_set.scans, scan_set.offset, progress=progress)
        out_path = args.out
    walls_seconds = time.monotonic() - started
    _end_progress()
    for warning in wall_set.warnings:
        err.print(f"asis: warning: {warning}", markup=False)
    chosen = None if args.walls is None else [w.strip() for w in args.walls.split(",") if w.strip()]
    params = DetectParams()
    run = detect(wall_set, library, params=params, walls=chosen, progress=progress)
    _end_progress()
    document = run.document(params, library)
    atomic.write_text(out_path, document.model_dump_json(indent=1) + "\n")
    for image in run.walls:
        found = [d for d in run.detections if d.wall == image.record.id]
        kinds = ", ".join(f"{n}× {k}" for k, n in sorted(Counter(d.type for d in found).items()))
        out.print(f"  {image.record.id}: {len(found)} detections" + (f" ({kinds})" if kinds else ""), markup=False)
    for wall_id, reason in run.skipped.items():
        err.print(f"asis: skipped wall {wall_id}: {reason}", markup=False)
    stages = ", ".join(f"{stage} {seconds:.2f} s" for stage, seconds in run.stage_seconds.items())
    out.print(f"{len(run.detections)} detections on {len(run.walls)} walls written to {out_path} "
              f"(walls and orthoimages {walls_seconds:.1f} s; {stages}; total {time.monotonic() - started:.1f} s)",
              markup=False)
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    import json

    from pipeline.evaluate import TruthFile, evaluate, read_json_model
    from pipeline.library import load_library
    from pipeline.models import DetectionsFile
    from pipeline.report import write_report

    detections = read_json_model(args.detections, DetectionsFile, "detections file")
    truth = read_json_model(args.truth, TruthFile, "truth file")
    known = None if args.library is None else set(load_library(args.library).names)
    evaluation = evaluate(detections, truth, known)  # type: ignore[arg-type]
    for warning in evaluation.warnings:
        err.print(f"asis: warning: {warning}", markup=False)
    print(json.dumps(evaluation.summary(), indent=1))
    if args.report is not None:
        backgrounds, pixel_size = _report_backgrounds(args.project or args.detections.resolve().parent)
        write_report(args.report, evaluation, detections, backgrounds, pixel_size)  # type: ignore[arg-type]
        err.print(f"asis: report in {args.report}", markup=False)
    return 0


def _report_backgrounds(folder: Path) -> tuple[dict, float]:
    """Normalised orthoimages of a project's walls, when the folder is a project with walls cached."""
    from pipeline.wallcache import cached_wall_set

    if not is_project(folder):
        return {}, 0.005
    project = open_project(folder)
    wall_set = cached_wall_set(project)
    if wall_set is None:
        return {}, project.record.ortho.pixel_size_m
    return {image.record.id: image.rgb for image in wall_set.images}, project.record.ortho.pixel_size_m


def _export(args: argparse.Namespace) -> int:
    from pipeline.bim.ifc import build_ifc, write_ifc
    from pipeline.bim.usd import write_usd
    from pipeline.evaluate import read_json_model
    from pipeline.library import load_library
    from pipeline.models import DetectionsFile

    if args.ifc is None and args.usd is None and args.bcf is None:
        raise AsisError("nothing to export: give --ifc OUT.ifc, --usd OUT.usda and/or --bcf OUT.bcf")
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
    current = document.detections  # type: ignore[attr-defined]
    if project is not None and (project.folder / "review.sqlite").is_file():
        from app.review import Review
        from app.store import ReviewStore

        current = Review(ReviewStore(project.folder / "review.sqlite"), current,
                         document.walls).elements()  # type: ignore[attr-defined]
    statuses = ("confirmed", "proposed") if args.all else ("confirmed",)
    chosen = [d for d in current if d.status in statuses]
    library = load_library(library_folder)
    walls = document.walls  # type: ignore[attr-defined]
    if args.ifc is not None and args.into is not None:
        from pipeline.bim.ifc import add_into

        added = add_into(args.into, args.ifc, walls, chosen, library, project_name=name)
        out.print(f"wrote {args.ifc}: {args.into.name} with {added} as-is components added", markup=False)
    elif args.ifc is not None:
        write_ifc(args.ifc, build_ifc(walls, chosen, library, schema=args.schema, project_name=name))
        out.print(f"wrote {args.ifc}: {len(walls)} walls, {len(chosen)} components ({args.schema})", markup=False)
    if args.usd is not None:
        textures, points = _usd_extras(project, args.points)
        write_usd(args.usd, walls, chosen, library, textures=textures, points=points, project_name=name)
        out.print(f"wrote {args.usd}: {len(walls)} walls ({len(textures)} textured), {len(chosen)} components",
                  markup=False)
    if args.bcf is not None:
        from pipeline.bim.bcf import detection_issues, write_bcf

        topics = write_bcf(args.bcf, detection_issues(chosen, name), walls, version=args.bcf_version,
                           project_name=name)
        out.print(f"wrote {args.bcf}: {topics} BCF {args.bcf_version} topics", markup=False)
    if not chosen:
        err.print("asis: warning: no confirmed detections (review them, or export proposed ones with --all)",
                  markup=False)
    return 0


def _check(args: argparse.Namespace) -> int:
    import json

    from pipeline.bim.check import check
    from pipeline.bim.design import read_design
    from pipeline.evaluate import read_json_model
    from pipeline.library import load_library
    from pipeline.models import DetectionsFile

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
    detections = read_json_model(args.detections, DetectionsFile, "detections file")
    library = load_library(args.library)
    design = read_design(args.design, library)
    colours = _detection_colours(args.project, detections) if args.project is not None else None
    result = check(design, detections, args.tolerance_mm, colours)  # type: ignore[arg-type]
    atomic.write_text(args.out, json.dumps(result.report(), indent=1) + "\n")
    if args.as_is is not None:
        from pipeline.bim.ifc import as_is_copy
        from pipeline.geometry import in_plane

        by_id = {d.id: d for d in detections.detections}  # type: ignore[attr-defined]
        centre_of = {e.global_id: e.center for e in design.components}
        walls = {w["id"]: w for w in detections.walls}  # type: ignore[attr-defined]
        moves = []
        for row in result.found + result.displaced:
            detection = by_id[row["detection"]]
            offset = np.asarray(detection.center) - centre_of[row["global_id"]]
            moves.append((row["global_id"], in_plane(offset, walls.get(detection.wall))))
        extra = [by_id[row["detection"]] for row in result.extra]
        as_is_copy(args.design, args.as_is, moves, detections.walls, extra, library,  # type: ignore[attr-defined]
                   project_name=args.detections.stem)
        out.print(f"as-is copy of the design in {args.as_is} ({len(moves)} moved, {len(extra)} added)",
                  markup=False)
    if args.bcf is not None:
        from pipeline.bim.bcf import check_issues, write_bcf

        centres = {e.global_id: e.center for e in design.components}
        centres |= {d.id: d.center for d in detections.detections}  # type: ignore[attr-defined]
        topics = write_bcf(args.bcf, check_issues(result, centres, args.detections.stem), detections.walls,  # type: ignore
                           version=args.bcf_version, project_name=args.detections.stem)
        out.print(f"{topics} BCF {args.bcf_version} topics in {args.bcf}", markup=False)
    out.print(f"{args.design.name} ({design.schema}): {len(design.components)} designed components — "
              f"{len(result.found)} found, {len(result.displaced)} displaced, {len(result.missing)} missing; "
              f"{len(result.extra)} extra detections; report in {args.out}", markup=False)
    for reason in result.skipped:
        err.print(f"asis: skipped {reason}", markup=False)
    for warning in result.warnings:
        err.print(f"asis: warning: {warning}", markup=False)
    if args.report is not None:
        from pipeline.bim.check_report import write_check_report

        backgrounds, pixel_size = _report_backgrounds(args.project or args.detections.resolve().parent)
        write_check_report(args.report, result, design, detections, backgrounds, pixel_size)  # type: ignore
        out.print(f"summary in {args.report / 'check.md'}", markup=False)
    return 0


def _detection_colours(folder: Path, detections) -> dict[str, tuple[int, int, int]]:
    """Mean normalised colour under each detection's box, from the project's orthoimages."""
    backgrounds, pixel_size = _report_backgrounds(folder)
    colours = {}
    for det in detections.detections:
        image = backgrounds.get(det.wall)
        if image is None:
            continue
        height = image.shape[0]
        c0, c1 = int((det.u - det.width / 2) / pixel_size), int((det.u + det.width / 2) / pixel_size)
        r0 = int(height - (det.v + det.height / 2) / pixel_size)
        r1 = int(height - (det.v - det.height / 2) / pixel_size)
        patch = image[max(r0, 0) : max(r1, 0), max(c0, 0) : max(c1, 0)]
        if patch.size:
            colours[det.id] = tuple(int(c) for c in patch.reshape(-1, 3).mean(axis=0))
    return colours


def _usd_extras(project: Project | None, point_count: int) -> tuple[dict, tuple | None]:
    """A project's normalised orthoimages as wall textures, and a sample of its points, for the USD."""
    if project is None:
        return {}, None
    textures, _ = _report_backgrounds(project.folder)
    points = None
    if point_count > 0:
        from app.scene import preview_indices

        scans = project.load_scans()
        samples = preview_indices(np.array([s.n_points for s in scans]), point_count)
        xyz = np.concatenate([np.asarray(s.xyz[k], np.float64) + project.offset for s, k in zip(scans, samples)])
        rgb = np.concatenate([np.asarray(s.rgb[k]) for s, k in zip(scans, samples)])
        points = (xyz, rgb)
    return textures, points


def _review_export(args: argparse.Namespace) -> int:
    from app.review import Review
    from app.store import ReviewStore
    from pipeline.evaluate import read_json_model
    from pipeline.models import DetectionsFile

    project = open_project(args.project)
    document = read_json_model(project.folder / "detections.json", DetectionsFile, "detections file")
    review = Review(ReviewStore(project.folder / "review.sqlite"), document.detections,  # type: ignore
                    document.walls)  # type: ignore[attr-defined]
    reviewed = [d for d in review.elements() if d.status in ("confirmed", "rejected")]
    result = document.model_copy(update={"detections": reviewed})  # type: ignore[attr-defined]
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
    from pipeline.library import load_library

    base = load_library(args.base)
    added = library_from_design(read_design(args.design, base), base, args.library)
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
    cached_preview(project, project.load_scans(), DEFAULT_POINT_BUDGET)  # the first `asis serve` starts warm
    points = sum(s.points for s in project.record.scans)
    out.print(f"asis: {len(project.record.scans)} stations, {points:,} points in {time.monotonic() - started:.1f} s",
              markup=False)
    return project


if __name__ == "__main__":
    sys.exit(main())
