"""A stair rising through the plan band is no wall, and face ends hidden behind it reach their corner."""

from __future__ import annotations

import numpy as np

from pipeline.building.faces import _reach_hidden_corners
from pipeline.building.rooms import PlanGrid, Room, _standing
from pipeline.walls import Wall

CELL = 0.05
GRID = PlanGrid(-1.0, -1.0, CELL, (120, 140))
"""x ∈ [−1, 6), y ∈ [−1, 5)."""


def _mask(*boxes: tuple[float, float, float, float]) -> np.ndarray:
    """The union of (x0, y0, x1, y1) boxes on `GRID`."""
    rows, cols = np.mgrid[:GRID.shape[0], :GRID.shape[1]]
    x, y = GRID.x0 + (cols + 0.5) * CELL, GRID.y0 + (rows + 0.5) * CELL
    mask = np.zeros(GRID.shape, bool)
    for x0, y0, x1, y1 in boxes:
        mask |= (x >= x0) & (x < x1) & (y >= y0) & (y < y1)
    return mask


def _face(normal: tuple[float, float], offset: float, start: float, stop: float) -> Wall:
    n = np.array([*normal, 0.0])
    u = np.cross([0.0, 0.0, 1.0], n)
    return Wall(n * offset + u * start, n, stop - start, 2.7, 1000, 0.001)


def _ends(face: Wall) -> tuple[float, float]:
    start = float(face.u @ face.origin)
    return round(start, 3), round(start + face.width, 3)


def test_a_flight_rising_through_the_band_is_no_wall_but_a_wall_is() -> None:
    rng = np.random.default_rng(0)
    band_low, band_top = 2.33, 2.75
    wall = np.column_stack([np.full(400, 2.0), rng.uniform(0, 3, 400), rng.uniform(band_low, band_top, 400)])
    treads, risers = [], []
    for k, z in enumerate((2.40, 2.58)):  # a tread each 0.26 m, each riser 0.18 m up to it
        x0 = 3.0 + 0.26 * k
        treads.append(np.column_stack([rng.uniform(x0, x0 + 0.26, 200), rng.uniform(0, 1, 200), np.full(200, z)]))
        risers.append(np.column_stack([np.full(50, x0), rng.uniform(0, 1, 50), rng.uniform(z - 0.18, z, 50)]))
    standing = _standing(np.vstack([wall, *treads, *risers]).astype(np.float32), GRID, band_top - band_low)
    row, col, _ = GRID.cells(wall)
    assert standing[row, col].mean() > 0.95
    stair = np.vstack(treads + risers)
    row, col, _ = GRID.cells(stair)
    assert not standing[row, col].any()


def test_face_ends_hidden_behind_a_stair_reach_their_corner() -> None:
    """A room 4 × 3 m whose north-west corner (1.5 × 1 m) a solid flight hides: neither face there reaches it."""
    room = Room("S1-R1", "S1", GRID, _mask((0, 0, 4, 3)) & ~_mask((0, 2, 1.5, 3)))
    north = _face((0, -1), -3.0, 1.5, 4.0)  # y = 3, seen from x = 1.5 on
    west = _face((1, 0), 0.0, 0.0, 2.0)  # x = 0 (u = Z × normal runs towards +y), seen up to y = 2
    east = _face((-1, 0), -4.0, -3.0, 0.0)
    south = _face((0, 1), 0.0, -4.0, 0.0)
    _reach_hidden_corners([north, west, east, south], room)
    assert _ends(north) == (0.0, 4.0)
    assert _ends(west) == (0.0, 3.0)
    assert _ends(east) == (-3.0, 0.0) and _ends(south) == (-4.0, 0.0)


def test_a_face_that_really_ends_keeps_its_end() -> None:
    """An L-shaped room: the face at its reflex corner stops there (the room lies behind its continuation); and
    no end is carried further than 2.5 m."""
    room = Room("S1-R1", "S1", GRID, _mask((0, 0, 4, 2), (0, 2, 2, 4)))
    step = _face((0, -1), -2.0, 2.0, 4.0)  # y = 2 from x = 2 to 4, facing the room's lower arm
    west = _face((1, 0), 0.0, 0.0, 4.0)
    _reach_hidden_corners([step, west], room)
    assert _ends(step) == (2.0, 4.0)

    wide = Room("S1-R1", "S1", GRID, _mask((0, 0, 5.5, 3)))
    north = _face((0, -1), -3.0, 0.0, 2.0)  # 3.5 m short of the east face
    east = _face((-1, 0), -5.5, -3.0, 0.0)
    _reach_hidden_corners([north, east], wide)
    assert _ends(north) == (0.0, 2.0)


def test_an_end_goes_to_the_nearest_face_and_never_past_a_chamfer() -> None:
    """A west wall stepped at y = 1.5 (x = 0 below, x = 1 above): the north face, seen from x = 2.5, is carried to
    the nearer step whatever the faces' order; a 45° chamfer at the north-west corner keeps both ends where
    they are."""
    room = Room("S1-R1", "S1", GRID, _mask((0, 0, 4, 1.5), (1, 1.5, 4, 3)))
    for order in (1, -1):
        north = _face((0, -1), -3.0, 2.5, 4.0)
        low, high = _face((1, 0), 0.0, 0.0, 1.5), _face((1, 0), 1.0, 1.5, 3.0)
        _reach_hidden_corners([north, low, high][::order], room)
        assert _ends(north) == (1.0, 4.0)

    chamfered = Room("S1-R1", "S1", GRID, _mask((0, 0, 4, 3)))
    north = _face((0, -1), -3.0, 1.0, 4.0)
    west = _face((1, 0), 0.0, 0.0, 2.0)
    diagonal = np.array([1.0, -1.0, 0.0]) / np.sqrt(2)  # from (0, 2) to (1, 3), facing the room
    chamfer = Wall(np.array([0.0, 2.0, 0.0]), diagonal, float(np.sqrt(2)), 2.7, 1000, 0.001)
    _reach_hidden_corners([north, west, chamfer], chamfered)
    assert _ends(north) == (1.0, 4.0) and _ends(west) == (0.0, 2.0)
