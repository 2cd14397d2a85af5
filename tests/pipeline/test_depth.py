"""Depth recognition on planted reliefs: found at the right place, and not fooled by a deeper look-alike."""

from __future__ import annotations

import numpy as np

from pipeline.depth import confirm_by_relief, depth_candidates, depth_templates, match_depth
from pipeline.library import load_library
from pipeline.models import DetectParams
from pipeline.recognition import Match, placed

RES = 0.005


def _wall(seed: int = 0, shape=(300, 600)) -> np.ndarray:
    return np.clip(np.random.default_rng(seed).normal(0, 1.0, shape), 0, None).astype(np.float32)


def _plant(relief: np.ndarray, template: np.ndarray, row: int, col: int, scale: float = 1.0) -> None:
    h, w = template.shape
    relief[row : row + h, col : col + w] = np.maximum(relief[row : row + h, col : col + w], template * scale)


def _templates():
    return {t.name: t for t in load_library().templates(RES) if not t.depth_is_box}


def test_planted_components_are_found_where_they_are() -> None:
    templates = _templates()
    relief = _wall()
    places = {"socket_1gang": (120, 80), "socket_3gang": (200, 300), "extinguisher": (40, 480), "call_point": (60, 200)}
    for name, (row, col) in places.items():
        _plant(relief, templates[name].depth_mm, row, col)
    matches = match_depth(relief, list(templates.values()), DetectParams(), RES)
    for name, (row, col) in places.items():
        h, w = templates[name].shape
        best = max((m for m in matches if m.type == name), key=lambda m: m.rho)
        assert abs(best.centre[0] - (col + w / 2)) <= 1 and abs(best.centre[1] - (row + h / 2)) <= 1, name
        assert best.rho > 0.8, name


def test_iterative_canny_finds_shallow_objects_beside_deep_ones() -> None:
    templates = _templates()
    relief = _wall(1)
    _plant(relief, templates["extinguisher"].depth_mm, 40, 100)
    _plant(relief, templates["socket_1gang"].depth_mm, 200, 400)
    boxes = depth_candidates(relief, DetectParams(), RES)
    assert any(b[0] <= 405 and b[2] >= 412 and b[1] <= 205 and b[3] >= 212 for b in boxes), boxes


def test_a_deep_thermostat_is_not_a_socket() -> None:
    templates = _templates()
    relief = _wall(2)
    thermostat = np.full(templates["socket_1gang"].shape, 25.0, np.float32)
    _plant(relief, thermostat, 100, 100)
    matches = match_depth(relief, [templates["socket_1gang"]], DetectParams(), RES)
    assert not matches


def test_flat_wall_gives_nothing() -> None:
    assert match_depth(_wall(3), list(_templates().values()), DetectParams(), RES) == []


def test_a_colour_match_stands_only_where_the_wall_protrudes_as_the_object() -> None:
    """A poster's printed socket (flat), a thermostat (25 mm) and a socket (9 mm) all look like a socket."""
    socket = _templates()["socket_1gang"]
    relief = _wall(4)
    _plant(relief, socket.depth_mm, 50, 50)
    _plant(relief, np.full(socket.shape, 25.0, np.float32), 50, 200)
    valid = np.ones(relief.shape, bool)
    valid[:, 450:] = False  # the poster at column 350 is seen, the socket at column 500 is not

    def at(col: int) -> Match:
        centre = (col + socket.shape[1] / 2, 50 + socket.shape[0] / 2)
        return Match("socket_1gang", "colour", placed(centre, socket.shape), centre, 0.9)

    matches = [at(50), at(200), at(350), at(500)]
    kept = confirm_by_relief(matches, relief, valid, {"socket_1gang": socket}, DetectParams())
    assert kept == [matches[0], matches[3]]


def test_only_boxes_standing_proud_are_searched_in_depth() -> None:
    names = {t.name for t in depth_templates(load_library().templates(RES))}
    assert {"socket_1gang", "extinguisher", "call_point"} <= names
    assert not names & {"exit_sign", "extinguisher_sign", "call_point_sign"}
