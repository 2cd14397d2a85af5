"""Planted scenes for tests: a box room of noisy planes at any orientation, and single walls."""

from __future__ import annotations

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


def planted_wall_set(walls: int, library: Library, *, width_m: float = 2.0, height_m: float = 1.2,
                     per_wall: int = 3, pixel_size_m: float = 0.005, seed: int = 0) -> WallSet:
    """`walls` orthoimages of plain walls (`width_m` × `height_m`) with `per_wall` of the library's objects
    pasted at random places, colour and relief, on a noisy background: detection input without scanning."""
    rng = np.random.default_rng(seed)
    templates = library.templates(pixel_size_m)
    shape = (round(height_m / pixel_size_m), round(width_m / pixel_size_m))
    images = []
    for k in range(walls):
        wall = Wall(np.array([k * (width_m + 1.0), 0.0, 0.0]), np.array([0.0, 1.0, 0.0]), width_m, height_m,
                    shape[0] * shape[1], 0.001, f"W{k + 1}")
        rgb = np.clip(rng.normal(215, 3, (*shape, 3)), 0, 255).astype(np.uint8)
        depth = rng.normal(0, 0.3, shape).astype(np.float32)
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
        valid = np.ones(shape, bool)
        images.append(WallImage(wall.record(np.zeros(3)), wall, rgb, rgb.copy(), depth,
                                np.ones(shape, np.uint16), valid, valid.copy(), np.zeros(shape, bool)))
    return WallSet(images, 0.0, height_m)
