"""Planted scenes for tests: a box room of noisy planes at any orientation, single walls, a two-storey building."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pipeline.io import Scan
from pipeline.library import Library
from pipeline.wallimages import WallImage, WallSet
from pipeline.walls import Wall


def rotation_z(yaw_deg: float) -> np.ndarray:
    a = np.deg2rad(yaw_deg)
    return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])


def plane_points(rng: np.random.Generator, origin, u, v, size: tuple[float, float], spacing: float,
                 noise: float) -> np.ndarray:
    """Points on the rectangle origin + a·u + b·v, a ∈ [0, size0], b ∈ [0, size1], with noise along u × v."""
    u, v = np.asarray(u, float), np.asarray(v, float)
    n = int(size[0] * size[1] / spacing**2)
    a = rng.uniform(0, size[0], n)
    b = rng.uniform(0, size[1], n)
    normal = np.cross(u, v)
    return (np.asarray(origin) + np.outer(a, u) + np.outer(b, v) + np.outer(rng.normal(0, noise, n), normal))


def box_room(length: float = 6.0, width: float = 4.0, height: float = 2.7, *, yaw_deg: float = 0.0,
             shift=(0.0, 0.0, 0.0), noise: float = 0.002, spacing: float = 0.02, seed: int = 0,
             clutter: int = 20000) -> tuple[Scan, list[dict]]:
    """A closed room seen from its centre; returns the scan and the true walls (origin, u, normal, width)."""
    rng = np.random.default_rng(seed)
    z = np.array([0.0, 0.0, 1.0])
    corners = [((length, 0, 0), (0, 1, 0), length), ((length, width, 0), (-1, 0, 0), width),
               ((0, width, 0), (0, -1, 0), length), ((0, 0, 0), (1, 0, 0), width)]
    parts, walls = [], []
    rotation, offset = rotation_z(yaw_deg), np.asarray(shift, float)
    for origin, facing, span in corners:
        normal = np.asarray(facing, float)
        u = np.cross(z, normal)
        parts.append(plane_points(rng, origin, u, z, (span, height), spacing, noise))
        walls.append({"origin": rotation @ np.asarray(origin, float) + offset, "u": rotation @ u,
                      "normal": rotation @ normal, "width": span, "height": height})
    parts.append(plane_points(rng, (0, 0, 0), (1, 0, 0), (0, 1, 0), (length, width), spacing * 1.5, noise))
    parts.append(plane_points(rng, (0, 0, height), (1, 0, 0), (0, 1, 0), (length, width), spacing * 1.5, noise))
    parts.append(rng.uniform([0.5, 0.5, 0], [length - 0.5, width - 0.5, 1.2], (clutter, 3)))  # furniture-ish
    xyz = np.concatenate(parts) @ rotation.T + offset
    centre = rotation @ np.array([length / 2, width / 2, 1.5]) + offset
    rgb = np.full((len(xyz), 3), 200, np.uint8)
    scan = Scan("room.ply", None, xyz.astype(np.float32), rgb, True, centre)  # type: ignore[arg-type]
    return scan, walls


Z_UP = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class PlantedRoom:
    id: str
    storey: str
    box: tuple[float, float, float, float]
    """(x0, y0, x1, y1) of the free floor, metres."""
    stations: tuple[tuple[float, float], ...]
    """(x, y) of the room's scanners; they stand 1.5 m above its floor."""


