"""The floor plan of a two-storey building drawn by seed: rooms off a corridor, walls with thickness, the faces
each room sees, doors, windows, and a straight stair in a stairwell open between the storeys.

Plan coordinates: x along the footprint, y across it, metres, Z up; the outer walls' inner faces are x = 0,
x = length, y = 0 and y = depth on both storeys. A face is the part of a wall one room sees, in the frame of
DESIGN.md §3 (a `LayoutWall`), so a partition between two rooms is two faces a wall's thickness apart.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from examples.building.layout import LayoutWall, Opening

RoomKind = Literal["office", "meeting", "storage", "kitchen", "bathroom", "corridor", "stair"]
Box = tuple[np.ndarray, np.ndarray]
"""An axis-aligned box: (min corner, max corner), world metres."""

LEAF_THICKNESS = 0.04
DOOR_HEIGHT = 2.05
MIN_ROOM_WIDTH = 2.6
PAINTS = ((232.0, 229.0, 220.0), (214.0, 226.0, 236.0), (236.0, 224.0, 196.0), (208.0, 228.0, 206.0),
          (238.0, 214.0, 208.0), (222.0, 218.0, 236.0), (200.0, 204.0, 206.0), (244.0, 240.0, 226.0))
"""Wall paints the rooms are finished in (RGB): off-white, pale blue, cream, sage, blush, lilac, grey, ivory."""


@dataclass(frozen=True)
class Storey:
    id: str
    name: str
    floor_z: float
    ceiling_z: float

    @property
    def height(self) -> float:
        return self.ceiling_z - self.floor_z


@dataclass(frozen=True)
class Room:
    id: str
    storey: str
    name: str
    kind: RoomKind
    x0: float
    y0: float
    x1: float
    y1: float
    paint: tuple[float, float, float]
    """Wall paint, RGB 0–255."""

    @property
    def area(self) -> float:
        return (self.x1 - self.x0) * (self.y1 - self.y0)

    @property
    def polygon(self) -> list[tuple[float, float]]:
        """Counter-clockwise seen from above."""
        return [(self.x0, self.y0), (self.x1, self.y0), (self.x1, self.y1), (self.x0, self.y1)]


@dataclass(frozen=True)
class Wall:
    """A physical wall: a slab of `thickness` around a centre line running along `axis`."""

    id: str
    storey: str
    axis: Literal["x", "y"]
    """The horizontal direction the wall runs in."""
    centre: float
    """The centre line's coordinate across `axis` (y for an `x` wall), metres."""
    a0: float
    a1: float
    """Extent along `axis`, metres."""
    thickness: float
    outer: bool


@dataclass(frozen=True, eq=False, kw_only=True)
class Face(LayoutWall):
    """One room's side of a wall: its frame spans the room's side from corner to corner, floor to ceiling."""

    wall: str
    room: str
    storey: str
    thickness: float


@dataclass(frozen=True)
class Door:
    wall: str
    storey: str
    a0: float
    a1: float
    """Extent along the wall's axis, metres."""
    open: bool
    rooms: tuple[str, ...]
    """The rooms it joins (one for a door in an outer wall)."""


@dataclass(frozen=True)
class Stair:
    """A straight flight against the north wall of the stairwell, rising toward −x from `x_bottom` to `x_top`."""

    room_ids: tuple[str, str]
    """The stairwell on the lower and on the upper storey."""
    x_top: float
    x_bottom: float
    y0: float
    y1: float
    risers: int
    riser: float
    going: float
    steps: list[Box]
    railing: list[Box]

    @property
    def void(self) -> tuple[float, float, float, float]:
        """(x0, y0, x1, y1) of the hole through the upper floor over the flight."""
        return self.x_top, self.y0, self.x_bottom, self.y1


