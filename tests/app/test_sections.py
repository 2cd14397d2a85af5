"""What the views cut and tile, without a browser: the section box of a place, the kept points, the texture
tiles of a long wall."""

from __future__ import annotations

import numpy as np
import pytest

from app.views import Section, place_box, wall_tiles


def _face(id_: str, storey: str, z: float, x0: float, x1: float) -> dict:
    return {"id": id_, "storey": storey, "origin": [x0, 0.0, z], "u": [1.0, 0.0, 0.0], "v": [0.0, 0.0, 1.0],
            "normal": [0.0, 1.0, 0.0], "width": x1 - x0, "height": 2.7}


def test_a_place_is_cut_over_its_lowest_storey_below_the_ceiling() -> None:
    ground, upper = _face("A", "S0", 0.0, 0.0, 6.0), _face("B", "S1", 3.0, 2.0, 9.0)
    low, high = place_box([ground, upper])
    assert low[2] == pytest.approx(-0.3) and high[2] == pytest.approx(2.2), "the ground storey, its ceiling off"
    assert low[0] == pytest.approx(-0.3) and high[0] == pytest.approx(9.3), "every wall of the place in plan"
    low, high = place_box([upper])
    assert low[2] == pytest.approx(2.7) and high[2] == pytest.approx(5.2)


def test_a_section_keeps_the_points_inside_its_box() -> None:
    section = Section((0.0, 0.0, 0.0), (1.0, 1.0, 2.2))
    points = np.array([[0.5, 0.5, 1.0], [0.5, 0.5, 2.6], [1.5, 0.5, 1.0], [0.0, 1.0, 2.2]], np.float32)
    assert section.keep(points).tolist() == [True, False, False, True]


def test_a_long_wall_is_tiled_at_full_resolution() -> None:
    wall = {"width": 12.0, "height": 2.8}
    image = np.zeros((560, 2400, 3), np.uint8)
    tiles = wall_tiles(image, wall)
    assert [t[1].shape[:2] for t in tiles] == [(560, 2048), (560, 352)], "no pixel dropped"
    assert sum(t[2] for t in tiles) == pytest.approx(12.0) and tiles[0][3] == pytest.approx(2.8)
    assert tiles[1][4] == pytest.approx(((2048 + 176) * 0.005, 1.4)), "each tile centred where its pixels are"