@dataclass
class PlantedBuilding:
    """A synthetic building: its points, which station saw each, and the truth."""

    xyz: np.ndarray
    """(N, 3) float32."""
    station: np.ndarray
    """(N,) uint16."""
    origins: np.ndarray
    """(k, 3) scanner positions."""
    storeys: list[dict]
    """id, floor_z, ceiling_z."""
    rooms: list[dict]
    """id, storey, stations (indices)."""
    faces: list[dict]
    """id, storey, room, origin, u, normal, width, height, partner_thickness (None or metres)."""
    cabinet: np.ndarray
    """(2, 3) min and max corner of the cabinet in front of a wall."""
    stair: np.ndarray
    """(2, 3) min and max corner of the stair block."""
    yaw_deg: float
    shift: np.ndarray
    """The building's frame to the points': rotation about Z by `yaw_deg`, then `shift`."""

    cupboards: list[np.ndarray] = field(default_factory=list)
    """(2, 3) corners of tall cupboards reaching 25 cm under the ceiling, one 10 cm in front of a wall and one
    against a wall (ray-cast only)."""

    def to_plan(self, points: np.ndarray) -> np.ndarray:
        """Points (n, 3) back in the building's frame, where `cabinet` and `stair` are given."""
        return (np.asarray(points) - self.shift) @ rotation_z(self.yaw_deg)


_THICK = 0.12
_STOREYS = {"S1": (0.0, 2.7), "S2": (3.0, 5.6)}
_ROOMS = (
    PlantedRoom("S1-R1", "S1", (0.0, 0.0, 4.5, 6.0), ((1.2, 1.5), (3.2, 4.5))),
    PlantedRoom("S1-R2", "S1", (4.62, 0.0, 10.0, 3.0), ((7.0, 1.5),)),
    PlantedRoom("S1-R3", "S1", (4.62, 3.12, 10.0, 6.0), ((7.5, 4.5),)),
    PlantedRoom("S2-R1", "S2", (0.0, 0.0, 6.0, 6.0), ((3.0, 3.0),)),
    PlantedRoom("S2-R2", "S2", (6.12, 0.0, 10.0, 6.0), ((8.0, 3.0),)),
)
_DOORS = (  # (x0, y0, x1, y1) of the hole through a partition, 2.0 m high or (no head) up to the ceiling
    ("S1", (4.5, 1.0, 4.62, 1.9), True), ("S1", (6.0, 3.0, 6.9, 3.12), True), ("S2", (6.0, 2.0, 6.12, 2.9), False),
)
_CABINET = np.array([[7.5, 0.1, 0.0], [8.5, 0.6, 1.2]])
_CUPBOARDS = [np.array([[8.0, 5.3, 3.0], [9.2, 5.9, 5.35]]), np.array([[0.0, 4.0, 0.0], [0.6, 5.2, 2.45]])]
_STAIR = (np.array([5.2, 4.6, 0.0]), 6, 0.28, 0.17, 1.0)
"""Corner, steps, tread, rise, width: a free-standing flight rising along +x in S1-R3."""


def two_storey_building(*, yaw_deg: float = 0.0, shift=(0.0, 0.0, 0.0), spacing: float = 0.03,
                        noise: float = 0.002, seed: int = 0, without_floor: tuple[str, ...] = ()
                        ) -> PlantedBuilding:
    """Two storeys of rooms with 0.12 m partitions seen from both sides, doors (one without head), a cabinet, a stair.

    Each room's surfaces are seen by its own stations, and by the next room's stations where the line of
    sight passes through the door between them; the wall behind the cabinet and the floor under it and
    under the stair are not seen. A table and a person stand about. `without_floor` drops whole storeys'
    floors (a scan that missed them).
    """
    rng = np.random.default_rng(seed)
    parts: list[np.ndarray] = []
    seen: list[np.ndarray] = []
    origins: list[tuple[float, float, float]] = []
    faces: list[dict] = []
    rooms: list[dict] = []
    surfaces: dict[str, np.ndarray] = {}
    for room in _ROOMS:
        floor_z, ceiling_z = _STOREYS[room.storey]
        first = len(origins)
        origins.extend((x, y, floor_z + 1.5) for x, y in room.stations)
        indices = list(range(first, len(origins)))
        rooms.append({"id": room.id, "storey": room.storey, "stations": indices})
        surfaces[room.id] = np.concatenate(_room_surfaces(rng, room, floor_z, ceiling_z, spacing, noise, faces,
                                                          room.storey in without_floor))
        parts.append(surfaces[room.id])
        seen.append(rng.choice(indices, len(surfaces[room.id])).astype(np.uint16))
    for storey, door, head in _DOORS:
        floor_z, ceiling_z = _STOREYS[storey]
        top = floor_z + 2.0 if head else ceiling_z
        sides = [(room, stations) for room, stations in zip(_ROOMS, rooms, strict=True)
                 if room.storey == storey and _touches(room.box, door)]
        if storey not in without_floor:  # the threshold under the door
            parts.append(plane_points(rng, (door[0], door[1], floor_z), (1, 0, 0), (0, 1, 0),
                                      (door[2] - door[0], door[3] - door[1]), spacing, noise))
            seen.append(np.full(len(parts[-1]), sides[0][1]["stations"][0], np.uint16))
        for (_, here), (there, _) in ((sides[0], sides[1]), (sides[1], sides[0])):
            for k in here["stations"]:
                through = surfaces[there.id][_through_door(np.asarray(origins[k]), surfaces[there.id], door,
                                                           floor_z, top)]
                parts.append(through)
                seen.append(np.full(len(through), k, np.uint16))
    return _placed(parts, seen, origins, rooms, faces, yaw_deg, shift)


