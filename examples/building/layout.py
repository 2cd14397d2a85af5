"""A corridor drawn by seed: walls with doors and a window, components at usual mounting heights, distractors.

Everything is described in wall coordinates (u along the wall to the right seen from the room, v up from the
floor, metres), the frame of DESIGN.md §3, so that truth centres and templates need no conversion.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from examples.building.components import Catalogue, ComponentModel, distractors, junction_box
from examples.building.floor_objects import stand_near_walls
from examples.building.standing import PLACED_MODELS, Standing, furniture_standing
from pipeline.geometry import WallFrame
from pipeline.models import UNKNOWN


@dataclass(frozen=True, eq=False, kw_only=True)
class LayoutWall(WallFrame):
    """A wall of the corridor: the pipeline's frame (world metres, `v` = Z) with an id and an extent."""

    id: str
    width: float
    """Along `u`, metres."""
    height: float
    """Along `v`, metres."""


@dataclass(frozen=True)
class Opening:
    kind: str
    """'door' (leaf recessed behind the wall plane) or 'window' (no return)."""
    u0: float
    v0: float
    u1: float
    v1: float
    recess: float = 0.0
    """Door leaf depth behind the wall plane, metres."""
    reveal: float | None = None
    """Depth of the reveals around the hole, metres; None: the door's recess, or `WALL_THICKNESS` for a window."""
    leaf: bool = True
    """False for a door standing open: the hole goes through the wall."""


@dataclass(frozen=True)
class Placed:
    model: ComponentModel
    wall: str
    u: float
    """Centre along the wall, metres."""
    v: float
    """Centre height, metres."""
    roll_deg: float = 0.0
    """Hung turned in the wall plane about its centre, counter-clockwise as seen from the room (a distractor)."""

    def truth(self, number: int, wall: LayoutWall, shift: np.ndarray) -> dict:
        """This component as object `number` of a truth file (DESIGN.md §4.5): centred on `wall`'s plane (the
        wall it is on), world metres (`shift` added); a distractor is of type `unknown`."""
        centre = wall.to_world(np.array(self.u), np.array(self.v)) + shift
        return {
            "id": f"t{number:03d}",
            "type": self.model.name if self.model.in_library else UNKNOWN,
            "center": [round(float(c), 6) for c in centre],
            "wall": wall.id,
            "normal": wall.normal.tolist(),
            "size": [s / 1000 for s in self.model.size_mm],
            **({"roll_deg": round(self.roll_deg, 3)} if self.roll_deg else {}),
        }


@dataclass
class Layout:
    length: float
    width: float
    height: float
    walls: list[LayoutWall]
    openings: dict[str, list[Opening]]
    items: list[Placed]
    tiles: tuple[str, float, float, float, float] | None
    """(wall, u0, v0, u1, v1) of the band of glossy tiles, if the north wall has room for one."""
    stations: np.ndarray
    """(k, 3) scanner positions."""
    station_yaw: np.ndarray
    furniture: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)
    """Axis-aligned boxes (min corner, max corner) standing in the room."""
    standing: list[Standing] = field(default_factory=list)
    """The free-standing objects of the truth: the furniture, and the objects stood on the floor."""

    def wall(self, wall_id: str) -> LayoutWall:
        return next(w for w in self.walls if w.id == wall_id)

    def light(self, points: np.ndarray) -> np.ndarray:
        """Illumination factor (n,) at world points (n, 3): a row of ceiling lamps along the corridor."""
        lamps_x = np.arange(1.0, self.length, 2.5)
        lamp_distance = np.min(np.abs(points[:, 0:1] - lamps_x[None, :]), axis=1)
        return 0.62 + 0.38 * np.exp(-(lamp_distance**2) / (2 * 0.9**2)) - 0.1 * (1 - points[:, 2] / self.height)


class Occupancy:
    """Rectangles already used on each wall, so nothing is placed over anything else."""

    def __init__(self) -> None:
        self._boxes: dict[str, list[tuple[float, float, float, float]]] = {}

    def free(self, wall: str, box: tuple[float, float, float, float], margin: float) -> bool:
        u0, v0, u1, v1 = box
        return all(u1 + margin <= a or u0 - margin >= c or v1 + margin <= b or v0 - margin >= d
                   for a, b, c, d in self._boxes.get(wall, []))

    def take(self, wall: str, box: tuple[float, float, float, float]) -> None:
        self._boxes.setdefault(wall, []).append(box)


