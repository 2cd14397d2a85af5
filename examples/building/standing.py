"""Free-standing objects of the examples (issue 15, part 3): a bin, a fire extinguisher on its stand and a
radiator on feet, stood on the floor near walls, some turned away from the wall, from their own random stream
(so the rest of a seed's corridor or building is what it was without them); the furniture already there
(cabinets, shelves, desks) is free-standing too and listed with them.

Each object is simple meshes in its own frame (x along its front, y out of its front, z up from the floor),
turned by its yaw; its truth is its upright box (DESIGN.md §4.4's `box`, §4.5 extended with `"wall": null`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

Part = tuple[str, tuple[float, ...], tuple[float, float, float]]
"""("box", (x0, y0, z0, x1, y1, z1)) or ("cylinder", (x, y, radius, z0, z1)), metres in the object's frame,
with its RGB colour."""


@dataclass(frozen=True)
class StandingModel:
    name: str
    size: tuple[float, float, float]
    """Width (along its front), height, depth; metres (a library entry's `size_mm` / 1000)."""
    ifc_class: str
    predefined_type: str
    parts: tuple[Part, ...]
    """Its meshes; together they fill x ∈ ±width/2, y ∈ [−depth/2, depth/2], z ∈ [0, height]."""
    round: bool = False
    """A cylinder: its yaw means nothing."""

    @property
    def colour(self) -> tuple[float, float, float]:
        """The colour of its largest part (what most of its points show)."""
        return max(self.parts, key=_part_area)[2]


def _part_area(part: Part) -> float:
    kind, p, _ = part
    if kind == "cylinder":
        return 2 * math.pi * p[2] * (p[4] - p[3]) + math.pi * p[2] ** 2
    dx, dy, dz = p[3] - p[0], p[4] - p[1], p[5] - p[2]
    return 2 * (dx * dz + dy * dz + dx * dy)


BIN = StandingModel("bin", (0.32, 0.45, 0.32), "IfcFurniture", "USERDEFINED",
                    (("cylinder", (0.0, 0.0, 0.16, 0.0, 0.45), (70.0, 96.0, 82.0)),), round=True)
EXTINGUISHER_STAND = StandingModel(
    "extinguisher_stand", (0.34, 0.77, 0.28), "IfcFireSuppressionTerminal", "USERDEFINED",
    (("box", (-0.17, -0.14, 0.0, 0.17, 0.14, 0.02), (45.0, 45.0, 48.0)),
     ("box", (-0.15, -0.14, 0.02, 0.15, -0.12, 0.77), (196.0, 36.0, 34.0)),
     ("cylinder", (0.0, 0.0, 0.08, 0.02, 0.55), (206.0, 30.0, 30.0))))
RADIATOR_ON_FEET = StandingModel(
    "radiator_on_feet", (0.8, 0.62, 0.2), "IfcSpaceHeater", "RADIATOR",
    (("box", (-0.4, 0.02, 0.12, 0.4, 0.1, 0.62), (238.0, 238.0, 234.0)),
     ("box", (-0.36, -0.1, 0.0, -0.31, 0.1, 0.12), (120.0, 120.0, 122.0)),
     ("box", (0.31, -0.1, 0.0, 0.36, 0.1, 0.12), (120.0, 120.0, 122.0))))
PLACED_MODELS = (BIN, EXTINGUISHER_STAND, RADIATOR_ON_FEET)
"""What the examples stand on their floors."""

FURNITURE_ENTRIES = {  # the furniture's library entries: nominal sizes (width, height, depth), colour, class
    "cabinet": ((1.0, 1.05, 0.45), (95.0, 100.0, 108.0), "IfcFurniture", "FILECABINET"),
    "shelf": ((1.0, 1.9, 0.35), (176.0, 146.0, 108.0), "IfcFurniture", "SHELF"),
    "desk": ((1.4, 0.74, 0.7), (212.0, 206.0, 196.0), "IfcFurniture", "DESK"),
}
"""The houses' cabinets, shelves and desks vary in width and height; one entry each, recognised within the
size tolerance (and by colour)."""


StandingKind = tuple[str, tuple[float, float, float], tuple[float, float, float], str, str]
"""A free-standing kind as a library entry sees it: name, size (width, height, depth) in metres, colour, IFC
class, predefined type."""


def standing_kinds() -> list[StandingKind]:
    """Every free-standing kind of the examples, placed models and furniture."""
    kinds = [(m.name, m.size, m.colour, m.ifc_class, m.predefined_type) for m in PLACED_MODELS]
    return kinds + [(name, size, colour, ifc, predefined) for name, (size, colour, ifc, predefined)
                    in FURNITURE_ENTRIES.items()]


@dataclass(frozen=True)
class Standing:
    """One object on a floor: its model and its upright box."""

    name: str
    center: tuple[float, float, float]
    """World metres, the box's centre."""
    size: tuple[float, float, float]
    """Along the box's x (its front), y and Z, metres."""
    yaw_deg: float
    round: bool = False
    storey: str | None = None
    room: str | None = None

    def truth(self, number: int, shift: np.ndarray) -> dict:
        """This object as number `number` of a truth file: no wall, its box (world metres, `shift` added)."""
        center = [round(float(c), 6) for c in np.asarray(self.center) + shift]
        record: dict = {"id": f"f{number:03d}", "type": self.name, "center": center, "wall": None,
                        "size": [self.size[0], self.size[2], self.size[1]],
                        "box": {"center": center, "size": list(self.size), "yaw_deg": round(self.yaw_deg, 3)}}
        if self.round:
            record["round"] = True
        for key in ("storey", "room"):
            if getattr(self, key) is not None:
                record[key] = getattr(self, key)
        return record


def placed(model: StandingModel, x: float, y: float, floor_z: float, yaw_deg: float, *, storey: str | None = None,
           room: str | None = None) -> Standing:
    """`model` standing with its centre at (x, y) on a floor at `floor_z`, its front turned by `yaw_deg`."""
    width, height, depth = model.size
    return Standing(model.name, (x, y, floor_z + height / 2), (width, depth, height), yaw_deg, model.round,
                    storey, room)


def furniture_standing(kind: str, low: np.ndarray, high: np.ndarray, *, storey: str | None = None,
                       room: str | None = None) -> Standing | None:
    """An axis-aligned piece of furniture as a free-standing object (None for what is not, a counter)."""
    if kind not in FURNITURE_ENTRIES:
        return None
    centre = (np.asarray(low) + np.asarray(high)) / 2
    size = np.asarray(high) - np.asarray(low)
    return Standing(kind, (float(centre[0]), float(centre[1]), float(centre[2])),
                    (float(size[0]), float(size[1]), float(size[2])), 0.0, storey=storey, room=room)


def footprint(thing: Standing, margin: float = 0.0) -> np.ndarray:
    """(4, 2) corners of the object's plan, grown by `margin` on every side."""
    yaw = math.radians(thing.yaw_deg)
    x, y = np.array([math.cos(yaw), math.sin(yaw)]), np.array([-math.sin(yaw), math.cos(yaw)])
    hx, hy = thing.size[0] / 2 + margin, thing.size[1] / 2 + margin
    centre = np.asarray(thing.center[:2])
    return np.array([centre + sx * hx * x + sy * hy * y for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))])