@dataclass
class Plan:
    length: float
    depth: float
    outer_thickness: float
    partition_thickness: float
    storeys: list[Storey]
    rooms: list[Room]
    walls: list[Wall]
    faces: list[Face]
    openings: dict[str, list[Opening]]
    """Per face id, in the face's frame."""
    doors: list[Door]
    stair: Stair
    open_leaves: list[tuple[Box, str]]
    """Leaves of open doors swung into a room: (box, room id)."""

    def storey(self, storey_id: str) -> Storey:
        return next(s for s in self.storeys if s.id == storey_id)

    def room(self, room_id: str) -> Room:
        return next(r for r in self.rooms if r.id == room_id)

    def face(self, face_id: str) -> Face:
        return next(f for f in self.faces if f.id == face_id)

    def wall(self, wall_id: str) -> Wall:
        return next(w for w in self.walls if w.id == wall_id)


def make_plan(seed: int, *, id_prefix: str = "") -> Plan:
    """The plan of `seed`: footprint, storey heights, room split, doors, windows and stair all vary with it.
    `id_prefix` starts every storey's id and so every room, wall and face id (a terrace's "H2-S1-R3-F2")."""
    rng = np.random.default_rng(seed)
    length, depth = float(rng.uniform(12.0, 16.0)), float(rng.uniform(8.0, 10.0))
    outer, partition = float(rng.uniform(0.25, 0.35)), float(rng.uniform(0.10, 0.15))
    lower_height = float(rng.uniform(2.5, 2.9))
    slab = float(rng.uniform(0.24, 0.27))
    upper_height = float(rng.uniform(2.5, 2.9))
    storeys = [Storey(f"{id_prefix}S1", "Ground floor", 0.0, lower_height),
               Storey(f"{id_prefix}S2", "First floor", lower_height + slab, lower_height + slab + upper_height)]
    corridor_width = float(rng.uniform(1.5, 1.9))
    bands = depth - corridor_width - 2 * partition
    north_depth = float(rng.uniform(2.8, bands - 2.8))
    south_y1 = bands - north_depth
    corridor_y = (south_y1 + partition, south_y1 + partition + corridor_width)
    north_y0 = corridor_y[1] + partition
    stair = _stair(rng, storeys, depth)
    stair_x1 = stair.x_bottom + float(rng.uniform(1.0, 1.4))

    rooms: list[Room] = []
    walls: list[Wall] = []
    for level, storey in enumerate(storeys, start=1):
        sid = storey.id
        around = (-outer, length + outer), (-outer, depth + outer)
        runs: list[tuple[Literal["x", "y"], float, float, float, float, bool]] = [
            ("x", -outer / 2, *around[0], outer, True), ("y", length + outer / 2, *around[1], outer, True),
            ("x", depth + outer / 2, *around[0], outer, True), ("y", -outer / 2, *around[1], outer, True),
            ("x", south_y1 + partition / 2, 0.0, length, partition, False),
            ("x", corridor_y[1] + partition / 2, 0.0, length, partition, False),
        ]
        south = _split(0.0, length, int(rng.integers(3, 5)), partition, rng)
        north_count = 2 if length - stair_x1 - partition >= 2 * MIN_ROOM_WIDTH + partition else 1
        north = _split(stair_x1 + partition, length, north_count, partition, rng)
        for band, (y0, y1) in ((south, (0.0, south_y1)), ([(0.0, stair_x1), *north], (north_y0, depth))):
            runs += [("y", (left[1] + right[0]) / 2, y0, y1, partition, False) for left, right in zip(band, band[1:])]
        walls += [Wall(f"{sid}-W{k + 1}", sid, axis, centre, a0, a1, thickness, is_outer)
                  for k, (axis, centre, a0, a1, thickness, is_outer) in enumerate(runs)]
        boxes = [(x0, 0.0, x1, south_y1) for x0, x1 in south] + [(x0, north_y0, x1, depth) for x0, x1 in north]
        kinds: list[RoomKind] = _room_kinds([(x1 - x0) * (y1 - y0) for x0, y0, x1, y1 in boxes], level)
        named = [*zip(kinds, boxes), ("corridor", (0.0, corridor_y[0], length, corridor_y[1])),
                 ("stair", (0.0, north_y0, stair_x1, depth))]
        for k, (kind, (x0, y0, x1, y1)) in enumerate(named):
            name = f"{kind.capitalize()} {level}.{k + 1:02d}"
            rooms.append(Room(f"{sid}-R{k + 1}", sid, name, kind, x0, y0, x1, y1, _paint(rng, kind)))
    faces = [face for room in rooms for face in _faces(room, storeys, walls)]
    lower, upper = (r.id for r in rooms if r.kind == "stair")
    stair = dataclasses.replace(stair, room_ids=(lower, upper), railing=_railing(stair, storeys[1]))
    plan = Plan(length, depth, outer, partition, storeys, rooms, walls, faces, openings={f.id: [] for f in faces},
                doors=[], stair=stair, open_leaves=[])
    _add_doors(plan, rng)
    _add_windows(plan, rng)
    return plan


