"""Colour recognition on planted fronts: found under other light and noise, absent where nothing is."""

from __future__ import annotations

import numpy as np

from pipeline.colour import colour_regions, match_colour
from pipeline.library import load_library
from pipeline.models import DetectParams

RES = 0.005


def _wall(seed: int = 0, shape=(300, 700)) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.clip(np.array([226.0, 222.0, 214.0]) + rng.normal(0, 3, (*shape, 3)), 0, 255).astype(np.uint8)


def _plant(image: np.ndarray, front: np.ndarray, row: int, col: int, gain: float = 1.0) -> None:
    h, w = front.shape[:2]
    image[row : row + h, col : col + w] = np.clip(front * gain, 0, 255).astype(np.uint8)


def test_signs_are_found_under_other_light() -> None:
    templates = {t.name: t for t in load_library().templates(RES)}
    image = _wall()
    places = {"exit_sign": (40, 60), "extinguisher_sign": (150, 300), "call_point_sign": (60, 520)}
    for k, (name, (row, col)) in enumerate(places.items()):
        _plant(image, templates[name].colour, row, col, gain=0.85 + 0.1 * k)
    visible = np.ones(image.shape[:2], bool)
    matches = match_colour(image, visible, list(templates.values()), DetectParams(), RES)
    for name, (row, col) in places.items():
        h, w = templates[name].shape
        found = [m for m in matches if m.type == name]
        assert found, name
        best = max(found, key=lambda m: m.rho)
        assert abs(best.centre[0] - (col + w / 2)) <= 1.5 and abs(best.centre[1] - (row + h / 2)) <= 1.5
        assert 0.55 <= best.rho <= 1.0


def test_plain_wall_and_tiles_give_no_regions() -> None:
    image = _wall(1)
    image[100:220, 100:700] = (200, 222, 232)  # a band of pale blue tiles is wall, not an object
    assert colour_regions(image, np.ones(image.shape[:2], bool), DetectParams(), RES) == []


def test_a_random_poster_matches_no_sign() -> None:
    rng = np.random.default_rng(5)
    image = _wall(2)
    image[50:190, 200:300] = rng.integers(0, 255, (140, 100, 3))
    templates = [t for t in load_library().templates(RES) if t.name.endswith("sign")]
    assert match_colour(image, np.ones(image.shape[:2], bool), templates, DetectParams(), RES) == []


def test_the_unseen_shadow_beside_an_object_matches_no_template() -> None:
    """Behind a call point standing 55 mm proud the wall is not scanned: no points, black in the raster. A white
    plate's template correlated with that black edge (ρ_C 0.65 for a switch half on the shadow, half on the
    call point, which then went out as a socket); not seen is no colour."""
    templates = {t.name: t for t in load_library().templates(RES)}
    image = _wall(3)
    call_point = templates["call_point"]
    h, w = call_point.shape
    _plant(image, call_point.colour, 100, 300)
    visible = np.ones(image.shape[:2], bool)
    image[100 : 100 + h, 288:300] = 0
    visible[100 : 100 + h, 288:300] = False
    plates = [t for t in templates.values() if t.name.startswith(("switch", "socket")) and t.shape[1] < 2 * w]
    matches = match_colour(image, visible, plates + [call_point], DetectParams(), RES)
    assert [m.type for m in matches if m.box[0] < 300] == []