def make_layout(seed: int, stations: int = 3) -> Layout:
    rng = np.random.default_rng(seed)
    library_model = Catalogue(seed).installed
    length = float(rng.uniform(9.0, 13.0))
    width = float(rng.uniform(2.4, 3.4))
    height = float(rng.uniform(2.6, 3.0))
    z = np.array([0.0, 0.0, 1.0])
    corners = {"south": ((length, 0.0), (0.0, 1.0)), "east": ((length, width), (-1.0, 0.0)),
               "north": ((0.0, width), (0.0, -1.0)), "west": ((0.0, 0.0), (1.0, 0.0))}
    walls = []
    for k, (name, ((x, y), (nx, ny))) in enumerate(corners.items()):
        normal = np.array([nx, ny, 0.0])
        u = np.cross(z, normal)
        span = length if name in ("south", "north") else width
        walls.append(LayoutWall(np.array([x, y, 0.0]), u, z, normal, id=f"W{k + 1}", width=span, height=height))
    south, east, north, west = walls
    taken = Occupancy()
    openings: dict[str, list[Opening]] = {w.id: [] for w in walls}
    items: list[Placed] = []

    def place(model: ComponentModel, wall: LayoutWall, u: float, v: float, margin: float = 0.05,
              roll_deg: float = 0.0) -> bool:
        turn = np.radians(roll_deg)
        w, h = model.size_mm[0] / 1000, model.size_mm[1] / 1000
        w, h = w * abs(np.cos(turn)) + h * abs(np.sin(turn)), w * abs(np.sin(turn)) + h * abs(np.cos(turn))
        box = (u - w / 2, v - h / 2, u + w / 2, v + h / 2)
        if box[0] < 0.15 or box[2] > wall.width - 0.15 or box[1] < 0.02 or box[3] > wall.height - 0.05:
            return False
        if not taken.free(wall.id, box, margin):
            return False
        taken.take(wall.id, box)
        items.append(Placed(model, wall.id, u, v, roll_deg))
        return True

    def place_somewhere(model: ComponentModel, wall: LayoutWall, v: float, tries: int = 60) -> bool:
        return any(place(model, wall, float(rng.uniform(0.3, wall.width - 0.3)), v) for _ in range(tries))

    def add_opening(wall: LayoutWall, opening: Opening) -> None:
        openings[wall.id].append(opening)
        taken.take(wall.id, (opening.u0 - 0.08, opening.v0, opening.u1 + 0.08, opening.v1 + 0.05))

    # A cabinet against the east wall, placed first so that nothing is hung behind or just above it.
    cabinet_u = float(rng.uniform(0.3, max(0.35, east.width - 1.2)))
    near_corner = east.to_world(np.array(cabinet_u), np.array(0.0))
    far_corner = east.to_world(np.array(cabinet_u + 0.8), np.array(1.0), 0.45)
    cabinet = (np.minimum(near_corner, far_corner), np.maximum(near_corner, far_corner))
    taken.take(east.id, (cabinet_u, 0.0, cabinet_u + 0.8, 1.15))

    # Doors: one or two on the long north wall, an exit in the west end wall.
    door_walls = [(north, u) for u in sorted(rng.uniform(1.5, length - 1.5, int(rng.integers(1, 3))))]
    door_walls.append((west, width / 2 + float(rng.uniform(-0.3, 0.3))))
    doors: list[tuple[LayoutWall, Opening]] = []
    for wall, centre in door_walls:
        half = float(rng.uniform(0.44, 0.52))
        door = Opening("door", centre - half, 0.0, centre + half, 2.1, recess=float(rng.uniform(0.04, 0.1)))
        if taken.free(wall.id, (door.u0, door.v0, door.u1, door.v1), 0.4):
            add_opening(wall, door)
            doors.append((wall, door))

    # A window with a radiator under it, in the long south wall.
    window_width = float(rng.uniform(1.2, 2.0))
    window_u = float(rng.uniform(1.5, length - 1.5 - window_width))
    add_opening(south, Opening("window", window_u, 0.9, window_u + window_width, 2.1))
    model_set = distractors(rng, radiator_width=min(1000.0, window_width * 1000 - 100),
                            trunking_length=float(rng.uniform(1500, 2500)))
    place(model_set["radiator"], south, window_u + window_width / 2, 0.45)

    # Switches beside doors (on the handle side), exit signs above them.
    for wall, door in doors:
        side = door.u1 + 0.2 if rng.random() < 0.5 or door.u0 < 0.5 else door.u0 - 0.2
        place(library_model("switch_3gang" if rng.random() < 0.3 else "switch_1gang"), wall, side, 1.05)
        if wall is west:
            place(library_model("exit_sign"), wall, (door.u0 + door.u1) / 2, 2.1 + 0.2)
            place(library_model("call_point"), wall, door.u0 - 0.35 if door.u0 > 0.6 else door.u1 + 0.35, 1.4)
            place(library_model("call_point_sign"), wall, door.u0 - 0.35 if door.u0 > 0.6 else door.u1 + 0.35, 1.7)

    # Extinguishers at a usual height, each with its sign above.
    sides = [south, north]
    for wall in [sides[k] for k in rng.permutation(len(sides))[: int(rng.integers(1, 3))]]:
        for _ in range(60):
            along = float(rng.uniform(0.6, wall.width - 0.6))
            if taken.free(wall.id, (along - 0.1, 0.4, along + 0.1, 2.0), 0.1):
                place(library_model("extinguisher"), wall, along, 0.7)
                place(library_model("extinguisher_sign"), wall, along, 1.6)
                break

    # A call point somewhere along the corridor.
    place_somewhere(library_model("call_point"), north if rng.random() < 0.5 else south, 1.4)

    # Sockets at skirting height and at desk height; a mix of gangs.
    for wall in (south, north, east):
        for _ in range(int(rng.integers(2, 5)) if wall is not east else 2):
            gangs = int(rng.choice([1, 1, 2, 3]))
            place_somewhere(library_model(f"socket_{gangs}gang"), wall, float(rng.choice([0.3, 0.3, 1.1])))
    place_somewhere(library_model("switch_1gang"), east, 1.05)

    # Glossy tiles across part of the north wall, clear of its doors, with a socket on them.
    tiles = None
    for _ in range(100):
        tile_u0 = float(rng.uniform(0.3, max(0.35, length - 3.3)))
        if all(o.u1 + 0.05 < tile_u0 or o.u0 - 0.05 > tile_u0 + 3.0 for o in openings[north.id]):
            tiles = (north.id, tile_u0, 0.9, tile_u0 + 3.0, 1.5)
            break
    for _ in range(40 if tiles is not None else 0):
        if place(library_model("socket_2gang"), north, float(rng.uniform(tile_u0 + 0.3, tile_u0 + 2.7)), 1.2):
            break

    # Distractors the detector must not report.
    place_somewhere(model_set["thermostat"], east if rng.random() < 0.5 else south, 1.5)
    place_somewhere(model_set["poster"], north, 1.5)
    place_somewhere(model_set["notice_board"], south, 1.5)
    place_somewhere(model_set["trunking"], south, 0.12)

    # Stations along the corridor's centre line.
    station_x = (np.arange(stations) + 0.5) / stations * (length - 0.6) + 0.3
    station_xyz = np.column_stack([
        station_x + rng.uniform(-0.3, 0.3, stations),
        width / 2 + rng.uniform(-0.3, 0.3, stations),
        rng.uniform(1.4, 1.7, stations),
    ])
    layout = Layout(length, width, height, walls, openings, items, tiles, station_xyz,
                    rng.uniform(-np.pi, np.pi, stations), [cabinet])
    layout.standing = _floor_objects(layout, seed)

    # A junction box hung askew, last and from its own stream: everything above is as it was without it.
    turned = np.random.default_rng([seed, 16])
    model, roll = junction_box(turned), float(turned.choice([-1, 1]) * turned.uniform(10, 30))
    for _ in range(60):
        wall = (south, north)[int(turned.integers(2))]
        along = float(turned.uniform(0.4, wall.width - 0.4))
        if _before_standing(layout, wall, along, 0.3):
            continue
        if place(model, wall, along, float(turned.uniform(1.2, 1.8)), roll_deg=roll):
            break
    return layout


