"""Evaluation of free-standing objects (issue 15, part 3), apart from the wall components so that §3.8's
metrics keep their meaning.

A detection with a box matches a truth object with a box of the same type when their centres are within
`MATCH_DISTANCE_M` in plan (closest first, each once). Per match the box error: the distance between the
centres, the largest error of the three sizes and the yaw error, taking the box's symmetries into account (a
box turned by 180° is the same box; turned by 90° with its two footprint sizes swapped too); round objects
(`round` in the truth) have no yaw error. Recall counts truth objects whose largest extent is over `min_size_m`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.evaluate import TruthFile, TruthObject
from pipeline.models import Detection, DetectionsFile, OrientedBox

MATCH_DISTANCE_M = 0.3
"""Objects are decimetres to metres across; a box 30 cm from the truth's is another object's or none."""


@dataclass(frozen=True)
class BoxError:
    centre_m: float
    size_m: float
    """The largest of the three size errors, metres."""
    yaw_deg: float | None
    """None for a round object."""

    def within(self, distance_m: float = 0.03, angle_deg: float = 5.0) -> bool:
        """Centre and every size within `distance_m`, yaw within `angle_deg` (the issue's 3 cm / 5°)."""
        return (self.centre_m <= distance_m and self.size_m <= distance_m
                and (self.yaw_deg is None or self.yaw_deg <= angle_deg))


@dataclass(frozen=True)
class StandingPair:
    truth: TruthObject
    detection: Detection
    error: BoxError


@dataclass
class StandingEvaluation:
    pairs: list[StandingPair]
    missed: list[TruthObject]
    false: list[Detection]

    def summary(self) -> dict:
        """Recall, false positives and the box errors (medians and the share within 3 cm / 5°)."""
        found, total = len(self.pairs), len(self.pairs) + len(self.missed)
        errors = [p.error for p in self.pairs]
        yaws = [e.yaw_deg for e in errors if e.yaw_deg is not None]

        def median(values: list[float]) -> float | None:
            return round(float(np.median(values)), 4) if values else None

        return {"truth": total, "found": found, "recall": round(found / total, 4) if total else 1.0,
                "false_positives": len(self.false),
                "median_centre_error_m": median([e.centre_m for e in errors]),
                "median_size_error_m": median([e.size_m for e in errors]),
                "median_yaw_error_deg": median(yaws),
                "within_tolerance": round(sum(e.within() for e in errors) / found, 4) if found else None,
                "missed": [{"truth": t.id, "type": t.type, "center": list(t.center)} for t in self.missed],
                "false": [{"detection": d.id, "type": d.type, "center": list(d.center)} for d in self.false]}


def evaluate_free_standing(detections: DetectionsFile, truth: TruthFile, *, min_size_m: float = 0.2,
                           statuses: tuple[str, ...] = ("proposed", "confirmed")) -> StandingEvaluation:
    """Match the free-standing detections (with a box) to the truth's free-standing objects (with a box).

    Args:
        detections: a detections file, world metres.
        truth: a truth file; objects without `box` (wall components) are not looked at.
        min_size_m: truth objects whose largest extent is under this count neither as found nor as missed.
        statuses: which detections take part (rejected ones never do by default).
    """
    objects = [o for o in truth.objects if o.box is not None and max(o.box.size) > min_size_m]
    small = [o for o in truth.objects if o.box is not None and max(o.box.size) <= min_size_m]
    kept = [d for d in detections.detections if d.box is not None and d.status in statuses]
    candidates = []
    for i, obj in enumerate(objects):
        assert obj.box is not None
        for j, det in enumerate(kept):
            assert det.box is not None
            distance = float(np.linalg.norm(np.subtract(det.box.center[:2], obj.box.center[:2])))
            if det.type == obj.type and distance <= MATCH_DISTANCE_M:
                candidates.append((distance, i, j))
    used_truth, used_detection, pairs = set(), set(), []
    for _, i, j in sorted(candidates):
        if i in used_truth or j in used_detection:
            continue
        used_truth.add(i)
        used_detection.add(j)
        found, true = kept[j].box, objects[i].box
        assert found is not None and true is not None
        pairs.append(StandingPair(objects[i], kept[j], box_error(found, true, judge_yaw=not objects[i].round)))
    near_small = {j for j, d in enumerate(kept) for o in small if o.box is not None and d.box is not None
                  and np.linalg.norm(np.subtract(d.box.center[:2], o.box.center[:2])) <= MATCH_DISTANCE_M}
    missed = [o for i, o in enumerate(objects) if i not in used_truth]
    false = [d for j, d in enumerate(kept) if j not in used_detection and j not in near_small]
    return StandingEvaluation(pairs, missed, false)


def box_error(found: OrientedBox, truth: OrientedBox, *, judge_yaw: bool = True) -> BoxError:
    """The error of `found` against `truth`, over the box's symmetries (the reading with the smaller yaw
    error; for a round object, the smaller size error)."""
    centre = float(np.linalg.norm(np.subtract(found.center, truth.center)))
    readings = []
    for turn, (x, y) in ((0.0, (0, 1)), (90.0, (1, 0))):
        size = max(abs(found.size[x] - truth.size[0]), abs(found.size[y] - truth.size[1]),
                   abs(found.size[2] - truth.size[2]))
        yaw = abs((found.yaw_deg + turn - truth.yaw_deg + 90.0) % 180.0 - 90.0)
        readings.append((yaw if judge_yaw else size, size, yaw))
    _, size, yaw = min(readings)
    return BoxError(centre, size, yaw if judge_yaw else None)
