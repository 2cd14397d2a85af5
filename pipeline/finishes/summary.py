"""Finish maps in words and figures for the command line: the share of each finish on a wall, and a
detections file's wall and floor finishes scored against a building truth (`asis evaluate`)."""

from __future__ import annotations

from pathlib import Path

from pipeline.evaluate_finishes import (
    FloorEvaluation,
    evaluate_finish_images,
    evaluate_floors,
    record_image,
    record_shape,
)
from pipeline.finishes.record import FinishMap, FloorFinishes
from pipeline.models import BuildingTruth, DetectionsFile, OrthoParams


def finish_shares(finish_map: FinishMap) -> str:
    """"plaster 72 %, wood 28 %": each finish's share of the wall's classified area, largest first."""
    areas: dict[str, float] = {}
    for region in finish_map.regions:
        areas[region.finish] = areas.get(region.finish, 0.0) + region.area_m2
    total = sum(areas.values())
    if total <= 0:
        return "none seen"
    ranked = sorted(areas.items(), key=lambda item: (-item[1], finish_map.palette.index(item[0])))
    return ", ".join(f"{name} {area / total:.0%}" for name, area in ranked if area / total >= 0.005)


def evaluate_file_finishes(detections: DetectionsFile, truth: BuildingTruth, project_folder: Path) -> dict | None:
    """Per-pixel finish accuracy of a detections file's finishes against a building's truth (`walls_truth.json`),
    on the orthoimages of the project in `project_folder`; None when that is no project with cached walls
    (which pixels see the wall is known only from the orthoimages)."""
    from pipeline.project import is_project, open_project
    from pipeline.wallcache import cached_wall_set

    if not is_project(project_folder):
        return None
    project = open_project(project_folder)
    wall_set = cached_wall_set(project)
    if wall_set is None:
        return None
    pixel = project.record.ortho.pixel_size_m
    seen = {image.record.id: image.valid & image.visible for image in wall_set.images}
    predicted = {f.wall: record_image(f, seen[f.wall].shape, pixel) for f in detections.finishes if f.wall in seen}
    evaluation = evaluate_finish_images(predicted, detections.walls, seen, truth.faces, pixel_size_m=pixel)
    return evaluation.summary()


FLOORS_NOT_DETECTED = ("the truth has floor finishes but the detections file has none (`asis detect` classifies "
                       "them unless given --no-floors or --no-finishes)")


def evaluate_file_floors(detections: DetectionsFile, truth: BuildingTruth, project_folder: Path) -> FloorEvaluation:
    """Per-pixel floor finish accuracy of a detections file's `floors` against a building's truth.

    The pixels counted are those the scans saw, read from the wall cache of the project in `project_folder`
    (`floor-<storey>_seen.png`, written when the floors were classified: the pixels the floors benchmark counts)
    when the floor map cached beside them is the record's (the same regions, areas and extent); a storey without
    them (no project there, or floors classified again since the detections file was written) counts every pixel
    of its record, at the project's orthoimage pixel (the default pixel without a project).
    """
    from pipeline.finishes.cache import load_finish_map, load_seen
    from pipeline.finishes.floors import floor_map_id
    from pipeline.project import is_project, open_project
    from pipeline.wallcache import cache_folder

    pixel, seen = OrthoParams().pixel_size_m, {}
    if is_project(project_folder):
        project = open_project(project_folder)
        pixel, folder = project.record.ortho.pixel_size_m, cache_folder(project)
        for record in detections.floors:
            map_id = floor_map_id(record.storey)
            mask, cached = load_seen(folder, map_id), load_finish_map(folder, map_id)
            if mask is not None and cached is not None and _same_floor(record, cached, mask.shape, pixel):
                seen[record.storey] = mask
    return evaluate_floors(detections.floors, truth, pixel_size_m=pixel, seen=seen)


def _same_floor(record: FloorFinishes, cached: FinishMap, shape: tuple[int, ...], pixel_size_m: float) -> bool:
    """Whether a cached floor map (and the seen pixels beside it, of `shape`) is the one a floor record was made of:
    the same region ids and areas (a reviewer's correction changes a finish, never these), the same cell, and an
    image that holds the record's rectangles."""
    ids = [(r.id, round(r.area_m2, 4)) for r in cached.regions]
    if ids != [(r.id, round(r.area_m2, 4)) for r in record.regions] or cached.cell_size_m != record.cell_size_m:
        return False
    height, width = record_shape(record, pixel_size_m)
    return height <= shape[0] and width <= shape[1] and abs(cached.top_m - shape[0] * pixel_size_m) < 1e-6
