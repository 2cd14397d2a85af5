"""Triangle meshes of a `House`, for the scanner: the corridor's surfaces (`scene.py`) per room face in its
finishes (`finishes.py`: matte ones drawn on the face, tiles and glass as glossy meshes of their own), plus
floor slabs with the stairwell's void, the flight, its railing, furniture and open door leaves.
"""

from __future__ import annotations

import numpy as np

from examples.building.finishes import GLOSSY, finish_albedo, look
from examples.building.floors import floor_albedo
from examples.building.house import House
from examples.building.layout import Opening
from examples.building.scene import (
    Surface,
    box,
    cells,
    component,
    mesh,
    opening_surfaces,
    standing_surfaces,
    tiled,
    uniform,
    wall_cells,
)
from pipeline.geometry import WallFrame

CEILING = np.array([246.0, 246.0, 244.0])
STAIR = np.array([150.0, 146.0, 140.0])
RAILING = np.array([60.0, 62.0, 66.0])
LEAF = np.array([150.0, 102.0, 62.0])


def build_house_surfaces(house: House) -> list[Surface]:
    """Every surface a scanner in the building can see, each with its appearance."""
    plan = house.plan
    surfaces: list[Surface] = []
    for face in plan.faces:
        holes = plan.openings[face.id]
        regions = [r for r in house.finishes if r.face == face.id]
        matte = [r for r in regions if r.finish not in GLOSSY]
        bands = [(u0, v0, u1, v1) for f, u0, v0, u1, v1 in house.tiles if f == face.id]
        panes = [r for r in regions if r.finish == "glass"]
        cuts = holes + [Opening("tiles", *band) for band in bands] + [Opening("glass", *p.rect) for p in panes]
        surfaces.append(mesh(wall_cells(face, cuts), finish_albedo(face, matte)))
        for u0, v0, u1, v1 in bands:
            if parts := cells(face, u0, v0, u1, v1, holes):
                surfaces.append(mesh(parts, tiled(face), glossy=True, range_noise_m=0.005, outlier_rate=0.03))
        for pane in panes:
            if parts := cells(face, *pane.rect, holes):
                surfaces.append(mesh(parts, _glass(face, pane), glossy=True, range_noise_m=0.004))
        for hole in holes:
            surfaces.extend(opening_surfaces(face, hole))
    surfaces.extend(_slabs(house))
    surfaces.extend(box(low, high, STAIR) for low, high in plan.stair.steps)
    surfaces.extend(box(low, high, RAILING) for low, high in plan.stair.railing)
    surfaces.extend(box(*leaf, LEAF) for leaf, _ in plan.open_leaves)
    surfaces.extend(box(*f.box, np.array(f.colour)) for f in house.furniture)
    surfaces.extend(standing_surfaces(house.standing))
    surfaces.extend(component(house.wall(item.wall), item) for item in house.items)
    return surfaces


def _glass(face: WallFrame, pane):
    def albedo(points: np.ndarray) -> np.ndarray:
        s, t, _ = face.to_wall(points)
        return look(pane, s, t)

    return albedo


def _slabs(house: House) -> list[Surface]:
    """Each storey's floor and ceiling over the whole footprint, the void cut from the ceiling below it and the
    floor above; the void's sides between the storeys (slab edges, the outer wall behind the flight)."""
    plan = house.plan
    lower, upper = plan.storeys
    margin = plan.outer_thickness
    x0, y0, x1, y1 = plan.stair.void
    surfaces = []
    for storey in plan.storeys:
        floor = WallFrame(np.array([0.0, 0.0, storey.floor_z]), np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]),
                          np.array([0.0, 0.0, 1.0]))
        ceiling = WallFrame(np.array([0.0, 0.0, storey.ceiling_z]), np.array([0.0, 1.0, 0.0]),
                            np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, -1.0]))
        floor_holes = [Opening("void", x0, y0, x1, y1)] if storey is upper else []
        ceiling_holes = [Opening("void", y0, x0, y1, x1)] if storey is lower else []
        surfaces.append(mesh(cells(floor, -margin, -margin, plan.length + margin, plan.depth + margin, floor_holes),
                             floor_albedo([r for r in house.floors if r.storey == storey.id])))
        surfaces.append(mesh(cells(ceiling, -margin, -margin, plan.depth + margin, plan.length + margin,
                                   ceiling_holes), uniform(CEILING)))
    z0, z1 = lower.ceiling_z, upper.floor_z
    sides = [((x0, y0), (x1, y0)), ((x1, y0), (x1, y1)), ((x0, y1), (x0, y0)), ((x1, y1), (x0, y1))]
    quads = [_upright(np.array(a), np.array(b), z0, z1) for a, b in sides]
    paint = np.array(plan.room(plan.stair.room_ids[0]).paint)
    surfaces.append(mesh(quads, uniform(paint)))
    return surfaces


def _upright(a: np.ndarray, b: np.ndarray, z0: float, z1: float) -> tuple[np.ndarray, np.ndarray]:
    """A vertical rectangle over the plan segment a → b, from z0 to z1."""
    vertices = np.array([[a[0], a[1], z0], [b[0], b[1], z0], [b[0], b[1], z1], [a[0], a[1], z1]])
    return vertices, np.array([[0, 1, 2], [0, 2, 3]])