def _stair(rng: np.random.Generator, storeys: list[Storey], depth: float) -> Stair:
    """Risers of ~18 cm up to the upper floor, treads of 25–28 cm, a landing of 1.0–1.3 m at the top."""
    rise = storeys[1].floor_z - storeys[0].floor_z
    risers = math.ceil(rise / 0.185)
    riser, going = rise / risers, float(rng.uniform(0.25, 0.28))
    width, x_top = float(rng.uniform(1.0, 1.2)), float(rng.uniform(1.0, 1.3))
    x_bottom = x_top + (risers - 1) * going
    y0 = depth - width
    steps = [(np.array([x_bottom - (k + 1) * going, y0, 0.0]), np.array([x_bottom - k * going, depth, (k + 1) * riser]))
             for k in range(risers - 1)]
    return Stair(("", ""), x_top, x_bottom, y0, depth, risers, riser, going, steps, [])


def _railing(stair: Stair, upper: Storey) -> list[Box]:
    """Posts, a mid rail and a handrail on the upper floor along the void's open long side and its lower end."""
    z = upper.floor_z
    x0, y0, x1, y1 = stair.void
    parts: list[Box] = []
    for height in ((0.45, 0.48), (0.95, 1.0)):
        parts.append((np.array([x0, y0 - 0.05, z + height[0]]), np.array([x1 + 0.05, y0, z + height[1]])))
        parts.append((np.array([x1, y0, z + height[0]]), np.array([x1 + 0.05, y1, z + height[1]])))
    posts = [(x, y0 - 0.045) for x in np.linspace(x0 + 0.02, x1, max(2, math.ceil((x1 - x0) / 1.2) + 1))]
    posts += [(x1 + 0.005, y) for y in np.linspace(y0 + 0.6, y1 - 0.05, 2)]
    parts += [(np.array([x, y, z]), np.array([x + 0.04, y + 0.04, z + 0.95])) for x, y in posts]
    return parts


def _split(start: float, end: float, count: int, thickness: float,
           rng: np.random.Generator) -> list[tuple[float, float]]:
    """`count` rooms of random widths (at least MIN_ROOM_WIDTH) between `start` and `end`, partitions between."""
    free = end - start - (count - 1) * thickness - count * MIN_ROOM_WIDTH
    assert free > 0, (start, end, count)
    widths = MIN_ROOM_WIDTH + free * rng.dirichlet(np.full(count, 3.0))
    intervals, left = [], start
    for width in widths:
        intervals.append((left, left + float(width)))
        left += float(width) + thickness
    intervals[-1] = (intervals[-1][0], end)
    return intervals


def _room_kinds(areas: list[float], level: int) -> list[RoomKind]:
    """The smallest room is a bathroom; on the ground floor the next is a kitchen, upstairs a store; the
    largest a meeting room; the rest offices."""
    order = np.argsort(areas, kind="stable")
    kinds: list[RoomKind] = ["office"] * len(areas)
    kinds[order[-1]] = "meeting"
    kinds[order[0]] = "bathroom"
    kinds[order[1]] = "kitchen" if level == 1 else "storage"
    return kinds