def _room_surfaces(rng: np.random.Generator, room: PlantedRoom, floor_z: float, ceiling_z: float, spacing: float,
                   noise: float, faces: list[dict], without_floor: bool) -> list[np.ndarray]:
    x0, y0, x1, y1 = room.box
    height = ceiling_z - floor_z
    parts = [plane_points(rng, (x0, y0, ceiling_z), (1, 0, 0), (0, 1, 0), (x1 - x0, y1 - y0), spacing * 1.5, noise)]
    floor = plane_points(rng, (x0, y0, floor_z), (1, 0, 0), (0, 1, 0), (x1 - x0, y1 - y0), spacing * 1.5, noise)
    if room.id == "S1-R2":  # under and behind the cabinet
        floor = floor[~_inside_xy(floor, _CABINET[0] - (0, 0.1, 0), _CABINET[1])]
    if room.id == "S1-R3":  # under the stair
        corner, steps, tread, _, stair_width = _STAIR
        floor = floor[~_inside_xy(floor, corner, corner + (steps * tread, stair_width, 0))]
    if not without_floor:
        parts.append(floor)
    for face in _room_faces(room, floor_z, height):
        wall = plane_points(rng, face["origin"], face["u"], Z_UP, (face["width"], height), spacing, noise)
        wall = wall[~_in_door(wall, room.storey, floor_z, ceiling_z)]
        if room.id == "S1-R2":
            wall = wall[~_behind_cabinet(wall)]
        parts.append(wall)
        faces.append(face)
    for storey, door, head in _DOORS:  # jambs and head of doors on this room's side
        if storey == room.storey and _touches(room.box, door):
            parts.extend(_door_reveal(rng, door, floor_z, floor_z + 2.0 if head else ceiling_z, spacing, noise))
    if room.id == "S1-R2":
        parts.extend(_cabinet(rng, spacing, noise))
    if room.id == "S1-R3":
        parts.extend(_stair(rng, spacing, noise))
    if room.id == "S1-R1":  # a table: top and four legs
        parts.append(plane_points(rng, (1.6, 2.6, 0.75), (1, 0, 0), (0, 1, 0), (1.2, 0.8), spacing, noise))
        for x, y in ((1.65, 2.65), (2.75, 2.65), (1.65, 3.35), (2.75, 3.35)):
            parts.append(rng.uniform((x - 0.02, y - 0.02, 0.0), (x + 0.02, y + 0.02, 0.75), (60, 3)))
    if room.id == "S2-R1":  # a person 10 cm in front of the north wall
        parts.append(rng.normal((2.5, 5.75, floor_z + 0.9), (0.12, 0.06, 0.45), (3000, 3)))
    return parts


