"""Click rays meet the right wall at the right place, only from the room side."""

from __future__ import annotations

import numpy as np
import pytest

from app.picking import pick_wall

WALLS = [
    {"id": "W1", "origin": [4, 0, 0], "u": [-1, 0, 0], "v": [0, 0, 1], "normal": [0, 1, 0], "width": 4, "height": 2.7},
    {"id": "W2", "origin": [0, 3, 0], "u": [1, 0, 0], "v": [0, 0, 1], "normal": [0, -1, 0], "width": 4, "height": 2.7},
]


def test_ray_hits_the_wall_it_points_at() -> None:
    wall, u, v = pick_wall(np.array([1.0, 1.5, 1.6]), np.array([0.0, -1.0, -0.2]), WALLS)
    assert wall == "W1"
    assert u == pytest.approx(3.0) and v == pytest.approx(1.6 - 0.3)


def test_nearest_wall_wins_and_behind_is_ignored() -> None:
    assert pick_wall(np.array([1.0, 1.0, 1.0]), np.array([0.0, 1.0, 0.0]), WALLS)[0] == "W2"
    assert pick_wall(np.array([1.0, -1.0, 1.0]), np.array([0.0, 1.0, 0.0]), WALLS) is None  # behind W1
    assert pick_wall(np.array([1.0, 1.0, 5.0]), np.array([0.0, 1.0, 0.0]), WALLS) is None  # above both