def _paint(rng: np.random.Generator, kind: RoomKind) -> tuple[float, float, float]:
    base = {"corridor": (226.0, 224.0, 218.0), "stair": (236.0, 236.0, 232.0)}.get(kind)
    colour = np.array(base if base is not None else PAINTS[int(rng.integers(len(PAINTS)))]) + rng.uniform(-6, 6, 3)
    return (float(colour[0]), float(colour[1]), float(colour[2]))


def _faces(room: Room, storeys: list[Storey], walls: list[Wall]) -> list[Face]:
    """The room's four sides (south, east, north, west), each on the wall that bounds it."""
    storey = next(s for s in storeys if s.id == room.storey)
    z = np.array([0.0, 0.0, 1.0])
    sides: list[tuple[tuple[float, float], tuple[float, float], float, Literal["x", "y"], float, tuple[float, float]]]
    sides = [((0.0, 1.0), (room.x1, room.y0), room.x1 - room.x0, "x", room.y0, (room.x0, room.x1)),
             ((-1.0, 0.0), (room.x1, room.y1), room.y1 - room.y0, "y", room.x1, (room.y0, room.y1)),
             ((0.0, -1.0), (room.x0, room.y1), room.x1 - room.x0, "x", room.y1, (room.x0, room.x1)),
             ((1.0, 0.0), (room.x0, room.y0), room.y1 - room.y0, "y", room.x0, (room.y0, room.y1))]
    faces = []
    for k, (direction, corner, width, axis, plane, (lo, hi)) in enumerate(sides):
        sign = direction[0] + direction[1]
        wall = next(w for w in walls if w.storey == room.storey and w.axis == axis
                    and abs(w.centre - (plane - sign * w.thickness / 2)) < 1e-9
                    and w.a0 <= lo + 1e-9 and hi <= w.a1 + 1e-9)
        normal = np.array([direction[0], direction[1], 0.0])
        faces.append(Face(np.array([corner[0], corner[1], storey.floor_z]), np.cross(z, normal), z, normal,
                          id=f"{room.id}-F{k + 1}", width=width, height=storey.height, wall=wall.id, room=room.id,
                          storey=room.storey, thickness=wall.thickness))
    return faces


def _along(face: Face, wall: Wall, a: float) -> float:
    """The face's `u` at the point `a` along its wall's axis."""
    axis = 0 if wall.axis == "x" else 1
    return float((a - face.origin[axis]) * face.u[axis])


def _add_door(plan: Plan, door: Door, rng: np.random.Generator) -> None:
    """Cut the door through every face of its wall; a closed leaf sits a few cm behind the first room's face,
    an open one stands swung into the first room."""
    wall = plan.wall(door.wall)
    storey = plan.storey(door.storey)
    recess = float(rng.uniform(0.02, 0.05))
    first = True
    for room_id in door.rooms:
        face = next(f for f in plan.faces if f.wall == wall.id and f.room == room_id)
        u0, u1 = sorted((_along(face, wall, door.a0), _along(face, wall, door.a1)))
        if door.open:
            hole = Opening("door", u0, 0.0, u1, DOOR_HEIGHT, reveal=wall.thickness if first else 0.0, leaf=False)
        else:
            depth = recess if first else wall.thickness - recess - LEAF_THICKNESS
            hole = Opening("door", u0, 0.0, u1, DOOR_HEIGHT, recess=depth)
        plan.openings[face.id].append(hole)
        first = False
    if door.open:
        face = next(f for f in plan.faces if f.wall == wall.id and f.room == door.rooms[0])
        hinge = door.a0 if rng.random() < 0.5 else door.a1 - LEAF_THICKNESS
        plane = face.origin[1] if wall.axis == "x" else face.origin[0]
        across = sorted((plane, plane + (door.a1 - door.a0) * (face.normal[1] + face.normal[0])))
        low = [hinge, across[0]] if wall.axis == "x" else [across[0], hinge]
        high = [hinge + LEAF_THICKNESS, across[1]] if wall.axis == "x" else [across[1], hinge + LEAF_THICKNESS]
        leaf = (np.array([*low, storey.floor_z]), np.array([*high, storey.floor_z + DOOR_HEIGHT - 0.01]))
        plan.open_leaves.append((leaf, door.rooms[0]))
    plan.doors.append(door)


