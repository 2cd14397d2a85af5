"""Camera placements: square to the wall, the whole wall in view when the room allows, never behind a wall."""

from __future__ import annotations

import numpy as np

from app.camera import facing_point, facing_wall

CENTRE = np.array([3.0, 1.0, 1.35])
LONG = {"id": "A", "origin": [0, 0, 0], "u": [1, 0, 0], "v": [0, 0, 1], "normal": [0, 1, 0], "width": 12.0,
        "height": 2.7}
OPPOSITE = {"id": "B", "origin": [12, 2, 0], "u": [-1, 0, 0], "v": [0, 0, 1], "normal": [0, -1, 0], "width": 12.0,
            "height": 2.7}


def test_a_wall_in_open_space_is_seen_whole_and_square() -> None:
    position, look_at = facing_wall(LONG, [LONG], CENTRE)
    view = look_at - position
    assert np.allclose(view / np.linalg.norm(view), [0, -1, 0])
    half_width = np.degrees(np.arctan(6.0 / np.linalg.norm(view)))
    assert half_width < 25 * 1.6, "the whole width fits the horizontal field of view"
    assert np.allclose(look_at + CENTRE, [6.0, 0.0, 1.35])


def test_in_a_corridor_the_camera_stays_inside() -> None:
    position, _ = facing_wall(LONG, [LONG, OPPOSITE], CENTRE)
    y = (position + CENTRE)[1]
    assert 0 < y < 2.0, "short of the opposite wall, which would hide this one"


def test_facing_a_point() -> None:
    position, look_at = facing_point(np.array([2.0, 0.0, 1.0]), LONG, CENTRE, distance_m=0.8)
    assert np.allclose(position + CENTRE, [2.0, 0.8, 1.0]) and np.allclose(look_at + CENTRE, [2.0, 0.0, 1.0])
