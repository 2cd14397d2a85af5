"""Camera placements: the whole wall square on at the wall view's narrow field, close to one element, the plan
from above."""

from __future__ import annotations

import numpy as np

from app.camera import WALL_VIEW_FOV_RAD, close_to, facing_point, from_above, whole_wall

CENTRE = np.array([3.0, 1.0, 1.35])
LONG = {"id": "A", "origin": [0, 0, 0], "u": [1, 0, 0], "v": [0, 0, 1], "normal": [0, 1, 0], "width": 12.0,
        "height": 2.7}


def _corners_in_view(wall: dict, position: np.ndarray, look_at: np.ndarray, aspect: float) -> np.ndarray:
    """The wall's corners in normalised image coordinates (−1…1 is inside) of a camera with the wall view's
    field of view, up +z."""
    forward = (look_at - position) / np.linalg.norm(look_at - position)
    right = np.cross(forward, [0, 0, 1])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    origin, u, v = (np.asarray(wall[k], float) for k in ("origin", "u", "v"))
    corners = [origin + u * s * wall["width"] + v * t * wall["height"] for s in (0, 1) for t in (0, 1)]
    half = np.tan(WALL_VIEW_FOV_RAD / 2)
    out = []
    for corner in corners:
        ray = corner - CENTRE - position
        depth = ray @ forward
        out.append((ray @ right / depth / (half * aspect), ray @ up / depth / half))
    return np.array(out)


def test_the_whole_wall_fits_square_on() -> None:
    for aspect in (1.0, 1.6, 2.2):
        position, look_at = whole_wall(LONG, CENTRE, aspect)
        view = look_at - position
        assert np.allclose(view / np.linalg.norm(view), [0, -1, 0]), "square to the wall"
        assert np.allclose(look_at + CENTRE, [6.0, 0.0, 1.35])
        corners = np.abs(_corners_in_view(LONG, position, look_at, aspect))
        assert corners.max() < 1.0, "all four corners inside the picture"
        assert corners.max() > 0.8, "and the wall fills it: no more than a margin around"


def test_close_to_an_element_sees_a_hand_span_around_it() -> None:
    position, look_at = close_to(np.array([2.0, 0.0, 1.0]), LONG, CENTRE)
    distance = np.linalg.norm(position - look_at)
    seen_height = 2 * distance * np.tan(WALL_VIEW_FOV_RAD / 2)
    assert abs(seen_height - 0.6) < 1e-6 and np.allclose(look_at + CENTRE, [2.0, 0.0, 1.0])


def test_facing_a_point() -> None:
    position, look_at = facing_point(np.array([2.0, 0.0, 1.0]), LONG, CENTRE, distance_m=0.8)
    assert np.allclose(position + CENTRE, [2.0, 0.8, 1.0]) and np.allclose(look_at + CENTRE, [2.0, 0.0, 1.0])


def test_the_plan_is_seen_from_above_whole() -> None:
    low, high = np.array([0.0, 0.0, 0.0]), np.array([20.0, 8.0, 0.0])
    position, look_at = from_above(low, high, aspect=1.6)
    assert np.allclose(look_at, [10.0, 4.0, 0.0])
    view = (look_at - position) / np.linalg.norm(look_at - position)
    assert view[2] < -0.999, "looking down"
    height = position[2]
    assert height * np.tan(np.deg2rad(15.0)) * 1.6 >= 10.0, "the plan's width fits"
