"""Finish maps in words and figures for the command line: the share of each finish on a wall, and a
detections file's finishes scored against a building truth (`asis evaluate`)."""

from __future__ import annotations

from pathlib import Path

from pipeline.evaluate_finishes import evaluate_finish_images, record_image
from pipeline.finishes.record import FinishMap
from pipeline.models import BuildingTruth, DetectionsFile, read_json_model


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


def evaluate_file_finishes(detections: DetectionsFile, walls_truth: Path, project_folder: Path) -> dict | None:
    """Per-pixel finish accuracy of a detections file's finishes against `walls_truth` (a `BuildingTruth`),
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
    truth = read_json_model(walls_truth, BuildingTruth, "walls truth")
    pixel = project.record.ortho.pixel_size_m
    seen = {image.record.id: image.valid & image.visible for image in wall_set.images}
    predicted = {f.wall: record_image(f, seen[f.wall].shape, pixel) for f in detections.finishes if f.wall in seen}
    evaluation = evaluate_finish_images(predicted, detections.walls, seen, truth.faces, pixel_size_m=pixel)
    return evaluation.summary()
