"""Evaluation of the wall faces of a building against its truth (issue 11's targets).

A found face *matches* a truth face when they face the same way within 10°, lie within 10 cm of each other
and overlap along the wall and in height by at least half the shorter one (each face used once, largest overlap first).
A match is *right* within the tolerances of a survey: normals within 0.5°, planes within 5 mm (at the truth
face's centre), and both ends and both heights within 3 cm. Storey and room ids are the pipeline's own, so
they are mapped one-to-one onto the truth's by the faces they share (most shared faces first); a face's
storey or room is right when its id maps to its truth face's. Found faces that match no truth face are
*spurious*; truth faces narrower than `min_width_m` need not be found but are not spurious when found.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from pipeline.geometry import WallFrame

PAIR_ANGLE_DEG = 10.0
PAIR_DISTANCE_M = 0.1
ANGLE_DEG = 0.5
PLANE_MM = 5.0
EXTENT_MM = 30.0


@dataclass(frozen=True)
class FaceMatch:
    truth: dict
    found: dict
    angle_deg: float
    plane_mm: float
    extent_mm: float
    """The largest error of the four edges (left, right, bottom, top), along the truth face."""
    storey_right: bool
    room_right: bool

    @property
    def within(self) -> bool:
        return self.angle_deg <= ANGLE_DEG and self.plane_mm <= PLANE_MM and self.extent_mm <= EXTENT_MM


@dataclass
class FaceEvaluation:
    matches: list[FaceMatch]
    missed: list[dict]
    spurious: list[dict]
    required: int
    """Truth faces at least `min_width_m` wide."""
    min_width_m: float
    thickness_errors_mm: list[float] = field(default_factory=list)

    def summary(self) -> dict:
        wide = [m for m in self.matches if m.truth["width"] >= self.min_width_m]
        right = [m for m in wide if m.within]
        placed = [m for m in right if m.storey_right and m.room_right]
        return {
            "required": self.required, "found_within_tolerance": len(right), "with_storey_and_room": len(placed),
            "recall": round(len(placed) / self.required, 4) if self.required else 1.0,
            "spurious": len(self.spurious),
            "median_angle_deg": _median(m.angle_deg for m in wide),
            "median_plane_mm": _median(m.plane_mm for m in wide),
            "median_extent_mm": _median(m.extent_mm for m in wide),
            "median_thickness_error_mm": _median(self.thickness_errors_mm),
            "missed": sorted(f["id"] for f in self.missed if f["width"] >= self.min_width_m),
            "outside_tolerance": sorted(m.truth["id"] for m in wide if not m.within),
            "wrong_place": sorted(m.truth["id"] for m in right if not (m.storey_right and m.room_right)),
        }


def evaluate_faces(found: Sequence[dict], truth: Sequence[dict], *, min_width_m: float = 1.0) -> FaceEvaluation:
    """Compare found wall faces (detections-file walls) with truth faces (`walls_truth.json` `faces`).

    Both are dicts with `id`, `origin`, `u`, `normal`, `width`, `height` (world metres), and `storey`,
    `room`, `thickness` when known; truth faces also name their physical `wall`.
    """
    candidates = []
    for i, t in enumerate(truth):
        for j, f in enumerate(found):
            overlap = _pairable(t, f)
            if overlap is not None:
                candidates.append((-overlap, i, j))
    used_truth, used_found, pairs = set(), set(), []
    for _, i, j in sorted(candidates):
        if i not in used_truth and j not in used_found:
            used_truth.add(i)
            used_found.add(j)
            pairs.append((truth[i], found[j]))
    storeys = _one_to_one((f.get("storey"), t.get("storey")) for t, f in pairs)
    rooms = _one_to_one((f.get("room"), t.get("room")) for t, f in pairs)
    matches = [_judge(t, f, storeys, rooms) for t, f in pairs]
    return FaceEvaluation(
        matches, [t for i, t in enumerate(truth) if i not in used_truth],
        [f for j, f in enumerate(found) if j not in used_found],
        sum(1 for t in truth if t["width"] >= min_width_m), min_width_m, _thickness_errors(pairs))


def _pairable(truth: dict, found: dict) -> float | None:
    """The overlap along the wall (metres) when the two faces can be the same, else None."""
    t, f = WallFrame.from_wall(truth), WallFrame.from_wall(found)
    if float(t.normal @ f.normal) < np.cos(np.deg2rad(PAIR_ANGLE_DEG)):
        return None
    middle = t.to_world(truth["width"] / 2, truth["height"] / 2)
    if abs(float(f.depth_of(middle[None])[0])) > PAIR_DISTANCE_M:
        return None
    bottom, top = float(truth["origin"][2]), float(truth["origin"][2]) + truth["height"]
    low, high = float(found["origin"][2]), float(found["origin"][2]) + found["height"]
    if min(top, high) - max(bottom, low) < 0.5 * min(truth["height"], found["height"]):
        return None  # the same plane on another storey
    start, stop = _ends(found, t)
    overlap = min(stop, truth["width"]) - max(start, 0.0)
    return overlap if overlap >= 0.5 * min(truth["width"], found["width"]) else None


def _ends(found: dict, frame: WallFrame) -> tuple[float, float]:
    """Where a found face begins and ends along a truth face's `u`."""
    f = WallFrame.from_wall(found)
    corners = f.to_world(np.array([0.0, found["width"]]), np.array([0.0, 0.0]))
    along = frame.to_wall(corners)[0]
    return float(along.min()), float(along.max())


def _judge(truth: dict, found: dict, storeys: dict, rooms: dict) -> FaceMatch:
    t, f = WallFrame.from_wall(truth), WallFrame.from_wall(found)
    angle = float(np.degrees(np.arccos(np.clip(t.normal @ f.normal, -1.0, 1.0))))
    middle = t.to_world(truth["width"] / 2, truth["height"] / 2)
    plane = abs(float(f.depth_of(middle[None])[0])) * 1000
    start, stop = _ends(found, t)
    bottom = float(found["origin"][2]) - float(truth["origin"][2])
    top = bottom + float(found["height"]) - float(truth["height"])
    extent = max(abs(start), abs(stop - truth["width"]), abs(bottom), abs(top)) * 1000
    storey_right = truth.get("storey") is None or storeys.get(found.get("storey")) == truth.get("storey")
    room_right = truth.get("room") is None or rooms.get(found.get("room")) == truth.get("room")
    return FaceMatch(truth, found, angle, plane, extent, storey_right, room_right)


def _one_to_one(pairs: Iterable[tuple[str | None, str | None]]) -> dict[str | None, str | None]:
    """Found id → truth id, one-to-one, the ids that share the most faces first."""
    counts: dict[tuple[str | None, str | None], int] = {}
    for pair in pairs:
        counts[pair] = counts.get(pair, 0) + 1
    mapping: dict[str | None, str | None] = {}
    taken: set[str | None] = set()
    for (mine, theirs), _ in sorted(counts.items(), key=lambda item: (-item[1], str(item[0]))):
        if mine is not None and mine not in mapping and theirs not in taken:
            mapping[mine] = theirs
            taken.add(theirs)
    return mapping


def _thickness_errors(pairs: list[tuple[dict, dict]]) -> list[float]:
    """Per found face with a measured thickness whose truth face has one: |error| in mm."""
    return [abs(float(f["thickness"]) - float(t["thickness"])) * 1000 for t, f in pairs
            if f.get("thickness") is not None and t.get("thickness") is not None]


def _median(values: Iterable[float]) -> float | None:
    values = list(values)
    return round(float(np.median(values)), 2) if values else None
