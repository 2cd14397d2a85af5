"""Depth recognition on planted reliefs: found at the right place, and not fooled by a deeper look-alike."""

from __future__ import annotations

import dataclasses

import numpy as np

from pipeline.depth import (
    confirm_by_relief,
    depth_candidates,
    depth_templates,
    gradient_image,
    match_depth,
    protrusion,
)
from pipeline.library import Template, load_library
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


def _with_protrusion(template: Template, protrusion_mm: float, name: str) -> Template:
    size = (*template.entry.size_mm[:2], protrusion_mm)
    return dataclasses.replace(template, entry=template.entry.model_copy(update={"name": name, "size_mm": size}))


def test_only_boxes_standing_proud_are_searched_in_depth() -> None:
    library = load_library().templates(RES)
    names = {t.name for t in depth_templates(library)}
    assert {"socket_1gang", "extinguisher", "call_point"} <= names
    assert not names & {"exit_sign", "extinguisher_sign", "call_point_sign"}
    sign, socket = (next(t for t in library if t.name == name) for name in ("exit_sign", "socket_1gang"))
    edge = [_with_protrusion(sign, 5.0, "box_5mm"), _with_protrusion(socket, 2.0, "flat_relief")]
    assert {t.name for t in depth_templates(edge)} == {"box_5mm", "flat_relief"}


def test_a_match_half_seen_in_depth_is_judged_by_what_was_seen() -> None:
    socket = _templates()["socket_1gang"]
    relief = np.zeros((40, 40), np.float32)
    valid = np.zeros((40, 40), bool)
    valid[:, :15] = True  # 10 × 10 box at columns 10–19: exactly half of it seen, flat there
    match = Match("socket_1gang", "colour", (10, 10, 20, 20), (15.0, 15.0), 0.9)
    assert confirm_by_relief([match], relief, valid, {"socket_1gang": socket}, DetectParams()) == []
    valid[:, 14] = False  # less than half seen: not enough to judge
    assert confirm_by_relief([match], relief, valid, {"socket_1gang": socket}, DetectParams()) == [match]
    valid[:, :15] = True
    relief[10:20, 10:15] = 9.0 + 4.0  # as proud as the socket within the tolerance (4 mm) at the 90th percentile
    assert confirm_by_relief([match], relief, valid, {"socket_1gang": socket}, DetectParams()) == [match]
    relief[10:20, 10:15] = 9.0 + 4.1
    assert confirm_by_relief([match], relief, valid, {"socket_1gang": socket}, DetectParams()) == []


def test_protrusion_is_the_visible_relief_in_front_of_the_plane() -> None:
    depth = np.array([[5.0, -3.0, np.nan], [7.5, 2.0, 4.0]], np.float32)
    visible = np.array([[True, True, True], [False, True, True]])
    relief = protrusion(depth, visible)
    assert relief.dtype == np.float32
    np.testing.assert_array_equal(relief, [[5.0, 0.0, 0.0], [0.0, 2.0, 4.0]])


def test_the_gradient_image_points_up_the_relief_along_columns_then_rows() -> None:
    step = np.zeros((20, 20), np.float32)
    step[:, 10:] = 10.0  # higher to the right
    gradient = gradient_image(step, 1.0)
    assert gradient.shape == (20, 20, 2) and gradient.dtype == np.float32
    assert gradient[10, 9:11, 0].min() > 5.0 and np.abs(gradient[..., 1]).max() < 1e-3
    below = gradient_image(step.T.copy(), 1.0)  # higher further down
    assert below[9:11, 10, 1].min() > 5.0 and np.abs(below[..., 0]).max() < 1e-3
    assert gradient[10, 2, 0] < 0.1 * gradient[10, 9, 0], "smoothed by about a pixel, not more"


def test_a_depth_match_names_its_source_and_sits_at_the_template_size() -> None:
    socket = _templates()["socket_2gang"]
    relief = _wall(5)
    _plant(relief, socket.depth_mm, 100, 250)
    best = max(match_depth(relief, [socket], DetectParams(), RES), key=lambda m: m.rho)
    assert best.source == "depth" and best.type == "socket_2gang"
    assert best.box == placed(best.centre, socket.shape)
    assert best.box[2] - best.box[0] == socket.shape[1] and best.box[3] - best.box[1] == socket.shape[0]
    assert abs(best.box[0] - 250) <= 1 and abs(best.box[1] - 100) <= 1
    stricter = DetectParams(min_rho_depth=min(0.999, best.rho + 1e-3))
    assert all(m.rho >= stricter.min_rho_depth for m in match_depth(relief, [socket], stricter, RES))


def test_candidates_enclose_plates_that_stand_proud_and_only_those() -> None:
    relief = _wall(6, shape=(300, 700))
    relief[100:120, 200:230] = 9.0  # a 100 × 150 mm plate, 9 mm proud
    relief[200:230, 400:420] = 30.0  # 150 × 100 mm, 30 mm proud
    relief[40:60, 500:530] = 2.0  # a sign: below the 3 mm an object needs
    relief[250:260, 40:45] = 20.0  # 25 mm across: smaller than `min_region_mm`
    boxes = depth_candidates(relief, DetectParams(), RES)

    def near(box: tuple[int, int, int, int], planted: tuple[int, int, int, int]) -> bool:
        return max(abs(a - b) for a, b in zip(box, planted, strict=True)) <= 3

    assert any(near(b, (200, 100, 230, 120)) for b in boxes), boxes
    assert any(near(b, (400, 200, 420, 230)) for b in boxes), boxes
    assert not any(b[0] < 530 and b[2] > 500 and b[1] < 60 and b[3] > 40 for b in boxes), boxes
    assert not any(b[0] < 45 and b[2] > 40 and b[1] < 260 and b[3] > 250 for b in boxes), boxes
    assert all(max(b[2] - b[0], b[3] - b[1]) <= 1.0 / RES for b in boxes)


def test_a_plate_with_a_skirt_of_mixed_edge_pixels_is_still_matched() -> None:
    """Seed 59's 2-gang socket: grazing returns and mixed pixels above and below the plate make its candidate 23 px
    tall for a 17 px template; a fixed allowance of 30 % (22 px) lost it; the smoothing's outline (6 px) allows it."""
    socket = _templates()["socket_2gang"]
    relief = _wall(7)
    h, w = socket.shape
    _plant(relief, socket.depth_mm, 100, 200)
    relief[98:100, 202 : 200 + w - 2] = 5.0  # two rows of half-height returns above the plate
    relief[100 + h : 102 + h, 202 : 200 + w - 2] = 5.0  # and below
    boxes = depth_candidates(relief, DetectParams(), RES)
    around = [b for b in boxes if b[0] <= 202 and b[2] >= 198 + w and b[1] <= 100 and b[3] >= 100 + h]
    assert around and max(b[3] - b[1] for b in around) == 23, around  # the case: taller than 30 % allows
    matches = [m for m in match_depth(relief, [socket], DetectParams(), RES) if m.type == "socket_2gang"]
    assert any(abs(m.centre[0] - (200 + w / 2)) <= 1 and abs(m.centre[1] - (100 + h / 2)) <= 1 for m in matches)


def test_a_plate_twice_the_template_is_not_matched() -> None:
    socket = _templates()["socket_1gang"]
    relief = _wall(8)
    h, w = socket.shape
    relief[100 : 100 + h, 200 : 200 + 2 * w] = float(socket.depth_mm.max())
    assert not match_depth(relief, [socket], DetectParams(), RES)