def _room_faces(room: PlantedRoom, floor_z: float, height: float) -> list[dict]:
    """The true faces of a room: its four walls counter-clockwise, the room on their left."""
    x0, y0, x1, y1 = room.box
    corners = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
    faces = []
    for k in range(4):
        a, b = np.array(corners[k], float), np.array(corners[(k + 1) % 4], float)
        length = float(np.linalg.norm(b - a))
        normal = np.cross(Z_UP, np.append((b - a) / length, 0.0))
        u = np.cross(Z_UP, normal)  # seen from the room, right is toward a: the origin is at b
        faces.append({"id": f"{room.id}-{k}", "storey": room.storey, "room": room.id, "origin": np.append(b, floor_z),
                      "u": u, "normal": normal, "width": length, "height": height, "thickness": None})
    return faces


def _through_door(eye: np.ndarray, points: np.ndarray, door: tuple[float, float, float, float], floor_z: float,
                  top: float) -> np.ndarray:
    """Which points the scanner at `eye` sees through the door hole (its mid-plane), other occluders aside."""
    x0, y0, x1, y1 = door
    thin = 0 if x1 - x0 < y1 - y0 else 1
    along = 1 - thin
    plane = (x0 + x1) / 2 if thin == 0 else (y0 + y1) / 2
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (plane - eye[thin]) / (points[:, thin] - eye[thin])
    crossing = eye[None, :] + t[:, None] * (points - eye[None, :])
    low, high = (x0, y0)[along], (x1, y1)[along]
    return ((t > 0) & (t < 1) & (crossing[:, along] > low) & (crossing[:, along] < high)
            & (crossing[:, 2] > floor_z) & (crossing[:, 2] < top))


def _inside_xy(points: np.ndarray, low, high) -> np.ndarray:
    return ((points[:, 0] > low[0]) & (points[:, 0] < high[0]) & (points[:, 1] > low[1]) & (points[:, 1] < high[1]))


def _in_door(points: np.ndarray, storey: str, floor_z: float, ceiling_z: float) -> np.ndarray:
    hole = np.zeros(len(points), bool)
    for door_storey, (x0, y0, x1, y1), head in _DOORS:
        if door_storey == storey:
            hole |= (_inside_xy(points, (x0 - 0.01, y0 - 0.01), (x1 + 0.01, y1 + 0.01))
                     & (points[:, 2] < (floor_z + 2.0 if head else ceiling_z + 1.0)))
    return hole


def _behind_cabinet(points: np.ndarray) -> np.ndarray:
    low, high = _CABINET
    return (points[:, 1] < low[1]) & (points[:, 0] > low[0]) & (points[:, 0] < high[0]) & (points[:, 2] < high[2])


def _touches(box: tuple[float, float, float, float], door: tuple[float, float, float, float]) -> bool:
    x0, y0, x1, y1 = box
    return door[0] <= x1 + 0.2 and door[2] >= x0 - 0.2 and door[1] <= y1 + 0.2 and door[3] >= y0 - 0.2


def _door_reveal(rng: np.random.Generator, door: tuple[float, float, float, float], floor_z: float, top: float,
                 spacing: float, noise: float) -> list[np.ndarray]:
    """The inside of a door hole through a partition: its two jambs and its head (none up to the ceiling)."""
    x0, y0, x1, y1 = door
    low, high = np.array([x0, y0, floor_z]), np.array([x1, y1, top])
    size = high - low
    long_side = 0 if size[0] > size[1] else 1
    across = 1 - long_side
    parts = []
    for at in (low[long_side], high[long_side]):
        corner = low.copy()
        corner[long_side] = at
        parts.append(plane_points(rng, corner, np.eye(3)[across], Z_UP, (size[across], size[2]), spacing, noise))
    parts.append(plane_points(rng, (x0, y0, high[2]), (1, 0, 0), (0, 1, 0), (size[0], size[1]), spacing, noise))
    return parts


