"""The building as a designer models it, from the example's truth: walls by their axis, slabs, spaces.

A design tool draws a wall as an axis line with a thickness; the scans see its faces. The truth
(`walls_truth.json`) lists each physical wall's faces, on one side (outer walls, seen from inside) or both
(partitions), and its thickness, so the axis is halfway between the two sides' planes, or half the
thickness behind the one side seen. Walls on one line meet halfway across the gap a cross wall leaves between
them, and an outer wall's free ends run on by its thickness, to the building's outer corners. Everything here is
in the example's (scan) coordinates; the writer moves it by the frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from scipy.spatial import ConvexHull

from pipeline.geometry import WallFrame
from pipeline.models import BuildingTruth, TruthFace

_Z = np.array([0.0, 0.0, 1.0])
GROUND_SLAB_M = 0.3
"""Depth of the slab on grade under the lowest storey, and of the roof slab over the highest."""


LEVEL_M = 0.01
"""Storeys whose floors are this close are on one level (the houses of a terrace)."""


@dataclass(frozen=True)
class DesignStorey:
    """A storey of the truth (of one building of a terrace), on one of the design's levels."""

    id: str
    level: int
    """Index of its level (an IfcBuildingStorey of the design), 0 for the lowest: storeys of several
    buildings at one height share a level, as they share a Revit level."""
    floor_z: float
    ceiling_z: float
    slab_m: float
    """Depth of its floor slab, whose top is the floor (the gap to the ceiling of the storey below it, or
    `GROUND_SLAB_M`)."""
    roof: bool
    """No storey stands on it: a roof slab covers it."""


@dataclass(frozen=True)
class DesignWall:
    """A physical wall drawn along its axis, floor to ceiling of its storey."""

    id: str
    storey: str
    faces: tuple[str, ...]
    start: np.ndarray
    """(3,) the axis's start at the storey's floor, metres."""
    direction: np.ndarray
    """(3,) unit, horizontal, along the axis."""
    length: float
    height: float
    thickness: float
    outer: bool
    normal: np.ndarray
    """(3,) unit, horizontal: the first face's normal (the axis plane's)."""


@dataclass(frozen=True)
class DesignRoom:
    id: str
    storey: str
    number: str
    """Revit's room number, e.g. "1.02" (a space's Name)."""
    long_name: str
    """E.g. "Office" (a space's LongName)."""
    kind: str
    polygon: np.ndarray
    """(k, 2) x, y counter-clockwise, metres."""


@dataclass
class DesignBuilding:
    storeys: list[DesignStorey]
    walls: list[DesignWall]
    rooms: list[DesignRoom]
    faces: dict[str, TruthFace]
    wall_of_face: dict[str, DesignWall] = field(default_factory=dict)

    def storey(self, storey_id: str) -> DesignStorey:
        return next(s for s in self.storeys if s.id == storey_id)

    def axis_distance(self, face_id: str, points: np.ndarray) -> np.ndarray:
        """Signed distance (...,) of `points` (..., 3) from the axis of the wall of `face_id`, along the face's
        normal (+ into the face's room)."""
        wall = self.wall_of_face[face_id]
        normal = np.asarray(self.faces[face_id].normal, float)
        return (np.asarray(points, float) - wall.start) @ normal

    def slab_outline(self, storey_id: str) -> np.ndarray:
        """(k, 2) counter-clockwise outline of a storey's rooms (their hull), metres."""
        points = np.concatenate([room.polygon for room in self.rooms if room.storey == storey_id])
        return points[ConvexHull(points).vertices]


def design_building(truth: BuildingTruth) -> DesignBuilding:
    """The storeys, axis-drawn walls and rooms of a building truth (see the module docstring)."""
    plans = {s.id: _bounds([r.polygon for r in truth.rooms if r.storey == s.id]) for s in truth.storeys}
    levels: list[float] = []
    for floor in sorted(s.floor_z for s in truth.storeys):
        if not levels or floor - levels[-1] > LEVEL_M:
            levels.append(floor)
    storeys = []
    for storey in sorted(truth.storeys, key=lambda s: (s.floor_z, s.id)):
        stacked = [s for s in truth.storeys if _overlap(plans[s.id], plans[storey.id])]
        below = [s.ceiling_z for s in stacked if s.floor_z < storey.floor_z - LEVEL_M]
        level = int(np.searchsorted(levels, storey.floor_z + LEVEL_M)) - 1
        slab = storey.floor_z - max(below) if below else GROUND_SLAB_M
        roof = not any(s.floor_z > storey.floor_z + LEVEL_M for s in stacked)
        storeys.append(DesignStorey(storey.id, level, storey.floor_z, storey.ceiling_z, slab, roof))
    faces = {face.id: face for face in truth.faces}
    building = DesignBuilding(storeys, [], [_room(room.id, room.storey, room.name, room.kind, room.polygon)
                                        for room in truth.rooms], faces)
    for body in truth.walls:
        sides = [faces[f] for f in body.faces]
        building.walls.append(_axis_wall(body.id, building.storey(body.storey), sides, body.thickness, body.outer))
    building.walls = _joined(building.walls)
    building.wall_of_face = {face: wall for wall in building.walls for face in wall.faces}
    return building


