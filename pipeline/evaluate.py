"""Evaluation against a truth file (DESIGN.md §3.8, §4.5).

A detection matches a truth object of the same type when their in-plane distance (the offset between the
two centres with its component along the wall normal removed) is at most 50 mm; pairs are taken closest
first, each object and detection at most once. Per match, Δ1 is the horizontal error along the wall and Δ2
the vertical one, in mm. Totals per type and overall: TP, FP, FN, recall, precision, F1.

Objects and detections of type `unknown` (no library type, DESIGN.md §4.4) take no part here: they are
measured on their own (`pipeline.evaluate_unknowns`). Nor do free-standing objects and detections (no wall, a
box): `pipeline.evaluate_freestanding` measures them. So the library's figures keep their meaning.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from pipeline.geometry import WallFrame, in_plane
from pipeline.models import (
    UNKNOWN,
    Detection,
    DetectionsFile,
    Length,
    OrientedBox,
    Point,
    UnitPoint,
    read_json_model,  # noqa: F401  (the CLI and the server import it from here)
)

MATCH_DISTANCE_M = 0.05


class TruthObject(BaseModel):
    """One object a truth file says is there (DESIGN.md §4.5): world metres, finite."""

    model_config = ConfigDict(extra="allow", allow_inf_nan=False)

    id: str
    type: str
    center: Point
    wall: str | None = None
    normal: UnitPoint | None = None
    size: tuple[Length, Length, Length] | None = None
    box: OrientedBox | None = Field(default=None, exclude_if=lambda box: box is None)
    """A free-standing object's upright box (issue 15, part 3); such objects are evaluated apart
    (`pipeline.evaluate_freestanding`), never as wall components."""
    round: bool = Field(default=False, exclude_if=lambda value: not value)
    """A free-standing object of round footprint (a bin): its yaw is not judged."""


class TruthFile(BaseModel):
    model_config = ConfigDict(extra="allow", allow_inf_nan=False)

    objects: list[TruthObject] = Field(default_factory=list)

    def on_walls(self) -> list[TruthObject]:
        """The wall components (what §3.8's evaluation counts): every object but the free-standing ones."""
        return [obj for obj in self.objects if obj.box is None]


@dataclass(frozen=True)
class Pair:
    truth: TruthObject
    detection: Detection
    distance_mm: float
    d1_mm: float
    d2_mm: float


@dataclass
class Evaluation:
    pairs: list[Pair]
    missed: list[TruthObject]
    false: list[Detection]
    warnings: list[str]

    def counts(self, kind: str | None = None) -> dict[str, float]:
        tp = sum(1 for p in self.pairs if kind is None or p.truth.type == kind)
        fn = sum(1 for t in self.missed if kind is None or t.type == kind)
        fp = sum(1 for d in self.false if kind is None or d.type == kind)
        recall = tp / (tp + fn) if tp + fn else 1.0
        precision = tp / (tp + fp) if tp + fp else 1.0
        f1 = 2 * recall * precision / (recall + precision) if recall + precision else 0.0
        return {"tp": tp, "fp": fp, "fn": fn, "recall": round(recall, 4), "precision": round(precision, 4),
                "f1": round(f1, 4)}

    def types(self) -> list[str]:
        return sorted({p.truth.type for p in self.pairs} | {t.type for t in self.missed}
                      | {d.type for d in self.false})

    def summary(self) -> dict:
        errors = [p.distance_mm for p in self.pairs]
        return {
            "overall": self.counts() | {"median_error_mm": round(float(np.median(errors)), 2) if errors else None},
            "per_type": {kind: self.counts(kind) for kind in self.types()},
            "matches": [{"truth": p.truth.id, "detection": p.detection.id, "type": p.truth.type,
                         "wall": p.detection.wall, "d1_mm": round(p.d1_mm, 2), "d2_mm": round(p.d2_mm, 2),
                         "distance_mm": round(p.distance_mm, 2)} for p in self.pairs],
            "missed": [{"truth": t.id, "type": t.type, "center": list(t.center)} for t in self.missed],
            "false_positives": [{"detection": d.id, "type": d.type, "wall": d.wall, "center": list(d.center),
                                 "score": d.score} for d in self.false],
            "warnings": self.warnings,
        }


def evaluate(detections: DetectionsFile, truth: TruthFile, known_types: set[str] | None = None,
             statuses: tuple[str, ...] = ("proposed", "confirmed")) -> Evaluation:
    """Match detections to truth objects as in DESIGN.md §3.8.

    Args:
        detections: a detections file (walls give each detection's frame), world metres.
        truth: the truth file, world metres.
        known_types: the library's types; truth types outside it are warned about (and count as misses).
        statuses: which detections take part (rejected ones never do by default).

    Returns an `Evaluation`: matched pairs (distance, Δ1, Δ2 in mm), missed truth objects, false detections
    and warnings; `summary()` gives TP/FP/FN, recall, precision and F1 overall and per type. `unknown` objects
    and detections are left out (see the module docstring).
    """
    kept = _library_on_walls(detections, statuses)
    objects = _library_objects(truth)
    warnings = []
    if known_types is not None:
        unknown = sorted({t.type for t in objects} - known_types)
        if unknown:
            warnings.append(f"truth types not in the library (counted as misses): {', '.join(unknown)}")
    pairs = _pairs(detections.walls, kept, objects, same_type=True)
    used_truth = {id(p.truth) for p in pairs}
    used_detection = {id(p.detection) for p in pairs}
    missed = [t for t in objects if id(t) not in used_truth]
    false = [d for d in kept if id(d) not in used_detection]
    return Evaluation(pairs, missed, false, warnings)


NONE = "none"
"""The confusion matrix's row of false detections and column of missed objects."""


def confusion(detections: DetectionsFile, truth: TruthFile,
              statuses: tuple[str, ...] = ("proposed", "confirmed")) -> dict[str, dict[str, int]]:
    """Truth type → detected type → count, pairing by place alone (within 50 mm, closest first).

    Off the diagonal are objects found where they are but given another type; the `NONE` column counts
    objects nothing was detected at, the `NONE` row detections where no object is. `unknown` objects and
    detections are left out, as in `evaluate`.
    """
    kept = _library_on_walls(detections, statuses)
    objects = _library_objects(truth)
    pairs = _pairs(detections.walls, kept, objects, same_type=False)
    matrix: dict[str, dict[str, int]] = {}

    def count(row: str, column: str) -> None:
        matrix.setdefault(row, {}).setdefault(column, 0)
        matrix[row][column] += 1

    for pair in pairs:
        count(pair.truth.type, pair.detection.type)
    used_truth = {id(p.truth) for p in pairs}
    used_detection = {id(p.detection) for p in pairs}
    for obj in objects:
        if id(obj) not in used_truth:
            count(obj.type, NONE)
    for det in kept:
        if id(det) not in used_detection:
            count(NONE, det.type)
    return matrix


def _library_on_walls(detections: DetectionsFile, statuses: tuple[str, ...]) -> list[Detection]:
    """The wall detections of a library type and those statuses (unknown and free-standing ones are evaluated
    apart)."""
    return [d for d in detections.detections if d.status in statuses and d.wall is not None and d.type != UNKNOWN]


def _library_objects(truth: TruthFile) -> list[TruthObject]:
    """The truth's wall objects of a library type."""
    return [t for t in truth.on_walls() if t.type != UNKNOWN]


def reliability(evaluation: Evaluation, bins: int = 10) -> dict:
    """How far scores are from being probabilities: per score bin the detections, their mean score and the
    share that were right (matched a truth object of their type), and the expected calibration error (the
    bins' |share right − mean score| weighted by their detections)."""
    scores = np.array([p.detection.score for p in evaluation.pairs] + [d.score for d in evaluation.false])
    right = np.array([True] * len(evaluation.pairs) + [False] * len(evaluation.false))
    index = np.minimum((np.clip(scores, 0, 1) * bins).astype(int), bins - 1)
    table, error = [], 0.0
    for b in range(bins):
        inside = index == b
        if inside.any():
            gap = abs(float(right[inside].mean()) - float(scores[inside].mean()))
            error += inside.mean() * gap
            table.append({"low": b / bins, "high": (b + 1) / bins, "count": int(inside.sum()),
                          "mean_score": round(float(scores[inside].mean()), 4),
                          "share_right": round(float(right[inside].mean()), 4)})
    return {"bins": table, "expected_calibration_error": round(error, 4)}


def _pairs(walls: list, kept: list[Detection], objects: list[TruthObject], *, same_type: bool) -> list[Pair]:
    """Detections and truth objects within `MATCH_DISTANCE_M` in the wall plane, closest first, each once."""
    frames = {w["id"]: w for w in walls}
    candidates = []
    for i, obj in enumerate(objects):
        for j, det in enumerate(kept):
            if same_type and det.type != obj.type:
                continue
            wall = frames.get(det.wall) if det.wall is not None else None
            if wall is None and obj.normal is not None:
                wall = {"normal": obj.normal}
            offset = in_plane(np.subtract(det.center, obj.center), wall)
            distance = float(np.linalg.norm(offset))
            if distance <= MATCH_DISTANCE_M:
                d1 = float(WallFrame.from_wall(wall).to_wall_offset(offset)[0]) if wall and "u" in wall else float(
                    np.linalg.norm(offset[:2]))
                candidates.append((distance, i, j, d1, float(offset[2])))
    used_truth, used_detection, pairs = set(), set(), []
    for distance, i, j, d1, d2 in sorted(candidates):
        if i in used_truth or j in used_detection:
            continue
        used_truth.add(i)
        used_detection.add(j)
        pairs.append(Pair(objects[i], kept[j], distance * 1000, d1 * 1000, d2 * 1000))
    return pairs