def _before_standing(layout: Layout, wall: LayoutWall, u: float, reach: float) -> bool:
    """Whether a free-standing object stands before the wall within `reach` m of `u` along it (it would hide
    what hangs there)."""
    for thing in layout.standing:
        along, _, out = wall.to_wall(np.asarray(thing.center, float))
        if abs(float(along) - u) <= reach + max(thing.size[:2]) / 2 and -0.05 <= float(out) <= 1.5:
            return True
    return False


def _floor_objects(layout: Layout, seed: int) -> list[Standing]:
    """The cabinet, then one of each placed model, from their own random stream (the rest of the seed's
    corridor is as it was without them)."""
    cabinet = furniture_standing("cabinet", *layout.furniture[0])
    assert cabinet is not None

    def clear(corners: np.ndarray) -> bool:
        low, high = corners.min(axis=0) - 0.3, corners.max(axis=0) + 0.3
        return all(high[0] < a[0] or low[0] > b[0] or high[1] < a[1] or low[1] > b[1] for a, b in layout.furniture)

    placed = stand_near_walls(np.random.default_rng([seed, 15]), PLACED_MODELS, layout.walls, floor_z=0.0,
                              items=layout.items, openings=layout.openings, stations=layout.stations, clear=clear)
    return [cabinet, *placed]
