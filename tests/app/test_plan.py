"""The plan view's faces and clicks: counts by status, both faces of a partition told apart, misses ignored; the
floors' finish maps placed where their storeys' floors are."""

from __future__ import annotations

import numpy as np
import pytest

from app.plan import FLOOR_BELOW_M, INSET_M, picked_face, picked_floor, plan_faces, plan_floors
from pipeline.finishes.classes import FLOOR_FINISHES, FLOOR_LEGEND
from pipeline.finishes.record import FinishMap, FinishRegion, FloorFinishes
from tests.app.conftest import detection

# a 4 m partition along x at y = 0, seen from both sides (faces 0.1 m apart), and a wall along y at x = 6
SOUTH = {"id": "P-south", "origin": [0, -0.05, 0], "u": [1, 0, 0], "v": [0, 0, 1], "normal": [0, -1, 0],
         "width": 4.0, "height": 2.6}
NORTH = {"id": "P-north", "origin": [4, 0.05, 0], "u": [-1, 0, 0], "v": [0, 0, 1], "normal": [0, 1, 0],
         "width": 4.0, "height": 2.6}
EAST = {"id": "E", "origin": [6, -3, 0], "u": [0, 1, 0], "v": [0, 0, 1], "normal": [-1, 0, 0], "width": 6.0,
        "height": 2.6}


def _down_at(x: float, y: float) -> tuple[np.ndarray, np.ndarray]:
    return np.array([x, y, 20.0]), np.array([0.0, 0.0, -1.0])


def test_faces_count_their_elements_by_status() -> None:
    elements = [detection("a", "P-south"), detection("b", "P-south", "confirmed"), detection("c", "E", "rejected")]
    faces = {f.wall: f for f in plan_faces([SOUTH, NORTH, EAST], elements)}
    assert faces["P-south"].counts == (1, 1, 0) and faces["E"].counts == (0, 0, 1)
    assert faces["P-north"].counts == (0, 0, 0)
    assert faces["P-south"].label == "P-south: 1 open · 1 ✓ · 0 ✗"
    assert len({faces[w].colour for w in faces}) == 3, "open, done and empty faces differ in colour"


def test_a_click_picks_the_face_on_its_side_of_a_partition() -> None:
    faces = plan_faces([SOUTH, NORTH, EAST], [])
    assert np.allclose(faces[0].start[:2], [0, -0.05 - INSET_M]), "drawn into its own room"
    assert picked_face(faces, *_down_at(2.0, -0.2)) == "P-south"
    assert picked_face(faces, *_down_at(2.0, 0.2)) == "P-north"
    assert picked_face(faces, *_down_at(5.9, 2.0)) == "E"
    assert picked_face(faces, *_down_at(2.0, 2.5)) is None, "far from every face"
    assert picked_face(faces, np.array([2.0, 0.0, 20.0]), np.array([0.0, 0.0, 1.0])) is None, "looking up"


def _floor(storey: str, z: float) -> tuple[FloorFinishes, FinishMap]:
    """A 3 m × 2 m floor from (10, 20): carpet in the west 2 m, vinyl in the east 1 m."""
    labels = np.ones((100, 150), np.int32)
    labels[:, 100:] = 2
    regions = (FinishRegion(id=1, finish="carpet", confidence=0.9, area_m2=4.0),
               FinishRegion(id=2, finish="vinyl", confidence=0.8, area_m2=2.0))
    record = FloorFinishes(storey=storey, origin=(10.0, 20.0, z), cell_size_m=0.02, regions=[])
    return record, FinishMap(f"floor-{storey}", 0.02, 2.01, labels, regions, FLOOR_FINISHES)


def test_a_floor_lies_under_its_storey_with_its_finishes_where_they_are() -> None:
    floors = [_floor("S1", 0.0), _floor("S2", 3.0)]
    drawn = plan_floors(floors, {"S2"})
    assert [f.storey for f in drawn] == ["S2"], "only the storeys of the place chosen"
    floor = drawn[0]
    assert (floor.width_m, floor.height_m) == (3.0, 2.0)
    # the label image's top edge is at y0 + top_m (2.01 m): it spans y 20.01 … 22.01
    np.testing.assert_allclose(floor.centre, [11.5, 21.01, 3.0 - FLOOR_BELOW_M])
    h, w = floor.rgba.shape[:2]
    west, east = floor.rgba[h // 2, w // 3, :3], floor.rgba[h // 2, w - 5, :3]  # x = 11, x = 12.9
    assert tuple(west) == FLOOR_LEGEND["carpet"] and tuple(east) == FLOOR_LEGEND["vinyl"]
    assert set(floor.legend) == {"carpet", "vinyl"}
    assert len(plan_floors(floors)) == 2


def test_a_click_on_the_plan_picks_the_floor_point_of_the_storey_seen_from_above() -> None:
    lower, upper = _floor("S1", 0.0), _floor("S2", 3.0)
    upper[1].labels[:, 120:] = 0  # S2's floor unseen east of x = 12.4: S1's shows through there
    floors = [lower, upper]
    down = np.array([0.0, 0.0, -1.0])
    assert picked_floor(floors, np.array([11.0, 21.0, 10.0]), down) == ("S2", 11.0, 21.0), "the upper floor"
    assert picked_floor(floors, np.array([12.8, 20.5, 10.0]), down) == ("S1", 12.8, 20.5), "through S2's unseen part"
    assert picked_floor(floors, np.array([12.8, 20.5, 10.0]), down, {"S2"}) == ("S2", 12.8, 20.5), (
        "only the place's storeys, unseen there or not (the session refuses it with a message)")
    eye = np.array([11.0, 21.0, 10.0])
    storey, x, y = picked_floor(floors, eye, np.array([1.0, -0.5, -5.0]))
    assert storey == "S2" and (x, y) == pytest.approx((11.0 + 7 / 5, 21.0 - 0.7)), "where an oblique ray meets z = 3"
    assert picked_floor(floors, np.array([20.0, 21.0, 10.0]), down) is None, "beside every floor"
    assert picked_floor(floors, eye, np.array([0.0, 0.0, 1.0])) is None, "looking up"
    assert picked_floor(floors, np.array([np.nan, 0.0, 10.0]), down) is None, "not a ray"
    assert picked_floor(floors, np.zeros(2), np.zeros(2)) is None, "not a ray"