def _add_doors(plan: Plan, rng: np.random.Generator) -> None:
    """A door from every room into its storey's corridor, one between two neighbouring rooms, an entrance."""
    for storey in plan.storeys:
        rooms = [r for r in plan.rooms if r.storey == storey.id]
        corridor = next(r for r in rooms if r.kind == "corridor")
        corridor_walls = {f.wall for f in plan.faces if f.room == corridor.id and not plan.wall(f.wall).outer}
        for room in rooms:
            if room is corridor:
                continue
            wall = plan.wall(next(f.wall for f in plan.faces if f.room == room.id and f.wall in corridor_walls))
            width = float(rng.uniform(1.2, 1.4)) if room.kind == "stair" else float(rng.uniform(0.85, 1.0))
            a0 = float(rng.uniform(room.x0 + 0.35, room.x1 - 0.35 - width))
            is_open = room.kind == "stair" or bool(rng.random() < 0.5)
            _add_door(plan, Door(wall.id, storey.id, a0, a0 + width, is_open, (room.id, corridor.id)), rng)
        between = [w for w in plan.walls if w.storey == storey.id and w.axis == "y" and not w.outer
                   and not any(f.wall == w.id and plan.room(f.room).kind == "stair" for f in plan.faces)]
        wall = between[int(rng.integers(len(between)))]
        pair = tuple(f.room for f in plan.faces if f.wall == wall.id)
        width = float(rng.uniform(0.85, 1.0))
        a0 = float(rng.uniform(wall.a0 + 0.4, wall.a1 - 0.4 - width))
        _add_door(plan, Door(wall.id, storey.id, a0, a0 + width, bool(rng.random() < 0.5), pair), rng)
    corridor = next(r for r in plan.rooms if r.kind == "corridor" and r.storey == plan.storeys[0].id)
    entrance = next(f for f in plan.faces if f.room == corridor.id and f.normal[0] > 0.5)
    middle = (corridor.y0 + corridor.y1) / 2 + float(rng.uniform(-0.15, 0.15))
    _add_door(plan, Door(entrance.wall, corridor.storey, middle - 0.5, middle + 0.5, False, (corridor.id,)), rng)


def _add_windows(plan: Plan, rng: np.random.Generator) -> None:
    """Windows in every outer face but the stairwell's flight wall and the entrance wall."""
    entrance = plan.doors[-1]
    for face in plan.faces:
        wall = plan.wall(face.wall)
        room = plan.room(face.room)
        if not wall.outer or wall.id == entrance.wall or (room.kind == "stair" and face.normal[1] < -0.5):
            continue
        count = 1 if face.width < 3.6 else int(rng.integers(1, 3))
        for k in range(count):
            width = float(rng.uniform(0.6, min(1.6, face.width / count - 0.8)))
            centre = (k + 0.5) * face.width / count + float(rng.uniform(-0.15, 0.15))
            head = min(2.25, face.height - 0.3)
            window = Opening("window", centre - width / 2, float(rng.uniform(0.85, 0.95)), centre + width / 2, head,
                             reveal=wall.thickness)
            if all(window.u1 + 0.3 < o.u0 or window.u0 - 0.3 > o.u1 for o in plan.openings[face.id]):
                plan.openings[face.id].append(window)