def _bounds(polygons: list[list[tuple[float, float]]]) -> np.ndarray | None:
    """(2, 2) low and high corner of the plan of `polygons`, None for none."""
    if not polygons:
        return None
    points = np.concatenate([np.asarray(polygon, float) for polygon in polygons])
    return np.array([points.min(axis=0), points.max(axis=0)])


def _overlap(first: np.ndarray | None, second: np.ndarray | None) -> bool:
    """The two plans overlap (one storey stands over the other); a storey without rooms overlaps none."""
    if first is None or second is None:
        return False
    return bool(np.all(first[0] < second[1]) and np.all(second[0] < first[1]))


def _room(room_id: str, storey: str, name: str, kind: str, polygon: list[tuple[float, float]]) -> DesignRoom:
    long_name, _, number = name.rpartition(" ")
    if not long_name:
        long_name, number = name, room_id
    return DesignRoom(room_id, storey, number, long_name, kind, np.asarray(polygon, float))


def _axis_wall(wall_id: str, storey: DesignStorey, faces: list[TruthFace], thickness: float,
               outer: bool) -> DesignWall:
    frames = [WallFrame.from_wall(face) for face in faces]
    normal, direction = frames[0].normal, frames[0].u
    offsets = np.array([frame.origin @ normal for frame in frames])
    front = np.array([frame.normal @ normal > 0 for frame in frames])
    if front.all() or not front.any():
        side = -1.0 if front.all() else 1.0  # the axis is behind the faces seen
        axis_offset = float(offsets.mean()) + side * thickness / 2
    else:
        axis_offset = float(offsets[front].mean() + offsets[~front].mean()) / 2
    ends = []
    for face, frame in zip(faces, frames):
        along = float(frame.origin @ direction)
        ends += [along, along + face.width * float(frame.u @ direction)]
    first, last = min(ends), max(ends)
    start = first * direction + axis_offset * normal
    start[2] = storey.floor_z
    return DesignWall(wall_id, storey.id, tuple(face.id for face in faces), start, direction, last - first,
                      storey.ceiling_z - storey.floor_z, thickness, outer, normal)


def _joined(walls: list[DesignWall]) -> list[DesignWall]:
    """The walls with their ends moved: collinear walls meet halfway across a gap narrower than twice their
    thickness (a cross wall's), and an outer wall's other ends run on by its thickness."""
    lines: dict[tuple[str, float, float], list[int]] = {}
    for k, wall in enumerate(walls):
        along = _canonical(wall.direction)
        key = (wall.storey, round(float(np.arctan2(along[1], along[0])), 4),
               round(float(wall.start @ np.cross(_Z, along)), 3))
        lines.setdefault(key, []).append(k)
    joined = list(walls)
    for members in lines.values():
        along = _canonical(walls[members[0]].direction)
        spans = sorted((_span(walls[k], along), k) for k in members)
        ends = [[low, high] for (low, high), _ in spans]
        met = [[False, False] for _ in spans]
        for i in range(len(spans) - 1):
            gap = ends[i + 1][0] - ends[i][1]
            if -1e-9 <= gap <= 2 * max(walls[spans[i][1]].thickness, walls[spans[i + 1][1]].thickness):
                ends[i][1] = ends[i + 1][0] = ends[i][1] + gap / 2
                met[i][1] = met[i + 1][0] = True
        for (_, k), (inner_low, inner_high), (low_met, high_met) in zip(spans, ends, met):
            wall = walls[k]
            reach = wall.thickness if wall.outer else 0.0
            low, high = inner_low - (0.0 if low_met else reach), inner_high + (0.0 if high_met else reach)
            first = low if wall.direction @ along > 0 else high
            start = wall.start + (first - float(wall.start @ along)) * along
            joined[k] = replace(wall, start=start, length=high - low)
    return joined


def _canonical(direction: np.ndarray) -> np.ndarray:
    """`direction` or its opposite, whichever points to +x (or +y when along y): one direction per line."""
    flip = direction[0] < -1e-9 or (abs(direction[0]) <= 1e-9 and direction[1] < 0)
    return -direction if flip else direction


def _span(wall: DesignWall, along: np.ndarray) -> tuple[float, float]:
    ends = sorted([float(wall.start @ along), float((wall.start + wall.direction * wall.length) @ along)])
    return ends[0], ends[1]
