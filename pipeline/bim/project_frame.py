"""Putting a project in its design's coordinates (`asis align`): estimate, store, and re-read in that frame.

A survey is registered to itself, the design to a site grid. `align_project` estimates the scans → design
transform from the project's walls and points (`pipeline.bim.align`), or takes it from point pairs or a given
matrix, and stores it in `project.json`. Every scan is then read through it (`pipeline.io.stream_file`'s
`frame`): the tile store, walls, orthoimages, detections, exports, `asis check` and the review app are all in the
design's frame, with nothing to convert anywhere else. The caches of the old frame no longer match their keys
and are rebuilt on the next command; a detections file of the old frame is set aside, not deleted.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline import atomic
from pipeline.bim.align import Alignment, align_to_design, alignment_from_pairs, measure_alignment
from pipeline.bim.align_picture import plan_picture
from pipeline.bim.surfaces import read_design_surfaces
from pipeline.errors import AsisError
from pipeline.evaluate import TruthFile, read_json_model
from pipeline.models import ProjectAlignment
from pipeline.progress import Progress
from pipeline.project import Project, remove_scan_caches, save_project
from pipeline.survey import project_walls
from pipeline.tiles import project_store

ALIGN_FOLDER = "align"
SAMPLE_POINTS = 2_000_000
"""Scan points handed to ICP (spread evenly over the surfaces; the alignment samples 1 M of them)."""
FRAME_BOUND_FILES = ("detections.json", "truth.json", "walls_truth.json", "truth_walls.json")
"""Files of world coordinates in the scans' frame: set aside when the frame changes (`truth.json` is also
written again, carried into the new frame)."""


@dataclass(frozen=True)
class ProjectAligned:
    """What `align_project` did."""

    alignment: Alignment
    """The transform from the project's frame before this call to the design's, and its residuals."""
    method: str
    plan: Path
    report: Path
    set_aside: list[Path]
    """Where the files of the old frame went (`FRAME_BOUND_FILES`)."""


def align_project(project: Project, designs: Sequence[Path], *, pairs: Path | None = None,
                  transform: Path | None = None, progress: Progress | None = None) -> ProjectAligned:
    """Estimate (or take) the transform from the project's scans to `designs` and store it in the project.

    Args:
        project: an open project; its walls are found first if they are not cached.
        designs: the design's IFC files (a federation: walls, slabs and ceilings of all of them).
        pairs: a JSON file of three or more point pairs `[[[x, y, z], [X, Y, Z]], …]` (scans' frame → design),
            refined by ICP when the walls allow; for a building whose walls do not fix the transform.
        transform: a JSON file with a 4 × 4 row-major scans → design matrix, taken as it is (and measured).
        progress: walls, ICP stages and Cancel.

    Returns a `ProjectAligned`; `project.json` then holds the composed transform (an aligned project can be
    aligned again). Raises `AsisError` with one line when the scans do not match the design (overlap or
    residual too poor, two placements fit alike, all walls parallel), or a pairs/transform file is not usable;
    nothing is written then.
    """
    if pairs is not None and transform is not None:
        raise AsisError("give --pairs or --transform, not both")
    surfaces = read_design_surfaces(list(designs), progress=progress)
    wall_set, _ = project_walls(project, progress)
    walls = [record.contract() for record in wall_set.records()]
    method = "walls"
    if transform is not None:
        alignment = measure_alignment(_matrix_file(transform), walls, surfaces)
        method = "given"
    else:
        initial = None
        if pairs is not None:
            scan_points, design_points = _pairs_file(pairs)
            initial = alignment_from_pairs(scan_points, design_points).matrix
            method = "pairs"
        sample = project_store(project, progress).sample(SAMPLE_POINTS)
        alignment = align_to_design(walls, sample.xyz, surfaces, initial=initial, points_offset=project.offset,
                                    progress=progress)
    folder = project.folder / ALIGN_FOLDER
    plan, report = folder / "plan.png", folder / "report.json"
    atomic.write_bytes(plan, plan_picture(alignment, walls, surfaces))
    atomic.write_text(report, json.dumps({"designs": [Path(d).name for d in designs], "method": method,
                                          **alignment.summary()}, indent=1) + "\n")
    set_aside = _store(project, alignment, [_stored_path(Path(d), project.folder) for d in designs], method)
    return ProjectAligned(alignment, method, plan, report, set_aside)


def _store(project: Project, alignment: Alignment, designs: list[str], method: str) -> list[Path]:
    """Compose the new transform with the project's, move the offset and scanner origins with it, and set
    aside what the old frame made; returns the files set aside. `truth.json` is moved too (its objects are
    the same ones, in the new frame); per-scan caches are removed (they are copies of the scan files)."""
    step = alignment.matrix
    previous = project.frame if project.frame is not None else np.eye(4)
    rotation, shift = step[:3, :3], step[:3, 3]
    record = project.record.model_copy(deep=True)
    record.alignment = ProjectAlignment(matrix=(step @ previous).tolist(), designs=designs, method=method,
                                        rms_mm=alignment.rms_mm)
    record.offset = _point(rotation @ project.offset + shift)
    for scan in record.scans:
        if scan.origin is not None:
            scan.origin = _point(rotation @ np.asarray(scan.origin) + shift)
    truth = project.folder / "truth.json"
    moved_truth = _moved_truth(truth, step) if truth.is_file() else None
    set_aside: list[tuple[Path, Path]] = []
    try:
        for name in FRAME_BOUND_FILES:
            if (project.folder / name).is_file():
                set_aside.append((project.folder / name, _aside(project.folder / name)))
                set_aside[-1][0].replace(set_aside[-1][1])
        save_project(Project(project.folder, record))
    except BaseException:
        for original, aside in reversed(set_aside):
            aside.replace(original)
        raise
    project.record = record
    if moved_truth is not None:
        atomic.write_text(truth, moved_truth)
    remove_scan_caches(project)
    return [aside for _, aside in set_aside]


def _aside(path: Path) -> Path:
    """Where a file of the old frame goes: NAME.unaligned.json, numbered when an earlier alignment left one."""
    for number in range(1, 1000):
        suffix = ".unaligned" if number == 1 else f".unaligned-{number}"
        candidate = path.with_name(f"{path.stem}{suffix}{path.suffix}")
        if not candidate.exists():
            return candidate
    raise AsisError(f"{path.parent}: too many {path.stem}.unaligned files; remove some")


def _moved_truth(path: Path, step: np.ndarray) -> str:
    """The truth file's objects carried by `step` (centres and normals), as text to write."""
    document = read_json_model(path, TruthFile, "truth file")
    rotation, shift = step[:3, :3], step[:3, 3]
    for item in document.objects:
        item.center = _point(rotation @ np.asarray(item.center) + shift)
        if item.normal is not None:
            item.normal = _point(rotation @ np.asarray(item.normal))
    return document.model_dump_json(indent=1) + "\n"


def _stored_path(path: Path, folder: Path) -> str:
    """A design file as `project.json` keeps it: relative to the project when inside it, else absolute."""
    resolved = path.resolve()
    try:
        return str(resolved.relative_to(folder.resolve()))
    except ValueError:
        return str(resolved)


def _point(values: np.ndarray) -> tuple[float, float, float]:
    return float(values[0]), float(values[1]), float(values[2])


def _matrix_file(path: Path) -> np.ndarray:
    """A 4 × 4 rigid matrix from JSON (a list of rows, or {"matrix": rows}); a rotation rounded to a few decimals
    is made orthonormal again (SVD), one further off is refused."""
    document = _json(path)
    rows = document.get("matrix", document) if isinstance(document, dict) else document
    try:
        matrix = np.asarray(rows, float)
    except (TypeError, ValueError):
        matrix = np.zeros(0)
    if matrix.shape != (4, 4) or not np.isfinite(matrix).all():
        raise AsisError(f"{path.name}: not a 4 × 4 matrix of numbers (rows of the scans → design transform)")
    u, _, vt = np.linalg.svd(matrix[:3, :3])
    rotation = u @ vt
    if np.abs(rotation - matrix[:3, :3]).max() > 1e-3 or np.linalg.det(rotation) < 0 or \
            not np.allclose(matrix[3], [0, 0, 0, 1]):
        raise AsisError(f"{path.name}: not a rigid transform (its 3 × 3 part is no rotation, or its last row is "
                        "not 0 0 0 1)")
    matrix[:3, :3] = rotation
    return matrix


def _pairs_file(path: Path) -> tuple[np.ndarray, np.ndarray]:
    document = _json(path)
    try:
        pairs = np.asarray(document, float)
    except (TypeError, ValueError):
        pairs = np.zeros(0)
    if pairs.ndim != 3 or pairs.shape[1:] != (2, 3) or not np.isfinite(pairs).all():
        raise AsisError(f"{path.name}: point pairs are a list of [[x, y, z], [X, Y, Z]] (scan point, design "
                        "point), three or more, finite")
    return pairs[:, 0], pairs[:, 1]


def _json(path: Path) -> object:
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as error:
        raise AsisError(f"{path}: cannot be read ({error.strerror or error})") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise AsisError(f"{Path(path).name}: not JSON ({error})") from None
