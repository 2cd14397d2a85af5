"""Camera placements for the viewer (viewer coordinates, recentred on the project): a whole wall square on,
close to one element, the plan from above."""

from __future__ import annotations

import numpy as np

from pipeline.models import OrientedBox


def facing_point(point_world: np.ndarray, wall: dict, centre_world: np.ndarray, distance_m: float = 0.8
                 ) -> tuple[np.ndarray, np.ndarray]:
    """(position, look_at) `distance_m` in front of a point on the wall, looking at it square on."""
    target = np.asarray(point_world, float) - centre_world
    return target + np.asarray(wall["normal"], float) * distance_m, target


def facing_box(box: OrientedBox, centre_world: np.ndarray, distance_m: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """(position, look_at) in front of a free-standing object, a little above it, looking at its centre: its
    front is the box's −y side (the box's x runs along the wall behind it, its y toward that wall)."""
    yaw = np.radians(box.yaw_deg)
    front = -np.array([-np.sin(yaw), np.cos(yaw), 0.0])
    target = np.asarray(box.center, float) - centre_world
    return target + front * distance_m + np.array([0.0, 0.0, 0.6 + box.size[2] / 2]), target


WALL_VIEW_FOV_RAD = np.deg2rad(20.0)
"""Narrow, so the wall is seen nearly square on everywhere: a flat picture of it, not a perspective."""
PLAN_VIEW_FOV_RAD = np.deg2rad(30.0)


def _fit_distance(half_width: float, half_height: float, fov_rad: float, aspect: float, margin: float) -> float:
    """How far back a camera of vertical field of view `fov_rad` must be for a rectangle to fill the view
    with `margin` (1.1: a tenth to spare)."""
    return margin * max(half_height, half_width / aspect) / np.tan(fov_rad / 2)


def whole_wall(wall: dict, centre_world: np.ndarray, aspect: float = 1.6, covered: float = 0.0,
               margin: float = 1.15) -> tuple[np.ndarray, np.ndarray]:
    """(position, look_at) square in front of the wall at `WALL_VIEW_FOV_RAD`, far enough back for the whole
    wall with `margin` around it in the part of the canvas (of `aspect`) that the control panel, covering
    the right `covered` share of its width, leaves free (the wall view hides everything in between)."""
    origin, u, v, normal = (np.asarray(wall[k], float) for k in ("origin", "u", "v", "normal"))
    middle = origin + u * wall["width"] / 2 + v * wall["height"] / 2
    free = aspect * (1.0 - covered)
    distance = _fit_distance(wall["width"] / 2, wall["height"] / 2, WALL_VIEW_FOV_RAD, free, margin)
    shift = u * covered * distance * np.tan(WALL_VIEW_FOV_RAD / 2) * aspect  # the image's right is u
    return middle + shift + normal * distance - centre_world, middle + shift - centre_world


def close_to(point_world: np.ndarray, wall: dict, centre_world: np.ndarray, field_m: float = 0.6
             ) -> tuple[np.ndarray, np.ndarray]:
    """(position, look_at) square on to a point of the wall at `WALL_VIEW_FOV_RAD`, seeing `field_m` of the
    wall's height around it."""
    distance = _fit_distance(0.0, field_m / 2, WALL_VIEW_FOV_RAD, 1.0, 1.0)
    return facing_point(point_world, wall, centre_world, distance)


def from_above(low: np.ndarray, high: np.ndarray, aspect: float = 1.6, covered: float = 0.0
               ) -> tuple[np.ndarray, np.ndarray]:
    """(position, look_at) over the plan box (low, high: x, y, z, viewer frame), looking down at
    `PLAN_VIEW_FOV_RAD` with north (+y) up, the box in the part of the canvas the control panel leaves free
    (see `whole_wall`); a hair off the vertical, where orbit controls are undefined."""
    middle = (np.asarray(low, float) + np.asarray(high, float)) / 2
    half = (np.asarray(high, float) - np.asarray(low, float)) / 2
    distance = _fit_distance(half[0], half[1], PLAN_VIEW_FOV_RAD, aspect * (1.0 - covered), 1.1)
    middle[0] += covered * distance * np.tan(PLAN_VIEW_FOV_RAD / 2) * aspect
    return middle + np.array([0.0, -1e-3 * distance, distance]), middle


def over_a_corner(low: np.ndarray, high: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(position, look_at) framing the whole box from above one corner, as point-cloud viewers open: the
    building (or the chosen place) at a glance, at viser's default 50° field of view."""
    radius = float(np.linalg.norm(high - low)) / 2
    direction = np.array([-0.55, -0.75, 0.65])
    distance = 1.1 * radius / np.tan(np.deg2rad(25.0))
    return (low + high) / 2 + direction / np.linalg.norm(direction) * distance, (low + high) / 2