def _cabinet(rng: np.random.Generator, spacing: float, noise: float) -> list[np.ndarray]:
    """Top, front (+y) and ends of the cabinet; its back faces the wall 10 cm behind it and is not seen."""
    low, high = _CABINET
    size = high - low
    parts = [plane_points(rng, (low[0], low[1], high[2]), (1, 0, 0), (0, 1, 0), (size[0], size[1]), spacing, noise),
             plane_points(rng, (low[0], high[1], low[2]), (1, 0, 0), Z_UP, (size[0], size[2]), spacing, noise)]
    for x in (low[0], high[0]):
        parts.append(plane_points(rng, (x, low[1], low[2]), (0, 1, 0), Z_UP, (size[1], size[2]), spacing, noise))
    return parts


def _stair(rng: np.random.Generator, spacing: float, noise: float) -> list[np.ndarray]:
    corner, steps, tread, rise, width = _STAIR
    parts = []
    for k in range(steps):
        x = corner[0] + k * tread
        top = corner[2] + (k + 1) * rise
        parts.append(plane_points(rng, (x, corner[1], top), (1, 0, 0), (0, 1, 0), (tread, width), spacing, noise))
        parts.append(plane_points(rng, (x, corner[1], top - rise), (0, 1, 0), (0, 0, 1), (width, rise), spacing,
                                  noise))  # riser
        for y in (corner[1], corner[1] + width):  # the flight's two sides, one column of steps at a time
            parts.append(plane_points(rng, (x, y, corner[2]), (1, 0, 0), (0, 0, 1), (tread, top - corner[2]),
                                      spacing, noise))
    back_x = corner[0] + steps * tread
    parts.append(plane_points(rng, (back_x, corner[1], corner[2]), (0, 1, 0), (0, 0, 1), (width, steps * rise),
                              spacing, noise))
    return parts


def _mark_partners(faces: list[dict]) -> None:
    """A face with another room's face 0.12 m behind it, facing the other way and overlapping, is a partition."""
    for face in faces:
        for other in faces:
            if other["storey"] != face["storey"] or other is face or face["normal"] @ other["normal"] > -0.99:
                continue
            gap = float(face["normal"] @ face["origin"] + other["normal"] @ other["origin"])
            start, stop = sorted((face["u"] @ face["origin"], face["u"] @ face["origin"] + face["width"]))
            other_end = -float(other["u"] @ other["origin"])  # other's u runs the other way
            o_start, o_stop = other_end - other["width"], other_end
            if abs(gap - _THICK) < 1e-6 and min(stop, o_stop) - max(start, o_start) > 0.5:
                face["thickness"] = _THICK


def ray_cast_building(*, yaw_deg: float = 0.0, shift=(0.0, 0.0, 0.0), angular_step_deg: float = 0.5,
                      noise: float = 0.002, seed: int = 0) -> PlantedBuilding:
    """The same building as `two_storey_building`, built of solid boxes and scanned by ray casting (Open3D).

    Occlusion, views through doors, density falling with range, the blind cone under the scanner (below
    −60°) and lost grazing returns come from the casting; range noise is Gaussian along the ray. A tall
    cupboard stands 10 cm in front of a wall upstairs, another against a wall downstairs.
    """
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    for low, high in _solids():
        vertices, triangles = _box_mesh(np.asarray(low, float), np.asarray(high, float))
        scene.add_triangles(o3d.core.Tensor.from_numpy(vertices.astype(np.float32)),
                            o3d.core.Tensor.from_numpy(triangles.astype(np.uint32)))
    step = np.deg2rad(angular_step_deg)
    azimuth, elevation = np.meshgrid(np.arange(0, 2 * np.pi, step), np.arange(np.deg2rad(-60), np.pi / 2, step))
    directions = np.column_stack([(np.cos(elevation) * np.cos(azimuth)).ravel(),
                                  (np.cos(elevation) * np.sin(azimuth)).ravel(), np.sin(elevation).ravel()])
    rng = np.random.default_rng(seed)
    origins: list[np.ndarray] = []
    rooms: list[dict] = []
    parts: list[np.ndarray] = []
    seen: list[np.ndarray] = []
    for room in _ROOMS:
        floor_z = _STOREYS[room.storey][0]
        rooms.append({"id": room.id, "storey": room.storey,
                      "stations": list(range(len(origins), len(origins) + len(room.stations)))})
        origins.extend(np.array([x, y, floor_z + 1.5]) for x, y in room.stations)
    for k, origin in enumerate(origins):
        rays = np.column_stack([np.broadcast_to(origin, directions.shape), directions]).astype(np.float32)
        hits = scene.cast_rays(o3d.core.Tensor.from_numpy(rays))
        distance = hits["t_hit"].numpy()
        normals = hits["primitive_normals"].numpy()
        keep = np.isfinite(distance) & (np.abs(np.sum(normals * directions, axis=1)) > 0.05)
        distance = distance[keep] + rng.normal(0, noise, keep.sum())
        parts.append(origin + directions[keep] * distance[:, None])
        seen.append(np.full(keep.sum(), k, np.uint16))
    faces = [face for room in _ROOMS for face in _room_faces(room, _STOREYS[room.storey][0],
                                                               _STOREYS[room.storey][1] - _STOREYS[room.storey][0])]
    return _placed(parts, seen, origins, rooms, faces, yaw_deg, shift, _CUPBOARDS)


