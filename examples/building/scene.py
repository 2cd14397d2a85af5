"""Triangle meshes and surface appearance of a `Layout`, ready for ray casting.

Each surface knows its albedo at a world point, whether it is glossy (flash highlights) and how noisy the
scanner's range is on it (the tile band is noisy and throws outliers, as polished tiles do for real scanners).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from examples.building.floors import FloorRegion, floor_look
from examples.building.layout import Layout, LayoutWall, Opening, Placed
from examples.building.standing import RADIATOR_ON_FEET, Standing, meshes, model_of
from pipeline.geometry import WallFrame

Albedo = Callable[[np.ndarray], np.ndarray]
"""(n, 3) world points → (n, 3) float colour 0–255."""

WALL_THICKNESS = 0.25
COLOUR_MM_PER_PX = 1.0


@dataclass
class Surface:
    vertices: np.ndarray
    triangles: np.ndarray
    albedo: Albedo
    glossy: bool = False
    range_noise_m: float = 0.002
    outlier_rate: float = 0.0


def build_surfaces(layout: Layout, seed: int) -> list[Surface]:
    rng = np.random.default_rng(seed + 1000)
    paint = np.array([232.0, 229.0, 220.0]) + rng.uniform(-8, 8, 3)
    surfaces: list[Surface] = []
    for wall in layout.walls:
        holes = layout.openings[wall.id]
        bands = [layout.tiles[1:]] if layout.tiles is not None and wall.id == layout.tiles[0] else []
        plain_cuts = holes + [Opening("tiles", *b) for b in bands]
        surfaces.append(mesh(wall_cells(wall, plain_cuts), painted(wall, paint)))
        for u0, v0, u1, v1 in bands:
            surfaces.append(Surface(*quad(wall, u0, v0, u1, v1, 0.0), tiled(wall), glossy=True,
                                    range_noise_m=0.005, outlier_rate=0.03))
        for hole in holes:
            surfaces.extend(opening_surfaces(wall, hole))
    surfaces.extend(_floor_and_ceiling(layout))
    for low, high in layout.furniture:
        surfaces.append(box(low, high, np.array([95.0, 100.0, 108.0])))
    surfaces.extend(standing_surfaces(layout.standing))
    for item in layout.items:
        surfaces.append(component(layout.wall(item.wall), item))
    return surfaces


def standing_surfaces(things: list[Standing]) -> list[Surface]:
    """The meshes of the placed free-standing objects (furniture is drawn as its boxes)."""
    surfaces = []
    for thing in things:
        model = model_of(thing.name)
        for vertices, triangles, colour in ([] if model is None else meshes(model, thing)):
            surfaces.append(Surface(vertices, triangles, uniform(np.array(colour)), glossy=model is RADIATOR_ON_FEET))
    return surfaces


def quad(wall: WallFrame, u0: float, v0: float, u1: float, v1: float,
          depth: float) -> tuple[np.ndarray, np.ndarray]:
    u = np.array([u0, u1, u1, u0])
    v = np.array([v0, v0, v1, v1])
    return wall.to_world(u, v, depth), np.array([[0, 1, 2], [0, 2, 3]])


def wall_cells(wall: LayoutWall, cuts: list[Opening]) -> list[tuple[np.ndarray, np.ndarray]]:
    """The wall rectangle minus `cuts`, as the cells of the grid their edges make."""
    return cells(wall, 0.0, 0.0, wall.width, wall.height, cuts)


def cells(frame: WallFrame, u0: float, v0: float, u1: float, v1: float,
          cuts: list[Opening]) -> list[tuple[np.ndarray, np.ndarray]]:
    """The rectangle [u0, u1] × [v0, v1] of `frame` minus `cuts`, as the cells of the grid their edges make."""
    us = np.unique(np.clip([u0, u1, *[c.u0 for c in cuts], *[c.u1 for c in cuts]], u0, u1))
    vs = np.unique(np.clip([v0, v1, *[c.v0 for c in cuts], *[c.v1 for c in cuts]], v0, v1))
    parts = []
    for a, b in zip(us[:-1], us[1:]):
        for c, d in zip(vs[:-1], vs[1:]):
            mid_u, mid_v = (a + b) / 2, (c + d) / 2
            if not any(o.u0 < mid_u < o.u1 and o.v0 < mid_v < o.v1 for o in cuts):
                parts.append(quad(frame, a, c, b, d, 0.0))
    return parts


def mesh(parts: list[tuple[np.ndarray, np.ndarray]], albedo: Albedo, **kwargs) -> Surface:
    vertices, triangles, base = [], [], 0
    for v, t in parts:
        vertices.append(v)
        triangles.append(t + base)
        base += len(v)
    return Surface(np.concatenate(vertices), np.concatenate(triangles), albedo, **kwargs)


def opening_surfaces(wall: LayoutWall, hole: Opening) -> list[Surface]:
    """Reveals (the wall's thickness around the hole) and, for a closed door, its leaf recessed behind the plane."""
    depth = hole.reveal if hole.reveal is not None else hole.recess if hole.kind == "door" else WALL_THICKNESS
    if depth <= 0:
        return []
    reveal = []
    for u in (hole.u0, hole.u1):
        points = wall.to_world(np.array([u, u, u, u]), np.array([hole.v0, hole.v0, hole.v1, hole.v1]),
                               np.array([0.0, -depth, -depth, 0.0]))
        reveal.append((points, np.array([[0, 1, 2], [0, 2, 3]])))
    top = wall.to_world(np.array([hole.u0, hole.u1, hole.u1, hole.u0]), np.full(4, hole.v1),
                        np.array([0.0, 0.0, -depth, -depth]))
    reveal.append((top, np.array([[0, 1, 2], [0, 2, 3]])))
    if hole.kind == "window":
        bottom = wall.to_world(np.array([hole.u0, hole.u1, hole.u1, hole.u0]), np.full(4, hole.v0),
                               np.array([0.0, 0.0, -depth, -depth]))
        reveal.append((bottom, np.array([[0, 1, 2], [0, 2, 3]])))
    surfaces = [mesh(reveal, uniform(np.array([225.0, 222.0, 214.0])))]
    if hole.kind == "door" and hole.leaf:
        leaf = quad(wall, hole.u0, hole.v0, hole.u1, hole.v1, -hole.recess)
        surfaces.append(Surface(*leaf, wood(wall), glossy=True))
    return surfaces


def _floor_and_ceiling(layout: Layout) -> list[Surface]:
    margin = WALL_THICKNESS
    x = np.array([-margin, layout.length + margin, layout.length + margin, -margin])
    y = np.array([-margin, -margin, layout.width + margin, layout.width + margin])
    floor = np.column_stack([x, y, np.zeros(4)])
    ceiling = np.column_stack([x, y, np.full(4, layout.height)])
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    return [Surface(floor, faces, floor_finish()), Surface(ceiling, faces, uniform(np.array([246.0, 246.0, 244.0])))]


def box(low: np.ndarray, high: np.ndarray, colour: np.ndarray) -> Surface:
    corners = np.array([[low[0] if i & 1 == 0 else high[0], low[1] if i & 2 == 0 else high[1],
                         low[2] if i & 4 == 0 else high[2]] for i in range(8)])
    faces = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                      [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    return Surface(corners, faces, uniform(colour))


def component(wall: LayoutWall, item: Placed) -> Surface:
    """A heightfield of the model's depth over its footprint, coloured by its front image."""
    model = item.model
    width_mm, height_mm = model.size_mm[:2]
    step_mm = max(2.0, max(width_mm, height_mm) / 150.0)
    depth = np.pad(model.depth(step_mm), 1, constant_values=0.0)
    rows, cols = depth.shape
    x_mm = np.clip((np.arange(cols) - 0.5) * step_mm, 0, width_mm)
    y_mm = np.clip((np.arange(rows) - 0.5) * step_mm, 0, height_mm)
    left, top = item.u - width_mm / 2000, item.v + height_mm / 2000
    cos, sin = np.cos(np.radians(item.roll_deg)), np.sin(np.radians(item.roll_deg))
    across = np.broadcast_to(x_mm[None, :] / 1000 - width_mm / 2000, depth.shape)
    over = np.broadcast_to(height_mm / 2000 - y_mm[:, None] / 1000, depth.shape)
    # turned about its centre, counter-clockwise as seen from the room
    grid_u, grid_v = item.u + cos * across - sin * over, item.v + sin * across + cos * over
    vertices = wall.to_world(grid_u.ravel(), grid_v.ravel(), depth.ravel() / 1000)
    index = np.arange(rows * cols).reshape(rows, cols)
    a, b, c, d = index[:-1, :-1], index[:-1, 1:], index[1:, :-1], index[1:, 1:]
    raised = np.maximum.reduce([depth[:-1, :-1], depth[:-1, 1:], depth[1:, :-1], depth[1:, 1:]]) > 0.01
    triangles = np.concatenate([np.stack([a, c, b], -1)[raised], np.stack([b, c, d], -1)[raised]])
    image = model.colour(COLOUR_MM_PER_PX).astype(np.float32)

    def albedo(points: np.ndarray) -> np.ndarray:
        s, t, _ = wall.to_wall(points)
        s, t = item.u + cos * (s - item.u) + sin * (t - item.v), item.v - sin * (s - item.u) + cos * (t - item.v)
        col = np.clip(((s - left) * 1000 / COLOUR_MM_PER_PX).astype(int), 0, image.shape[1] - 1)
        row = np.clip(((top - t) * 1000 / COLOUR_MM_PER_PX).astype(int), 0, image.shape[0] - 1)
        return image[row, col]

    return Surface(vertices, triangles, albedo, glossy=model.glossy)


def uniform(colour: np.ndarray) -> Albedo:
    def albedo(points: np.ndarray) -> np.ndarray:
        return np.broadcast_to(colour, points.shape).copy()

    return albedo


def painted(wall: LayoutWall, paint: np.ndarray) -> Albedo:
    """Matt paint with a faint roller texture."""

    def albedo(points: np.ndarray) -> np.ndarray:
        s, t, _ = wall.to_wall(points)
        texture = 2.0 * np.sin(s * 37.0) * np.sin(t * 23.0)
        return paint + texture[:, None]

    return albedo


def tiled(wall: LayoutWall) -> Albedo:
    """15 cm glazed tiles, each a slightly different tint, with grey grout lines."""

    def albedo(points: np.ndarray) -> np.ndarray:
        s, t, _ = wall.to_wall(points)
        cell_u, cell_v = np.floor(s / 0.15), np.floor(t / 0.15)
        tint = 6.0 * np.sin(cell_u * 12.9898 + cell_v * 78.233)
        colour = np.array([200.0, 222.0, 232.0]) + tint[:, None]
        grout = (np.mod(s, 0.15) < 0.003) | (np.mod(t, 0.15) < 0.003)
        colour[grout] = (150.0, 150.0, 148.0)
        return colour

    return albedo


def wood(wall: LayoutWall) -> Albedo:
    def albedo(points: np.ndarray) -> np.ndarray:
        s, t, _ = wall.to_wall(points)
        grain = 12.0 * np.sin(s * 90.0 + 3.0 * np.sin(t * 7.0))
        return np.array([150.0, 102.0, 62.0]) + grain[:, None]

    return albedo


CORRIDOR_FLOOR = FloorRegion("corridor", "S1", "vinyl", (-1e3, -1e3, 1e3, 1e3), (118.0, 112.0, 104.0), 0.3)
"""The corridor's floor: a taupe vinyl, one of the floor finishes the building's rooms have. It was a speckle
that is none of them, so `asis detect` cut the corridor's one floor into regions of whichever finish each patch
looked nearest."""


def floor_finish() -> Albedo:
    def albedo(points: np.ndarray) -> np.ndarray:
        return floor_look(CORRIDOR_FLOOR, points[:, 0], points[:, 1])

    return albedo

