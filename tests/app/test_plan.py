"""The plan view's faces and clicks: counts by status, both faces of a partition told apart, misses ignored."""

from __future__ import annotations

import numpy as np

from app.plan import INSET_M, picked_face, plan_faces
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