def _placed(parts: list[np.ndarray], seen: list[np.ndarray], origins: list, rooms: list[dict], faces: list[dict],
            yaw_deg: float, shift, cupboards: list[np.ndarray] | None = None) -> PlantedBuilding:
    """The building's points (`parts`, each seen by the stations in `seen`) and truth, partners marked, turned
    by `yaw_deg` about Z and moved by `shift`."""
    _mark_partners(faces)
    rotation, offset = rotation_z(yaw_deg), np.asarray(shift, float)
    xyz = np.concatenate(parts) @ rotation.T + offset
    for face in faces:
        face["origin"] = rotation @ face["origin"] + offset
        face["u"], face["normal"] = rotation @ face["u"], rotation @ face["normal"]
    storeys = [{"id": key, "floor_z": f + offset[2], "ceiling_z": c + offset[2]} for key, (f, c) in _STOREYS.items()]
    stair_corner, steps, tread, rise, stair_width = _STAIR
    stair = np.array([stair_corner, stair_corner + (steps * tread, stair_width, steps * rise)])
    return PlantedBuilding(xyz.astype(np.float32), np.concatenate(seen), np.asarray(origins) @ rotation.T + offset,
                           storeys, rooms, faces, _CABINET, stair, yaw_deg, offset, cupboards or [])


def _solids() -> list[tuple[tuple[float, float, float], tuple[float, float, float]]]:
    """(low, high) corners of the building's boxes: slabs, outer walls, partitions around their doors, things."""
    t, top = 0.3, 5.6
    boxes = [((-t, -t, -t), (10 + t, 6 + t, 0.0)), ((-t, -t, 2.7), (10 + t, 6 + t, 3.0)),
             ((-t, -t, top), (10 + t, 6 + t, top + t)),
             ((-t, -t, -t), (0.0, 6 + t, top)), ((10.0, -t, -t), (10 + t, 6 + t, top)),
             ((-t, -t, -t), (10 + t, 0.0, top)), ((-t, 6.0, -t), (10 + t, 6 + t, top)),
             ((4.5, 0.0, 0.0), (4.62, 1.0, 2.7)), ((4.5, 1.9, 0.0), (4.62, 6.0, 2.7)),
             ((4.5, 1.0, 2.0), (4.62, 1.9, 2.7)),
             ((4.62, 3.0, 0.0), (6.0, 3.12, 2.7)), ((6.9, 3.0, 0.0), (10.0, 3.12, 2.7)),
             ((6.0, 3.0, 2.0), (6.9, 3.12, 2.7)),
             ((6.0, 0.0, 3.0), (6.12, 2.0, top)), ((6.0, 2.9, 3.0), (6.12, 6.0, top)),
             (tuple(_CABINET[0]), tuple(_CABINET[1])),
             ((1.6, 2.6, 0.72), (2.8, 3.4, 0.75)), ((2.35, 5.7, 3.0), (2.65, 5.9, 4.7))]
    boxes += [(tuple(low), tuple(high)) for low, high in _CUPBOARDS]
    boxes += [((x - 0.02, y - 0.02, 0.0), (x + 0.02, y + 0.02, 0.72))
              for x, y in ((1.65, 2.65), (2.75, 2.65), (1.65, 3.35), (2.75, 3.35))]
    corner, steps, tread, rise, width = _STAIR
    boxes += [((corner[0] + k * tread, corner[1], 0.0), (corner[0] + steps * tread, corner[1] + width, (k + 1) * rise))
              for k in range(steps)]
    return boxes


