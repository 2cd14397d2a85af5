"""Evaluation of unknown mounted objects against a truth file's `unknown` objects (issue 15 part 2).

An unknown detection matches an unknown truth object when their in-plane centres are within 50 mm or within a
quarter of the object's smaller side (a 1.2 m notice board may be measured a little off centre and still be
the board), closest first, each at most once. Per match the box's size error is the largest of its width,
height and depth errors. What `pipeline.evaluate` leaves out is counted here: the recall of unknown objects,
the median size error, and the unknown proposals made where a library object is (the box holds a library
truth object's centre), in two counts. Where the library found the object (a library detection of any type
within `MATCH_DISTANCE_M` of it) the stage must never propose an unknown: that is the issue's target
(`on_library`). Where the library missed it an unknown is the fallback a reviewer relabels (`on_missed_library`):
counted apart, it is neither the target's failure nor a proposal on nothing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.evaluate import MATCH_DISTANCE_M, TruthFile, TruthObject
from pipeline.geometry import WallFrame, in_plane
from pipeline.models import UNKNOWN, Detection, DetectionsFile

_FACE_M = 0.1
"""A truth object's centre this close to a detection's wall plane is on the same face."""


@dataclass(frozen=True)
class SizedPair:
    truth: TruthObject
    detection: Detection
    errors_mm: tuple[float, float, float]
    """Measured minus true width, height and depth, mm (depth 0 when either has none)."""

    @property
    def box_error_mm(self) -> float:
        return max(abs(e) for e in self.errors_mm)

    @property
    def roll_error_deg(self) -> float:
        """Measured minus true turn in the wall plane (a truth object hung askew lists its `roll_deg`)."""
        return self.detection.roll_deg - float((self.truth.model_extra or {}).get("roll_deg", 0.0))


@dataclass
class UnknownEvaluation:
    pairs: list[SizedPair]
    missed: list[TruthObject]
    on_library: list[Detection]
    """Unknown proposals whose box holds the centre of a library truth object the library found."""
    on_missed_library: list[Detection]
    """Unknown proposals whose box holds only centres of library truth objects the library missed."""
    extra: list[Detection]
    """Unknown proposals matching no unknown truth object and no library one."""

    def summary(self) -> dict:
        found, total = len(self.pairs), len(self.pairs) + len(self.missed)
        errors = [p.box_error_mm for p in self.pairs]
        return {
            "truth": total, "found": found, "recall": round(found / total, 4) if total else None,
            "median_box_error_mm": round(float(np.median(errors)), 2) if errors else None,
            "on_library": len(self.on_library), "on_missed_library": len(self.on_missed_library),
            "extra": len(self.extra),
            "matches": [{"truth": p.truth.id, "detection": p.detection.id,
                         "errors_mm": [round(e, 1) for e in p.errors_mm]} for p in self.pairs],
            "missed": [{"truth": t.id, "center": list(t.center), "size": t.size} for t in self.missed],
        }


def evaluate_unknowns(detections: DetectionsFile, truth: TruthFile,
                      statuses: tuple[str, ...] = ("proposed", "confirmed")) -> UnknownEvaluation:
    """Match the file's `unknown` detections to the truth's `unknown` objects (see the module docstring).

    Args:
        detections: a detections file; its walls give each detection's frame.
        truth: the truth file; library objects in it count for `on_library` (found by the file's library
            detections) or `on_missed_library` (not found).
        statuses: which detections take part.

    Returns the matched pairs with their size errors, the missed unknown objects, and the unknown proposals
    made on a found library object, on a missed one, or on nothing.
    """
    walls = {w["id"]: w for w in detections.walls}
    proposals = [d for d in detections.detections if d.type == UNKNOWN and d.status in statuses]
    objects = [t for t in truth.objects if t.type == UNKNOWN]
    candidates = []
    for i, obj in enumerate(objects):
        reach = max(MATCH_DISTANCE_M, 0.25 * min(obj.size[:2])) if obj.size else MATCH_DISTANCE_M
        for j, det in enumerate(proposals):
            distance = float(np.linalg.norm(in_plane(np.subtract(det.center, obj.center), walls.get(det.wall))))
            if distance <= reach:
                candidates.append((distance, i, j))
    used_truth: set[int] = set()
    used_detection: set[int] = set()
    pairs = []
    for _, i, j in sorted(candidates):
        if i not in used_truth and j not in used_detection:
            used_truth.add(i)
            used_detection.add(j)
            pairs.append(SizedPair(objects[i], proposals[j], _errors(proposals[j], objects[i])))
    library = [t for t in truth.on_walls() if t.type != UNKNOWN]
    claimed = [d for d in detections.detections if d.type != UNKNOWN and d.wall is not None and d.status in statuses]
    found = [t for t in library if any(_near(d, walls.get(d.wall), t) for d in claimed)]
    missed_library = [t for t in library if t not in found]
    on_library = [d for d in proposals if any(_holds(d, walls.get(d.wall), t) for t in found)]
    on_missed = [d for d in proposals if d not in on_library
                 and any(_holds(d, walls.get(d.wall), t) for t in missed_library)]
    extra = [d for j, d in enumerate(proposals) if j not in used_detection and d not in on_library + on_missed]
    return UnknownEvaluation(pairs, [t for i, t in enumerate(objects) if i not in used_truth], on_library,
                             on_missed, extra)


def _errors(detection: Detection, obj: TruthObject) -> tuple[float, float, float]:
    if obj.size is None:
        return (0.0, 0.0, 0.0)
    depth = 0.0 if detection.depth is None else (detection.depth - obj.size[2]) * 1000
    return ((detection.width - obj.size[0]) * 1000, (detection.height - obj.size[1]) * 1000, depth)


def _near(detection: Detection, wall: dict | None, obj: TruthObject) -> bool:
    """Whether a library detection is at the object (any type, within `MATCH_DISTANCE_M` along its wall's face
    and on that face): the library found something there."""
    if wall is None:
        return False
    along, up, out = WallFrame.from_wall(wall).to_wall_offset(np.subtract(obj.center, detection.center))
    return float(np.hypot(along, up)) <= MATCH_DISTANCE_M and abs(float(out)) <= _FACE_M


def _holds(detection: Detection, wall: dict | None, obj: TruthObject) -> bool:
    """Whether the detection's box, on its wall, holds the object's centre (on that wall's face: an object of
    the opposite wall is elsewhere)."""
    if wall is None:
        return False
    along, up, out = WallFrame.from_wall(wall).to_wall_offset(np.subtract(obj.center, detection.center))
    return (abs(float(along)) <= detection.width / 2 and abs(float(up)) <= detection.height / 2
            and abs(float(out)) <= _FACE_M)
