"""The spatial structure of a survey as IFC wants it: storeys, the rooms in them, and physical walls.

A detections file lists wall *faces* (DESIGN.md §4.4). Faces carry their `storey` and `room` when the
building segmentation found them, and a partition seen from both rooms is two faces linked by `partner`
(with the measured `thickness`): IFC models the wall once, so linked faces are grouped into one physical
wall here. Faces without a storey belong to one unnamed storey, as a single room's walls always did.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import ConvexHull, QhullError

DEFAULT_THICKNESS_M = 0.1
"""A face seen from one side only: its wall's thickness is unknown; this is what the body is drawn with."""


@dataclass(frozen=True)
class PhysicalWall:
    """One wall of the building: the faces that are its sides, the first one placing it."""

    faces: tuple[dict, ...]
    length: float
    """Along the first face's `u`, covering every face."""
    start: float
    """Where it begins along the first face's `u`, from that face's origin (≤ 0 when another face reaches
    further left)."""
    thickness: float
    measured: bool
    """False when no second face was seen and the thickness is `DEFAULT_THICKNESS_M`."""

    @property
    def id(self) -> str:
        return "+".join(face["id"] for face in self.faces)

    @property
    def placing(self) -> dict:
        return self.faces[0]


@dataclass
class StoreyPlan:
    id: str | None
    """None: the faces had no storey (a single room or corridor)."""
    elevation: float
    """World metres: the lowest bottom of its faces."""
    rooms: dict[str, list[dict]] = field(default_factory=dict)
    """Room id → its faces."""
    walls: list[PhysicalWall] = field(default_factory=list)
    building: str | None = None
    """The building it is in when the survey holds several (its faces' `building`), else None."""


def plan_storeys(walls: Sequence[dict]) -> list[StoreyPlan]:
    """The storeys of `walls` bottom-up, each with its rooms and physical walls."""
    by_storey: dict[str | None, list[dict]] = {}
    for wall in walls:
        by_storey.setdefault(wall.get("storey"), []).append(wall)
    plans = []
    for storey, faces in by_storey.items():
        plan = StoreyPlan(storey, min(float(face["origin"][2]) for face in faces), building=faces[0].get("building"))
        for face in faces:
            if face.get("room") is not None:
                plan.rooms.setdefault(face["room"], []).append(face)
        plan.walls = physical_walls(faces)
        plans.append(plan)
    return sorted(plans, key=lambda plan: (plan.elevation, plan.id or ""))


def physical_walls(faces: Sequence[dict]) -> list[PhysicalWall]:
    """Faces linked by `partner` (in either direction, transitively) become one wall each."""
    index = {face["id"]: k for k, face in enumerate(faces)}
    parent = list(range(len(faces)))

    def root(k: int) -> int:
        while parent[k] != k:
            parent[k] = parent[parent[k]]
            k = parent[k]
        return k

    for k, face in enumerate(faces):
        other = index.get(face.get("partner") or "")
        if other is not None:
            parent[root(k)] = root(other)
    groups: dict[int, list[dict]] = {}
    for k, face in enumerate(faces):
        groups.setdefault(root(k), []).append(face)
    return [_physical(group) for group in groups.values()]


def _physical(faces: list[dict]) -> PhysicalWall:
    faces = sorted(faces, key=lambda face: face["id"])
    first = faces[0]
    origin, u = np.asarray(first["origin"], float), np.asarray(first["u"], float)
    ends = []
    for face in faces:
        start = float((np.asarray(face["origin"], float) - origin) @ u)
        stop = start + float(face["width"]) * float(np.asarray(face["u"], float) @ u)
        ends += [start, stop]
    thicknesses = [float(face["thickness"]) for face in faces if face.get("thickness")]
    measured = len(faces) > 1 and bool(thicknesses)
    thickness = float(np.median(thicknesses)) if measured else DEFAULT_THICKNESS_M
    return PhysicalWall(tuple(faces), max(ends) - min(ends), min(ends), thickness, measured)


def room_footprint(faces: Sequence[dict]) -> np.ndarray | None:
    """(k, 2) world x, y of the room's outline, counter-clockwise: the hull of its faces' bottom edges.

    None when the faces do not span an area (a room seen on one wall only).
    """
    ends = []
    for face in faces:
        origin, u = np.asarray(face["origin"], float), np.asarray(face["u"], float)
        ends += [origin[:2], (origin + u * float(face["width"]))[:2]]
    points = np.unique(np.round(np.array(ends), 4), axis=0)
    if len(points) < 3:
        return None
    try:
        hull = ConvexHull(points)
    except QhullError:  # collinear: faces of one straight wall
        return None
    return points[hull.vertices]  # scipy gives 2-D hull vertices counter-clockwise
