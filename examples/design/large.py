"""A large federated design — a grid of rooms over several storeys — for benchmarks that read and type designs.

The same two files as `write_federated_design` (ARCH.ifc in metres with walls, slabs, spaces and fire-safety
items, ELEC.ifc in feet with sockets, switches and devices the library lacks), written by the same code, at the
scale of a large building: hundreds of walls, thousands of devices. Each storey is a grid of rooms; every wall
segment between two grid nodes is one wall (a partition between two rooms, or an outer wall). Devices are
spread over the faces at their usual mounting heights, one per slot along the face, in the proportions of the
example building; no deviations are planted (every library device is `found` against `truth.json`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from examples.building.house_truth import WALLS_TRUTH_FILE
from examples.design.building import GROUND_SLAB_M, design_building
from examples.design.devices import Intent, built_intents, place_devices
from examples.design.families import FAMILIES
from examples.design.federated import TRUTH_FILE, write_design
from examples.design.frame import SiteFrame
from examples.design.truth import FederatedTruth
from pipeline.geometry import WallFrame
from pipeline.models import (
    BuildingTruth,
    TruthFace,
    TruthFinish,
    TruthRoom,
    TruthStorey,
    TruthWallBody,
)

OUTER_M = 0.25
PARTITION_M = 0.1
STOREY_M = (2.8, GROUND_SLAB_M)
"""Floor to ceiling, ceiling to the next floor."""
SLOT_M = 0.3
"""Devices along a face are at least this far apart."""
MOUNTING = {  # kind: (share of wall devices, height of the centre over the floor, metres)
    "socket_1gang": (17, 0.3), "socket_2gang": (12, 0.3), "socket_3gang": (6, 0.3), "switch_1gang": (22, 1.05),
    "switch_3gang": (9, 1.05), "extinguisher": (6, 0.7), "extinguisher_sign": (6, 1.6), "exit_sign": (5, 2.2),
    "call_point": (4, 1.4), "call_point_sign": (4, 1.7), "data_outlet": (9, 0.3), "thermostat": (9, 1.5)}
WALLS_PER_STOREY = 160
SMOKE_SHARE = 0.12
"""Of the components: smoke detectors, one per room at most."""


@dataclass(frozen=True)
class Grid:
    storeys: int
    columns: int
    rows: int

    @property
    def walls(self) -> int:
        """Segments between grid nodes over all storeys."""
        return self.storeys * (self.columns * (self.rows + 1) + self.rows * (self.columns + 1))


def write_large_federation(out: Path, *, walls: int = 500, components: int = 5000, seed: int = 0) -> FederatedTruth:
    """Write `ARCH.ifc`, `ELEC.ifc`, `design_truth.json` and the building's `walls_truth.json` and `truth.json`
    into `out`, for a grid building of about `walls` walls carrying exactly `components` devices.

    Args:
        out: The folder to write (the files appear together or not at all).
        walls: Walls wanted; the building has the grid's nearest count (`len(truth.walls)`), within a few %.
        components: Devices in the two files together, smoke detectors on the ceilings included.
        seed: Chooses the rooms' sizes, the devices' kinds and slots and their placing.

    Returns:
        The design truth (every library device found, the others not checked).

    Raises:
        ValueError: `walls` or `components` is below 4 / 1, or more components than the walls have room for.
    """
    if walls < 4 or components < 1:
        raise ValueError(f"a large federation needs at least 4 walls and 1 component, not {walls} and {components}")
    rng = np.random.default_rng(seed)
    truth = grid_building(nearest_grid(walls), rng)
    building = design_building(truth)
    rooms = len(truth.rooms)
    smoke = min(rooms, round(components * SMOKE_SHARE))
    objects, unchecked = _wall_devices(truth, components - smoke, rng)
    intents = built_intents(objects, building) + unchecked
    for room in building.rooms[:smoke]:
        storey = building.storey(room.storey)
        intents.append(Intent("smoke_detector", room.storey, None, np.append(room.polygon.mean(axis=0),
                                                                              storey.ceiling_z),
                              np.array([0.0, 0.0, -1.0]), np.array([1.0, 0.0, 0.0]),
                              FAMILIES["smoke_detector"][0].size_m, "not_checked"))
    also = {WALLS_TRUTH_FILE: truth.model_dump_json(indent=1), TRUTH_FILE: json.dumps({"objects": objects}, indent=1)}
    return write_design(Path(out), building, place_devices(intents, building, rng), [], SiteFrame.checked(None),
                        seed=seed, also=also)


def nearest_grid(walls: int) -> Grid:
    """The grid of rooms (storeys × columns × rows) with about `walls` walls (within 2 % when one is), on about
    one storey per `WALLS_PER_STOREY` walls, its rooms as near a square plan as that allows."""
    storeys = min(10, max(1, round(walls / WALLS_PER_STOREY)))
    grids = (Grid(count, columns, rows) for count in range(1, 11) for columns in range(1, 80)
             for rows in range(columns, 2 * columns + 2))

    def badness(grid: Grid) -> tuple[bool, int, int, int]:
        off = abs(grid.walls - walls)
        return off > 0.02 * walls, abs(grid.storeys - storeys), off, grid.rows - grid.columns

    return min(grids, key=badness)


def grid_building(grid: Grid, rng: np.random.Generator) -> BuildingTruth:
    """A building truth of `grid`: rooms of 3–5 m by 3–4.5 m, partitions between them, outer walls around."""
    widths, depths = rng.uniform(3.0, 5.0, grid.columns), rng.uniform(3.0, 4.5, grid.rows)
    x0 = np.concatenate([[0.0], np.cumsum(widths + PARTITION_M)[:-1]])
    y0 = np.concatenate([[0.0], np.cumsum(depths + PARTITION_M)[:-1]])
    storeys, rooms, faces = [], [], []
    for level in range(grid.storeys):
        storey = f"S{level + 1}"
        floor = level * sum(STOREY_M)
        storeys.append(TruthStorey(id=storey, name=f"Storey {level + 1}", floor_z=floor, ceiling_z=floor + STOREY_M[0]))
        for i in range(grid.columns):
            for j in range(grid.rows):
                room = f"{storey}-R{i + 1}-{j + 1}"
                xs, ys = (x0[i], x0[i] + widths[i]), (y0[j], y0[j] + depths[j])
                rooms.append(TruthRoom(id=room, storey=storey, name=f"Office {level + 1}.{i + 1:02d}{j + 1:02d}",
                                       kind="office", polygon=[(xs[0], ys[0]), (xs[1], ys[0]), (xs[1], ys[1]),
                                                               (xs[0], ys[1])],
                                       finish=TruthFinish(paint=(235, 233, 228))))
                sides = {  # side: (wall (horizontal line j, vertical line i), normal into the room, line, extent)
                    "S": (f"H{i + 1}-{j}", (0.0, 1.0), ys[0], xs, j == 0),
                    "N": (f"H{i + 1}-{j + 1}", (0.0, -1.0), ys[1], xs, j + 1 == grid.rows),
                    "W": (f"V{i}-{j + 1}", (1.0, 0.0), xs[0], ys, i == 0),
                    "E": (f"V{i + 1}-{j + 1}", (-1.0, 0.0), xs[1], ys, i + 1 == grid.columns)}
                for side, (wall, normal, line, extent, outer) in sides.items():
                    faces.append(_face(f"{room}-{side}", f"{storey}-{wall}", storey, room, normal, line, extent,
                                       floor, OUTER_M if outer else PARTITION_M))
    by_wall: dict[str, list[TruthFace]] = {}
    for face in faces:
        by_wall.setdefault(face.wall, []).append(face)
    bodies = [TruthWallBody(id=wall, storey=sides_of[0].storey, faces=[f.id for f in sides_of],
                            thickness=sides_of[0].thickness, outer=len(sides_of) == 1)
              for wall, sides_of in by_wall.items()]
    return BuildingTruth(storeys=storeys, rooms=rooms, faces=faces, walls=bodies)


def _face(face_id: str, wall: str, storey: str, room: str, normal: tuple[float, float], line: float,
          extent: tuple[float, float], floor: float, thickness: float) -> TruthFace:
    """The face of `room` on a grid line (x = line for a normal along x, else y = line), seen from the room."""
    u = np.cross([0.0, 0.0, 1.0], [normal[0], normal[1], 0.0])
    along = 0 if normal[0] == 0 else 1  # the coordinate the face runs along
    corner = np.zeros(3)
    corner[along] = extent[0] if u[along] > 0 else extent[1]
    corner[1 - along], corner[2] = line, floor
    x, y, z = (float(c) for c in corner)
    ux, uy, uz = (float(c) + 0.0 for c in u)  # + 0.0: no -0.0 in the file
    return TruthFace(id=face_id, wall=wall, storey=storey, room=room, origin=(x, y, z), u=(ux, uy, uz),
                     normal=(normal[0], normal[1], 0.0), width=float(extent[1] - extent[0]), height=STOREY_M[0],
                     thickness=thickness)


def _wall_devices(truth: BuildingTruth, count: int, rng: np.random.Generator) -> tuple[list[dict], list[Intent]]:
    """`count` wall devices in free slots: truth objects for the library kinds, intents for the others."""
    slots = [(face, along) for face in truth.faces
             for along in np.arange(SLOT_M, face.width - SLOT_M / 2, SLOT_M)]
    if count > len(slots):
        raise ValueError(f"{count} wall components do not fit on {len(truth.walls)} walls (at most {len(slots)})")
    kinds = list(MOUNTING)
    shares = np.array([MOUNTING[kind][0] for kind in kinds], float)
    chosen = np.sort(rng.choice(len(slots), size=count, replace=False))
    drawn = rng.choice(len(kinds), size=count, p=shares / shares.sum())
    objects: list[dict] = []
    unchecked: list[Intent] = []
    for slot, kind_index in zip(chosen, drawn):
        face, along = slots[slot]
        kind = kinds[kind_index]
        frame = WallFrame.from_wall(face)
        centre = frame.to_world(along, MOUNTING[kind][1])  # a face's origin is on its floor
        size = FAMILIES[kind][0].size_m
        if FAMILIES[kind][0].library:
            objects.append({"id": f"L{len(objects) + 1:05d}", "type": kind, "center": centre.tolist(),
                            "wall": face.id, "normal": list(face.normal), "size": [*size, 0.01],
                            "storey": face.storey, "room": face.room})
        else:
            unchecked.append(Intent(kind, face.storey, face.id, centre, frame.normal, frame.u, size, "not_checked"))
    return objects, unchecked
