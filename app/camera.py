"""Camera placements for the viewer: facing a wall, or close to one element on it (viewer coordinates,
recentred on the project)."""

from __future__ import annotations

import numpy as np

from app.picking import free_distance

_VERTICAL_FOV_RAD = np.deg2rad(50.0)
"""viser's default camera field of view."""


def facing_wall(wall: dict, walls: list[dict], centre_world: np.ndarray, aspect: float = 1.6
                ) -> tuple[np.ndarray, np.ndarray]:
    """(position, look_at) square in front of the wall's middle: far enough back for the whole wall to fit,
    but inside the room (short of the wall opposite, which would otherwise hide it)."""
    origin, u, v, normal = (np.asarray(wall[k], float) for k in ("origin", "u", "v", "normal"))
    middle = origin + u * wall["width"] / 2 + v * wall["height"] / 2
    fit = 1.1 * max(wall["height"] / 2, wall["width"] / 2 / aspect) / np.tan(_VERTICAL_FOV_RAD / 2)
    others = [w for w in walls if w["id"] != wall["id"]]
    distance = min(fit, 0.85 * free_distance(middle + normal * 1e-3, normal, others))
    return middle + normal * distance - centre_world, middle - centre_world


def facing_point(point_world: np.ndarray, wall: dict, centre_world: np.ndarray, distance_m: float = 0.8
                 ) -> tuple[np.ndarray, np.ndarray]:
    """(position, look_at) `distance_m` in front of a point on the wall, looking at it square on."""
    target = np.asarray(point_world, float) - centre_world
    return target + np.asarray(wall["normal"], float) * distance_m, target
