"""Picking on walls: where a click ray from the browser meets a wall rectangle (point clouds have no click
events in viser, so clicks arrive as rays)."""

from __future__ import annotations

import numpy as np


def pick_wall(ray_origin: np.ndarray, ray_direction: np.ndarray, walls: list[dict]
              ) -> tuple[str, float, float] | None:
    """(wall id, u, v) of the nearest wall rectangle the ray hits, world coordinates; None when that wall is
    seen from behind (a wall hides what is beyond it, from either side)."""
    origin, direction = np.asarray(ray_origin, float), np.asarray(ray_direction, float)
    direction = direction / max(np.linalg.norm(direction), 1e-12)
    best: tuple[float, bool, str, float, float] | None = None
    for wall in walls:
        normal, corner = np.asarray(wall["normal"], float), np.asarray(wall["origin"], float)
        facing = direction @ normal
        if abs(facing) < 1e-9:
            continue  # edge on
        distance = ((corner - origin) @ normal) / facing
        if distance <= 0:
            continue
        hit = origin + distance * direction - corner
        u, v = float(hit @ np.asarray(wall["u"], float)), float(hit @ np.asarray(wall["v"], float))
        if 0 <= u <= wall["width"] and 0 <= v <= wall["height"] and (best is None or distance < best[0]):
            best = (distance, facing < 0, wall["id"], u, v)
    if best is None or not best[1]:
        return None
    return best[2], best[3], best[4]
