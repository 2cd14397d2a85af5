"""What was built, as a reviewer would hand it to `asis check`: the example's truth objects as confirmed
detections on its truth faces, moved into the design's frame, so that detection quality plays no part."""

from __future__ import annotations

import numpy as np

from pipeline.geometry import WallFrame
from pipeline.models import UNKNOWN, BuildingTruth, Detection, DetectionsFile


def built_detections(walls: BuildingTruth, objects: list[dict], frame: np.ndarray) -> DetectionsFile:
    """A detections file of every truth object of a library type (not `unknown` ones), confirmed, on its face.

    Args:
        walls: the example's `walls_truth.json`.
        objects: the `objects` of its `truth.json` (type, centre, face id, size in metres).
        frame: 4 × 4 rigid transform from the example's coordinates to the design's.
    """
    rotation, shift = frame[:3, :3], frame[:3, 3]
    faces = [{"id": face.id, "storey": face.storey, "room": face.room,
              "origin": list(rotation @ np.asarray(face.origin) + shift), "u": list(rotation @ np.asarray(face.u)),
              "v": list(rotation @ np.asarray(face.v)), "normal": list(rotation @ np.asarray(face.normal)),
              "width": face.width, "height": face.height} for face in walls.faces]
    by_id = {face["id"]: face for face in faces}
    detections = []
    for item in (o for o in objects if o["type"] != UNKNOWN and o.get("wall") is not None):  # wall devices
        face = by_id[item["wall"]]
        centre = rotation @ np.asarray(item["center"], float) + shift
        along, up, _ = WallFrame.from_wall(face).to_wall(centre)
        detections.append(Detection(id=item["id"], type=item["type"], wall=face["id"], center=tuple(centre),
                                    u=float(along), v=float(up), width=item["size"][0], height=item["size"][1],
                                    score=1.0, alpha=1.0, source="both", status="confirmed", storey=face["storey"],
                                    room=face["room"]))
    return DetectionsFile(walls=faces, detections=detections)
