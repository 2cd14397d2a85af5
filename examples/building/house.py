"""The two-storey building of a seed, furnished: components at usual mounting heights on every storey,
furniture against the walls, tiled bands in the kitchen and bathrooms, other wall finishes (`finishes.py`),
distractors, and scanner stations.

Components and tiles are placed in face coordinates (u along the face, v up from the storey's floor), like the
corridor's (`layout.py`), so the truth needs no conversion; furniture and stations are in world metres.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from examples.building.components import Catalogue, ComponentModel, distractors, radiator
from examples.building.finishes import FinishRegion, plan_finishes
from examples.building.floor_objects import stand_near_walls
from examples.building.floors import FloorRegion, plan_floors
from examples.building.layout import Occupancy, Opening, Placed
from examples.building.plan import Box, Door, Face, Plan, Room, make_plan
from examples.building.standing import PLACED_MODELS, Standing, footprint, furniture_standing, model_of, overlaps

FURNITURE = {  # kind: (width range, height range, depth, colour)
    "cabinet": ((0.8, 1.2), (0.9, 1.2), 0.45, (95.0, 100.0, 108.0)),
    "shelf": ((0.8, 1.2), (1.8, 2.0), 0.35, (176.0, 146.0, 108.0)),
    "desk": ((1.2, 1.6), (0.72, 0.76), 0.7, (212.0, 206.0, 196.0)),
}
ROOM_FURNITURE = {"office": ("desk", "cabinet", "shelf"), "meeting": ("cabinet", "shelf"),
                  "storage": ("shelf", "shelf", "cabinet"), "kitchen": ("cabinet",)}
COUNTER = (0.9, 0.6, (238.0, 238.0, 234.0))
"""Kitchen counter: height, depth, colour."""


@dataclass(frozen=True)
class Furniture:
    kind: str
    room: str
    box: Box
    colour: tuple[float, float, float]
    gap: float
    """Distance from the wall behind it, metres."""


@dataclass
class House:
    plan: Plan
    items: list[Placed]
    """Components and distractors; `wall` is a face id."""
    tiles: list[tuple[str, float, float, float, float]]
    """(face, u0, v0, u1, v1) bands of glossy tiles."""
    furniture: list[Furniture]
    stations: np.ndarray
    """(k, 3) scanner positions, world metres."""
    station_yaw: np.ndarray
    station_rooms: list[str]
    """The room each station stands in (a doorway's station: the room on its first side)."""
    finishes: list[FinishRegion] = field(default_factory=list)
    """Every face's finish regions in painting order (`examples.building.finishes`); tiles among them."""
    standing: list[Standing] = field(default_factory=list)
    """The free-standing objects of the truth: the furniture (not the counter) and the objects on the floors."""
    floors: list[FloorRegion] = field(default_factory=list)
    """Every room's floor finish regions in painting order (`examples.building.floors`)."""

    def wall(self, face_id: str) -> Face:
        return self.plan.face(face_id)

    def light(self, points: np.ndarray) -> np.ndarray:
        """Illumination factor (n,) at world points (n, 3): a ceiling lamp over the middle of each room."""
        lower, upper = self.plan.storeys
        is_upper = points[:, 2] > (lower.ceiling_z + upper.floor_z) / 2
        distance = np.full(len(points), np.inf)
        relative = np.empty(len(points))
        for storey, mask in ((lower, ~is_upper), (upper, is_upper)):
            lamps = np.array([((r.x0 + r.x1) / 2, (r.y0 + r.y1) / 2) for r in self.plan.rooms if r.storey == storey.id])
            for x, y in lamps:
                here = np.hypot(points[mask, 0] - x, points[mask, 1] - y)
                distance[mask] = np.minimum(distance[mask], here)
            relative[mask] = np.clip((points[mask, 2] - storey.floor_z) / storey.height, 0.0, 1.0)
        return 0.62 + 0.38 * np.exp(-(distance**2) / (2 * 1.4**2)) - 0.1 * (1 - relative)


def make_house(seed: int, *, id_prefix: str = "", catalogue: Catalogue | None = None) -> House:
    """The building of `seed`: its plan (`make_plan`, ids starting with `id_prefix`), then what is in it, all
    drawn from the seed; its sockets and switches are of `catalogue`'s product line (else the seed's own)."""
    plan = make_plan(seed, id_prefix=id_prefix)
    rng = np.random.default_rng([seed, 1])
    catalogue = catalogue or Catalogue(seed)
    house = House(plan, [], [], [], np.zeros((0, 3)), np.zeros(0), [])
    taken = Occupancy()
    for face in plan.faces:
        for o in plan.openings[face.id]:
            taken.take(face.id, (o.u0 - 0.08, o.v0, o.u1 + 0.08, o.v1 + 0.05))
    for room in plan.rooms:
        _furnish(house, room, taken, rng)
    for room in plan.rooms:
        _equip(house, room, taken, rng, catalogue)
    _place_stations(house, rng)
    house.finishes = plan_finishes(plan, house.tiles, seed)  # its own random stream: the rest is unchanged
    house.standing = _floor_objects(house, seed)  # so are the objects on the floors
    house.floors = plan_floors(plan, seed)  # and the floors' finishes
    return house


EXTRA_OBJECTS = 4
"""Objects on the floors besides one of each placed model."""


def _floor_objects(house: House, seed: int) -> list[Standing]:
    """The furniture as free-standing objects, then one of each placed model and `EXTRA_OBJECTS` more, each
    in a room drawn at random (not the stairwell), clear of furniture, open leaves, door approaches and
    stations."""
    plan = house.plan
    rng = np.random.default_rng([seed, 15])
    found = [thing for f in house.furniture for thing in [furniture_standing(
        f.kind, *f.box, storey=plan.room(f.room).storey, room=f.room)] if thing is not None]
    models = list(PLACED_MODELS) + [PLACED_MODELS[int(k)] for k in rng.integers(len(PLACED_MODELS), size=EXTRA_OBJECTS)]
    rooms = [r for r in plan.rooms if r.kind != "stair"]
    for model in models:
        for _ in range(8):
            room = rooms[int(rng.integers(len(rooms)))]
            placed_here = [footprint(t) for t in found if t.room == room.id and model_of(t.name) is not None]

            def clear(corners: np.ndarray, room: Room = room, others: list[np.ndarray] = placed_here) -> bool:
                low, high = corners.min(axis=0), corners.max(axis=0)
                box = (np.array([low[0], low[1], 0.0]), np.array([high[0], high[1], 0.0]))
                return _footprint_free(house, room, box, 0.3) and not any(
                    overlaps(corners, [(o.min(axis=0) - 0.3, o.max(axis=0) + 0.3)]) for o in others)

            stood = stand_near_walls(rng, [model], _faces_of(plan, room), floor_z=plan.storey(room.storey).floor_z,
                                     items=house.items, openings=plan.openings, stations=house.stations, clear=clear,
                                     tries=40, storey=room.storey, room=room.id)
            if stood:
                found += stood
                break
    return found


def _faces_of(plan: Plan, room: Room) -> list[Face]:
    return [f for f in plan.faces if f.room == room.id]


def _footprint_free(house: House, room: Room, box: Box, clearance: float) -> bool:
    """The box's plan footprint clear of the room's furniture and open door leaves by `clearance`."""
    others = [f.box for f in house.furniture if f.room == room.id]
    others += [leaf for leaf, room_id in house.plan.open_leaves if room_id == room.id]
    others += _door_approaches(house.plan, room)
    low, high = box
    return all(high[0] + clearance <= a[0] or low[0] - clearance >= b[0] or high[1] + clearance <= a[1]
               or low[1] - clearance >= b[1] for a, b in others)


def _door_approaches(plan: Plan, room: Room) -> list[Box]:
    """The floor in front of each of the room's doors, 0.9 m deep, kept clear of furniture."""
    zones = []
    for face in _faces_of(plan, room):
        for door in (o for o in plan.openings[face.id] if o.kind == "door"):
            near = face.to_world(np.array(door.u0), np.array(0.0))
            far = face.to_world(np.array(door.u1), np.array(0.0), 0.9)
            zones.append((np.minimum(near, far), np.maximum(near, far)))
    return zones


def _stand(house: House, room: Room, face: Face, kind: str, u0: float, width: float, height: float, depth: float,
           gap: float, colour: tuple[float, float, float], taken: Occupancy) -> bool:
    """Stand a box against `face` from `u0` if the wall there is free and nothing else is in the way."""
    area = (u0, 0.0, u0 + width, height + 0.1)
    if u0 < 0.05 or u0 + width > face.width - 0.05 or not taken.free(face.id, area, 0.2):
        return False
    near = face.to_world(np.array(u0), np.array(0.0), gap)
    far = face.to_world(np.array(u0 + width), np.array(height), gap + depth)
    box = (np.minimum(near, far), np.maximum(near, far))
    if not _footprint_free(house, room, box, 0.05):
        return False
    taken.take(face.id, area)
    house.furniture.append(Furniture(kind, room.id, box, colour, gap))
    return True


def _furnish(house: House, room: Room, taken: Occupancy, rng: np.random.Generator) -> None:
    """Cabinets, shelves and desks against the walls (some a little in front of them), a kitchen counter under
    a band of tiles, bathrooms tiled to 1.4 m."""
    faces = _faces_of(house.plan, room)
    if room.kind == "bathroom":
        house.tiles += [(f.id, 0.0, 0.0, f.width, 1.4) for f in faces]
        return
    if room.kind == "kitchen":
        _counter(house, room, faces, taken, rng)
    for kind in ROOM_FURNITURE.get(room.kind, ()):
        widths, heights, depth, colour = FURNITURE[kind]
        for _ in range(40):
            face = faces[int(rng.integers(len(faces)))]
            width, height = float(rng.uniform(*widths)), float(rng.uniform(*heights))
            height = min(height, face.height - 0.35)
            gap = 0.0 if rng.random() < 0.4 else float(rng.uniform(0.05, 0.3))
            u0 = float(rng.uniform(0.05, max(0.06, face.width - width - 0.05)))
            if _stand(house, room, face, kind, u0, width, height, depth, gap, colour, taken):
                break


class _Placer:
    """Hangs components on faces where nothing else is, recording them in the house."""

    def __init__(self, house: House, taken: Occupancy, rng: np.random.Generator, catalogue: Catalogue) -> None:
        self.house, self.taken, self.rng = house, taken, rng
        self.installed = catalogue.installed

    def place(self, model: ComponentModel, face: Face, u: float, v: float, margin: float = 0.05) -> bool:
        w, h = model.size_mm[0] / 1000, model.size_mm[1] / 1000
        box = (u - w / 2, v - h / 2, u + w / 2, v + h / 2)
        if box[0] < 0.15 or box[2] > face.width - 0.15 or box[1] < 0.02 or box[3] > face.height - 0.05:
            return False
        if not self.taken.free(face.id, box, margin):
            return False
        self.taken.take(face.id, box)
        self.house.items.append(Placed(model, face.id, u, v))
        return True

    def place_somewhere(self, model: ComponentModel, face: Face, v: float, tries: int = 60) -> bool:
        return any(self.place(model, face, float(self.rng.uniform(0.3, face.width - 0.3)), v) for _ in range(tries))

    def pick(self, faces: list[Face]) -> Face:
        return faces[int(self.rng.integers(len(faces)))]


def _counter(house: House, room: Room, faces: list[Face], taken: Occupancy, rng: np.random.Generator) -> None:
    """A counter along the longest wall that has room for it, with a band of tiles above it."""
    height, depth, colour = COUNTER
    for face in sorted(faces, key=lambda f: -f.width):
        width = min(2.4, face.width - 0.4)
        for _ in range(30):
            u0 = float(rng.uniform(0.05, face.width - width - 0.05))
            if _stand(house, room, face, "counter", u0, width, height, depth, 0.0, colour, taken):
                house.tiles.append((face.id, u0, height, u0 + width, 1.5))
                return


def _equip(house: House, room: Room, taken: Occupancy, rng: np.random.Generator, catalogue: Catalogue) -> None:
    """Switches by the doors, sockets low and at desk height (over the kitchen counter on its tiles), safety
    equipment in corridors and stairwells, and distractors."""
    plan = house.plan
    faces = _faces_of(plan, room)
    placer = _Placer(house, taken, rng, catalogue)
    for face in faces:  # a switch beside each door, on the handle side if there is room, on both sides of the wall
        for door in (o for o in plan.openings[face.id] if o.kind == "door"):
            switch = placer.installed("switch_3gang" if rng.random() < 0.3 else "switch_1gang")
            sides = [door.u1 + 0.2, door.u0 - 0.2] if rng.random() < 0.5 else [door.u0 - 0.2, door.u1 + 0.2]
            any(placer.place(switch, face, u, 1.05) for u in sides)
    if room.kind in ("corridor", "stair"):
        _safety(placer, room, faces)
    sockets = 1 if room.kind in ("bathroom", "stair") else int(rng.integers(2, 5)) + (room.kind == "corridor")
    for _ in range(sockets):
        model = placer.installed(f"socket_{int(rng.choice([1, 1, 2, 3]))}gang")
        height = 1.1 if room.kind == "bathroom" else float(rng.choice([0.3, 0.3, 1.1]))
        placer.place_somewhere(model, placer.pick(faces), height)
    if room.kind == "kitchen":
        for face_id, u0, _, u1, _ in [t for t in house.tiles if plan.face(t[0]).room == room.id]:
            for _ in range(int(rng.integers(1, 3))):
                alongs = rng.uniform(u0 + 0.2, u1 - 0.2, 30)
                any(placer.place(placer.installed("socket_2gang"), plan.face(face_id), float(u), 1.2) for u in alongs)
    _distract(placer, room, faces)


def _safety(placer: _Placer, room: Room, faces: list[Face]) -> None:
    """Exit signs over the ways out (the entrance, the stairwell's doors) with a call point and its sign beside
    them; extinguishers with their signs on the longest walls."""
    plan = placer.house.plan
    exits = [d for d in plan.doors if room.id in d.rooms
             and (len(d.rooms) == 1 or any(plan.room(r).kind == "stair" for r in d.rooms))]
    for face, door in (_door_opening(plan, d, room.id) for d in exits):
        placer.place(placer.installed("exit_sign"), face, (door.u0 + door.u1) / 2, door.v1 + 0.2)
        side = door.u0 - 0.35 if door.u0 > 0.7 else door.u1 + 0.35
        if placer.place(placer.installed("call_point"), face, side, 1.4):
            placer.place(placer.installed("call_point_sign"), face, side, 1.7)
    for face in sorted(faces, key=lambda f: -f.width)[: 1 if room.kind == "stair" else 2]:
        for _ in range(60):
            along = float(placer.rng.uniform(0.6, face.width - 0.6))
            if placer.taken.free(face.id, (along - 0.1, 0.4, along + 0.1, 2.0), 0.1):
                placer.place(placer.installed("extinguisher"), face, along, 0.7)
                placer.place(placer.installed("extinguisher_sign"), face, along, 1.6)
                break


def _distract(placer: _Placer, room: Room, faces: list[Face]) -> None:
    """What the detector must not report: radiators under windows, a notice board and a poster in corridors, a
    thermostat (the size of a socket, 25 mm deep) or a poster in offices, sometimes cable trunking."""
    plan, rng = placer.house.plan, placer.rng
    models = distractors(rng, radiator_width=900.0, trunking_length=float(rng.uniform(1500, 2500)))
    for face in faces:
        for window in [o for o in plan.openings[face.id] if o.kind == "window" and o.u1 - o.u0 >= 0.9]:
            width_mm = min(1000.0, (window.u1 - window.u0) * 1000 - 100)
            placer.place(radiator(width_mm), face, (window.u0 + window.u1) / 2, 0.45)
    if room.kind == "corridor":
        placer.place_somewhere(models["notice_board"], placer.pick(faces), 1.5)
        placer.place_somewhere(models["poster"], placer.pick(faces), 1.5)
    elif room.kind in ("office", "meeting"):
        placer.place_somewhere(models["thermostat"] if rng.random() < 0.6 else models["poster"], placer.pick(faces),
                               1.5)
        if rng.random() < 0.3:
            placer.place_somewhere(models["trunking"], placer.pick(faces), 0.12)


def _door_opening(plan: Plan, door: Door, room_id: str) -> tuple[Face, Opening]:
    """The face of `room_id` the door is in, and its hole in that face."""
    face = next(f for f in plan.faces if f.wall == door.wall and f.room == room_id)
    axis = 0 if plan.wall(door.wall).axis == "x" else 1
    middle = ((door.a0 + door.a1) / 2 - face.origin[axis]) * face.u[axis]
    return face, next(o for o in plan.openings[face.id] if o.kind == "door" and o.u0 < middle < o.u1)


def _place_stations(house: House, rng: np.random.Generator) -> None:
    """1–3 stations per room by its area (along a corridor one in each stretch of ≤ 4 m), one in an open doorway per
    storey, one on the flight and one on the upper landing, so neighbouring scans overlap through the openings."""
    plan = house.plan
    stair = plan.stair
    stations: list[tuple[float, float, float]] = []
    rooms: list[str] = []
    for room in plan.rooms:
        storey = plan.storey(room.storey)
        if room.kind == "corridor":  # walked end to end, a station in each stretch of ≤ 4 m, as a surveyor would
            count = max(2, int(np.ceil((room.x1 - room.x0) / 4.0)))
        elif room.kind == "stair":
            count = 1
        else:
            count = 1 if room.area < 9.0 else 2 if room.area < 20.0 else 3
        blocked = [f.box for f in house.furniture if f.room == room.id]
        blocked += [leaf for leaf, room_id in plan.open_leaves if room_id == room.id]
        if room.kind == "stair":  # beside the flight below, beside the void above
            blocked.append((np.array([stair.x_top - 0.3, stair.y0 - 0.3, 0.0]),
                            np.array([stair.x_bottom + 0.3, stair.y1, 0.0])))
        placed: list[tuple[float, float]] = []
        for _ in range(400):
            if len(placed) == count:
                break
            if room.kind == "corridor":  # in the middle of the next of `count` equal stretches
                stretch = (room.x1 - room.x0) / count
                x = room.x0 + (len(placed) + 0.5) * stretch + float(rng.uniform(-0.25, 0.25)) * stretch
            else:
                x = float(rng.uniform(room.x0 + 0.5, room.x1 - 0.5))
            y = float(rng.uniform(room.y0 + 0.5, room.y1 - 0.5))
            if any(a[0] - 0.35 < x < b[0] + 0.35 and a[1] - 0.35 < y < b[1] + 0.35 for a, b in blocked):
                continue
            if any(np.hypot(x - px, y - py) < 1.2 for px, py in placed):
                continue
            placed.append((x, y))
            stations.append((x, y, storey.floor_z + float(rng.uniform(1.4, 1.7))))
            rooms.append(room.id)
    for storey in plan.storeys:
        doorways = [d for d in plan.doors if d.storey == storey.id and d.open and len(d.rooms) == 2
                    and plan.room(d.rooms[0]).kind != "stair"]
        if doorways:
            door = doorways[int(rng.integers(len(doorways)))]
            wall = plan.wall(door.wall)
            along = (door.a0 + door.a1) / 2
            x, y = (along, wall.centre) if wall.axis == "x" else (wall.centre, along)
            stations.append((x, y, storey.floor_z + 1.5))
            rooms.append(door.rooms[0])
    step = stair.risers // 2
    tread_x = stair.x_bottom - (step - 0.5) * stair.going
    stations.append((tread_x, (stair.y0 + stair.y1) / 2, step * stair.riser + 1.5))
    rooms.append(stair.room_ids[0])
    house.stations = np.array(stations)
    house.station_yaw = rng.uniform(-np.pi, np.pi, len(stations))
    house.station_rooms = rooms
