"""Floor finishes of the example building, per room, and how each looks to the scanner.

Each room's floor is one finish by its kind (tiles in bathrooms, parquet or carpet in offices and meeting rooms,
vinyl or tiles in corridors and kitchens, polished concrete in the stairwell and some stores); some rooms add a
second region on top: a carpet mat inside a corridor's entrance, a tiled strip along a kitchen wall. Every
building has every finish (a room is changed when one is missing). Regions are rectangles in plan metres,
painted in order, so the truth is exact. Looks vary by room and seed (tones, tile and plank sizes); everything
is drawn from its own random stream, so the rest of the building is the same as without floor finishes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from examples.building.finishes import cell_hash
from examples.building.plan import Plan, Room
from pipeline.finishes.classes import FLOOR_FINISHES, FloorFinish

Rect = tuple[float, float, float, float]
"""(x0, y0, x1, y1), plan metres."""

TILE_COLOURS = ((214.0, 206.0, 190.0), (170.0, 172.0, 176.0), (186.0, 120.0, 92.0), (226.0, 226.0, 222.0))
WOOD_TONES = ((196.0, 150.0, 100.0), (168.0, 120.0, 76.0), (140.0, 96.0, 60.0), (206.0, 170.0, 124.0))
CARPET_COLOURS = ((92.0, 96.0, 104.0), (70.0, 84.0, 120.0), (96.0, 110.0, 86.0), (120.0, 96.0, 84.0))
VINYL_COLOURS = ((190.0, 196.0, 188.0), (150.0, 170.0, 190.0), (200.0, 186.0, 160.0), (160.0, 160.0, 156.0))
UNDER_WALLS = (118.0, 112.0, 104.0)
"""The slab under the walls (no room's floor), which no scanner sees from a room."""


@dataclass(frozen=True)
class FloorRegion:
    """One rectangle of a room's floor in one finish, with what its look depends on."""

    room: str
    storey: str
    finish: FloorFinish
    rect: Rect
    colour: tuple[float, float, float]
    """Base colour, RGB 0–255."""
    scale_m: float = 0.3
    """Tile edge, plank width, or the mottle's size."""
    along_x: bool = True
    """Parquet planks run along x (else along y)."""


def plan_floors(plan: Plan, seed: int) -> list[FloorRegion]:
    """Every room's floor regions in painting order: each room's base finish, then mats and strips."""
    rng = np.random.default_rng([seed, 21])
    bases = _base_floors(plan, rng)
    regions: list[FloorRegion] = []
    for room in plan.rooms:
        regions.append(_region(room, bases[room.id], (room.x0, room.y0, room.x1, room.y1), rng))
        if room.kind == "corridor" and rng.random() < 0.6:
            length = float(rng.uniform(1.2, 1.8))
            at_start = rng.random() < 0.5
            x0 = room.x0 + 0.3 if at_start else room.x1 - 0.3 - length
            mat: FloorFinish = "carpet" if bases[room.id] != "carpet" else "floor_tiles"
            margin = float(rng.uniform(0.15, 0.3))
            regions.append(_region(room, mat, (x0, room.y0 + margin, x0 + length, room.y1 - margin), rng))
        if room.kind == "kitchen" and bases[room.id] != "floor_tiles":
            width = float(rng.uniform(0.7, 1.0))
            regions.append(_region(room, "floor_tiles", (room.x0, room.y0, room.x1, room.y0 + width), rng))
    return regions


def _base_floors(plan: Plan, rng: np.random.Generator) -> dict[str, FloorFinish]:
    choices: dict[str, tuple[FloorFinish, ...]] = {
        "bathroom": ("floor_tiles",), "kitchen": ("vinyl", "floor_tiles"), "corridor": ("vinyl", "floor_tiles"),
        "office": ("carpet", "parquet", "vinyl"), "meeting": ("parquet", "carpet"),
        "storage": ("polished_concrete", "vinyl"), "stair": ("polished_concrete",)}
    bases: dict[str, FloorFinish] = {}
    for room in plan.rooms:
        options = choices.get(room.kind, ("vinyl",))
        bases[room.id] = options[int(rng.integers(len(options)))]
    changeable = [r.id for r in plan.rooms if r.kind in ("office", "meeting", "storage")]
    for finish in FLOOR_FINISHES:  # every finish somewhere: an office or store takes a missing one
        if finish not in bases.values() and changeable:
            counts = {f: list(bases.values()).count(f) for f in FLOOR_FINISHES}
            spare = [r for r in changeable if counts[bases[r]] > 1] or changeable
            bases[spare[int(rng.integers(len(spare)))]] = finish
    return bases


def _region(room: Room, finish: FloorFinish, rect: Rect, rng: np.random.Generator) -> FloorRegion:
    def pick(options: tuple[tuple[float, float, float], ...]) -> tuple[float, float, float]:
        colour = np.array(options[int(rng.integers(len(options)))]) + rng.uniform(-8, 8, 3)
        return float(colour[0]), float(colour[1]), float(colour[2])

    along = bool(rng.random() < 0.5)
    if finish == "floor_tiles":
        return FloorRegion(room.id, room.storey, finish, rect, pick(TILE_COLOURS), float(rng.uniform(0.3, 0.6)))
    if finish == "parquet":
        return FloorRegion(room.id, room.storey, finish, rect, pick(WOOD_TONES), float(rng.uniform(0.08, 0.14)),
                           along)
    if finish == "carpet":
        return FloorRegion(room.id, room.storey, finish, rect, pick(CARPET_COLOURS), 0.0)
    if finish == "vinyl":
        return FloorRegion(room.id, room.storey, finish, rect, pick(VINYL_COLOURS), float(rng.uniform(0.2, 0.4)))
    grey = float(rng.uniform(140, 175))
    return FloorRegion(room.id, room.storey, finish, rect, (grey + 2, grey, grey - 3), float(rng.uniform(0.1, 0.2)))


def floor_albedo(regions: list[FloorRegion]):
    """Albedo (n, 3) → (n, 3) of a storey's floor slab: each point in the look of the last region holding it."""
    def albedo(points: np.ndarray) -> np.ndarray:
        x, y = points[:, 0], points[:, 1]
        colour = np.broadcast_to(np.array(UNDER_WALLS), points.shape).copy()
        for region in regions:
            x0, y0, x1, y1 = region.rect
            inside = (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)
            if inside.any():
                colour[inside] = floor_look(region, x[inside], y[inside])
        return colour

    return albedo


def floor_look(region: FloorRegion, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(n, 3) colour of `region` at plan coordinates x, y (metres)."""
    base = np.array(region.colour)
    finish = region.finish
    if finish == "floor_tiles":  # a tint per tile, grout lines 5 mm wide
        pitch = region.scale_m
        tint = 10.0 * np.sin(np.floor(x / pitch) * 12.9898 + np.floor(y / pitch) * 78.233)
        colour = base + tint[:, None]
        grout = (np.mod(x, pitch) < 0.005) | (np.mod(y, pitch) < 0.005)
        colour[grout] = base * 0.55
        return colour
    if finish == "parquet":  # planks of a tone each, staggered ends, grain along them, dark joints
        across, along = (y, x) if region.along_x else (x, y)
        row = np.floor(across / region.scale_m)
        plank = np.floor((along + 0.37 * row) / 0.9)
        tone = 16.0 * np.sin(row * 12.9898 + plank * 4.1 + 3.1)
        grain = 8.0 * np.sin(across * 180.0 + 3.0 * np.sin(along * 9.0 + row))
        colour = base + (tone + grain)[:, None] * np.array([1.0, 0.8, 0.6])
        joint = (np.mod(across, region.scale_m) < 0.003) | (np.mod(along + 0.37 * row, 0.9) < 0.003)
        colour[joint] = base * 0.5
        return colour
    if finish == "carpet":  # fine fuzz of fibres, 2 mm, and a faint pile shading
        fuzz = 40.0 * (cell_hash(x, y, 0.002) - 0.5)
        pile = 4.0 * np.sin(x * 7.0 + 2.0 * np.sin(y * 5.0))
        return base + (fuzz + pile)[:, None]
    if finish == "vinyl":  # smooth, a soft mottle over tens of centimetres
        size = region.scale_m
        mottle = 5.0 * np.sin(x / size * 2.3 + 1.1) * np.sin(y / size * 1.7) + 3.0 * np.sin((x + y) / size * 3.7)
        return base + mottle[:, None]
    # polished concrete: clouds of a few decimetres, aggregate speckle of a few millimetres, a few dark pores
    size = region.scale_m
    cloud = 9.0 * np.sin(x / size * 1.9 + 0.4) * np.sin(y / size * 2.3 + 1.3) + 6.0 * np.sin((x - y) / size * 3.1)
    grain = 16.0 * (cell_hash(x, y, 0.004) - 0.5)
    colour = base + (cloud + grain)[:, None]
    pores = cell_hash(x + 0.5, y, 0.012) < 0.04
    colour[pores] = base * 0.6
    return colour
