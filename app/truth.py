"""Ground truth as review elements: truth objects (DESIGN.md §4.5) put on their walls so that the review
operations (move in the wall plane, resize, relabel, add by click, delete) apply to them unchanged, and back.

Each truth object goes to the wall whose plane is nearest to its centre, preferring walls whose rectangle
contains it: a truth file's own `wall` ids may come from another segmentation, so geometry decides. Its
`size` defaults to the library size of its type.
"""

from __future__ import annotations

import numpy as np

from pipeline.errors import AsisError
from pipeline.evaluate import TruthFile, TruthObject
from pipeline.geometry import WallFrame, in_plane_distance
from pipeline.models import Detection

_DEFAULT_SIZE_M = (0.1, 0.1)
_DEFAULT_DEPTH_M = 0.02


def nearest_wall(centre: np.ndarray, walls: list[dict]) -> dict:
    """The wall a point belongs to: containing rectangles first, then the smallest distance to the plane."""
    if not walls:
        raise AsisError("the project has no walls yet: run the pipeline before editing the ground truth")

    def rank(wall: dict) -> tuple[bool, float]:
        u, v, depth = WallFrame.from_wall(wall).to_wall(centre)
        inside = 0 <= u <= wall["width"] and 0 <= v <= wall["height"]
        return (not inside, abs(float(depth)))

    return min(walls, key=rank)


def truth_elements(truth: TruthFile, walls: list[dict], sizes: dict[str, tuple[float, float]]
                   ) -> list[Detection]:
    """Each truth object as a confirmed element on its wall, with its in-plane (u, v)."""
    elements = []
    for obj in truth.objects:
        if obj.box is not None:  # free-standing: on no wall, in its box
            elements.append(Detection(id=obj.id, type=obj.type, wall=None, center=obj.box.center, u=0.0, v=0.0,
                                      width=obj.box.size[0], height=obj.box.size[2], score=1.0, alpha=1.0,
                                      source="both", status="confirmed", box=obj.box))
            continue
        centre = np.asarray(obj.center, float)
        wall = nearest_wall(centre, walls)
        u, v, _ = WallFrame.from_wall(wall).to_wall(centre)
        width, height = obj.size[:2] if obj.size else sizes.get(obj.type, _DEFAULT_SIZE_M)
        elements.append(Detection(
            id=obj.id, type=obj.type, wall=wall["id"], center=obj.center,
            u=round(float(u), 4),
            v=round(float(v), 4),
            width=width, height=height, score=1.0, alpha=1.0, source="both", status="confirmed"))
    return elements


def truth_file(elements: list[Detection], walls: list[dict]) -> TruthFile:
    """The elements (all but rejected ones) as a truth file, with wall, normal and size filled in (the depth
    measured, for an unknown object)."""
    by_id = {w["id"]: w for w in walls}
    objects = []
    for element in sorted(elements, key=lambda e: e.id):
        if element.status == "rejected":
            continue
        if element.box is not None:
            size = element.box.size
            objects.append(TruthObject(id=element.id, type=element.type, center=element.box.center, wall=None,
                                       size=(size[0], size[2], size[1]), box=element.box))
            continue
        wall = by_id.get(element.wall) if element.wall is not None else None
        objects.append(TruthObject(
            id=element.id, type=element.type, center=element.center, wall=element.wall,
            normal=tuple(wall["normal"]) if wall else None,
            size=(element.width, element.height, _DEFAULT_DEPTH_M if element.depth is None else element.depth)))
    return TruthFile(objects=objects)


def from_detections(detections: list[Detection], truth: list[Detection], walls: dict[str, dict],
                    match_distance_m: float) -> list[Detection]:
    """Confirmed detections that no truth object of the same type already stands for (within
    `match_distance_m` in the wall plane), as new truth elements."""
    new = []
    for detection in detections:
        if detection.status != "confirmed":
            continue
        wall = walls.get(detection.wall) if detection.wall is not None else None
        centre = np.asarray(detection.center)
        covered = any(obj.type == detection.type
                      and in_plane_distance(centre, np.asarray(obj.center), wall) <= match_distance_m
                      for obj in truth)
        if not covered:
            new.append(detection.model_copy(update={"id": f"t-{detection.id}", "score": 1.0}))
    return new