def overlaps(corners: np.ndarray, boxes: Sequence[tuple[np.ndarray, np.ndarray]]) -> bool:
    """Whether a footprint's bounds (4, 2) meet any of the axis-aligned boxes (low, high) in plan."""
    low, high = corners.min(axis=0), corners.max(axis=0)
    return any(high[0] > a[0] and low[0] < b[0] and high[1] > a[1] and low[1] < b[1] for a, b in boxes)


def model_of(name: str) -> StandingModel | None:
    """The placed model of that name (None for furniture, which the scenes draw as boxes already)."""
    return next((m for m in PLACED_MODELS if m.name == name), None)


def meshes(model: StandingModel, thing: Standing) -> list[tuple[np.ndarray, np.ndarray, tuple[float, float, float]]]:
    """The object's parts in the world: (vertices (n, 3), triangles (m, 3), RGB colour) each."""
    yaw = math.radians(thing.yaw_deg)
    turn = np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])
    base = np.array([thing.center[0], thing.center[1], thing.center[2] - thing.size[2] / 2])
    out = []
    for kind, p, colour in model.parts:
        vertices, triangles = _box(*p) if kind == "box" else _cylinder(*p)
        vertices[:, :2] = vertices[:, :2] @ turn.T
        out.append((vertices + base, triangles, colour))
    return out


def _box(x0: float, y0: float, z0: float, x1: float, y1: float, z1: float) -> tuple[np.ndarray, np.ndarray]:
    corners = np.array([[x0 if i & 1 == 0 else x1, y0 if i & 2 == 0 else y1, z0 if i & 4 == 0 else z1]
                        for i in range(8)], float)
    faces = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                      [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    return corners, faces


def _cylinder(x: float, y: float, radius: float, z0: float, z1: float) -> tuple[np.ndarray, np.ndarray]:
    sides = 32
    angles = np.linspace(0, 2 * np.pi, sides, endpoint=False)
    ring = np.column_stack([x + radius * np.cos(angles), y + radius * np.sin(angles)])
    vertices = np.concatenate([np.column_stack([ring, np.full(sides, z0)]), np.column_stack([ring, np.full(sides, z1)]),
                               [[x, y, z0], [x, y, z1]]])
    k = np.arange(sides)
    nxt = (k + 1) % sides
    sides_faces = np.concatenate([np.column_stack([k, nxt, sides + nxt]), np.column_stack([k, sides + nxt, sides + k])])
    caps = np.concatenate([np.column_stack([np.full(sides, 2 * sides), nxt, k]),
                           np.column_stack([np.full(sides, 2 * sides + 1), sides + k, sides + nxt])])
    return vertices, np.concatenate([sides_faces, caps])
