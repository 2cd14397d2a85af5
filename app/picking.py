"""Picking on walls: where a click ray from the browser meets a wall rectangle (point clouds have no click
events in viser, so clicks arrive as rays)."""

from __future__ import annotations

import numpy as np

from pipeline.geometry import WallFrame


def _hits(ray_origin: np.ndarray, ray_direction: np.ndarray, walls: list[dict]
          ) -> list[tuple[float, bool, str, float, float]]:
    """(distance, seen from the front, wall id, u, v) of every wall rectangle the ray meets, nearest first."""
    origin, direction = np.asarray(ray_origin, float), np.asarray(ray_direction, float)
    direction = direction / max(np.linalg.norm(direction), 1e-12)
    hits = []
    for wall in walls:
        frame = WallFrame.from_wall(wall)
        facing = direction @ frame.normal
        if abs(facing) < 1e-9:
            continue  # edge on
        distance = -float(frame.depth_of(origin)) / facing
        if distance <= 0:
            continue
        u, v, _ = (float(c) for c in frame.to_wall(origin + distance * direction))
        if 0 <= u <= wall["width"] and 0 <= v <= wall["height"]:
            hits.append((float(distance), bool(facing < 0), wall["id"], u, v))
    return sorted(hits)


def pick_wall(ray_origin: np.ndarray, ray_direction: np.ndarray, walls: list[dict]
              ) -> tuple[str, float, float] | None:
    """(wall id, u, v) of the nearest wall rectangle the ray hits, world coordinates; None when that wall is
    seen from behind (a wall hides what is beyond it, from either side)."""
    hits = _hits(ray_origin, ray_direction, walls)
    if not hits or not hits[0][1]:
        return None
    return hits[0][2], hits[0][3], hits[0][4]