def _box_mesh(low: np.ndarray, high: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eight corners and twelve triangles of an axis-aligned box."""
    corners = np.array([[(low, high)[i][0], (low, high)[j][1], (low, high)[k][2]]
                        for i in (0, 1) for j in (0, 1) for k in (0, 1)])
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    triangles = [tri for a, b, c, d in quads for tri in ((a, b, c), (a, c, d))]
    return corners, np.array(triangles)


def planted_wall_set(walls: int, library: Library, *, width_m: float = 2.0, height_m: float = 1.2,
                     per_wall: int = 3, pixel_size_m: float = 0.005, seed: int = 0) -> WallSet:
    """`walls` orthoimages of plain walls (`width_m` × `height_m`) with `per_wall` of the library's objects
    pasted at random places, colour and relief, on a noisy background: detection input without scanning."""
    return planted_walls_and_truth(walls, library, width_m=width_m, height_m=height_m, per_wall=per_wall,
                                   pixel_size_m=pixel_size_m, seed=seed)[0]


@dataclass(frozen=True)
class PlantedObject:
    wall: str
    type: str
    u_m: float
    v_m: float
    """Its centre in the wall frame, metres."""


def planted_walls_and_truth(walls: int, library: Library, *, width_m: float = 2.0, height_m: float = 1.2,
                            per_wall: int = 3, pixel_size_m: float = 0.005, seed: int = 0, noise_mm: float = 0.3
                            ) -> tuple[WallSet, list[PlantedObject]]:
    """`planted_wall_set`, and where each object was pasted; `noise_mm`: the depth noise of every pixel."""
    rng = np.random.default_rng(seed)
    templates = library.templates(pixel_size_m)
    shape = (round(height_m / pixel_size_m), round(width_m / pixel_size_m))
    images, planted = [], []
    for k in range(walls):
        wall = Wall(np.array([k * (width_m + 1.0), 0.0, 0.0]), np.array([0.0, 1.0, 0.0]), width_m, height_m,
                    shape[0] * shape[1], 0.001, f"W{k + 1}")
        rgb = np.clip(rng.normal(215, 3, (*shape, 3)), 0, 255).astype(np.uint8)
        depth = rng.normal(0, noise_mm, shape).astype(np.float32)
        columns = np.linspace(0, shape[1], per_wall + 1).astype(int)
        for slot in range(per_wall):
            template = templates[rng.integers(len(templates))]
            h, w = template.shape
            if h >= shape[0] or w >= columns[slot + 1] - columns[slot]:
                continue
            top = int(rng.integers(0, shape[0] - h))
            left = int(rng.integers(columns[slot], columns[slot + 1] - w))
            depth[top:top + h, left:left + w] += template.depth_mm
            if template.colour is not None:
                rgb[top:top + h, left:left + w] = template.colour
            planted.append(PlantedObject(f"W{k + 1}", template.name, (left + w / 2) * pixel_size_m,
                                         (shape[0] - top - h / 2) * pixel_size_m))
        valid = np.ones(shape, bool)
        images.append(WallImage(wall.record(np.zeros(3)), wall, rgb, rgb.copy(), depth,
                                np.ones(shape, np.uint16), valid, valid.copy(), np.zeros(shape, bool)))
    return WallSet(images, 0.0, height_m), planted
