"""Openings from planted orthoimages: a recessed door, a window without returns, a shadow that is neither."""

from __future__ import annotations

import numpy as np

from pipeline.models import OrthoParams
from pipeline.openings import find_openings, opening_mask

RES = 0.005


def _wall(width_m: float = 6.0, height_m: float = 2.7):
    shape = (int(height_m / RES), int(width_m / RES))
    depth = np.random.default_rng(0).normal(0, 1.5, shape).astype(np.float32)
    return depth, np.ones(shape, bool), np.zeros(shape, bool)


def _rows(v0: float, v1: float, height: int) -> slice:
    return slice(height - int(round(v1 / RES)), height - int(round(v0 / RES)))


def _cols(u0: float, u1: float) -> slice:
    return slice(int(round(u0 / RES)), int(round(u1 / RES)))


def test_recessed_door_and_window() -> None:
    depth, valid, cover = _wall()
    height = depth.shape[0]
    depth[_rows(0.0, 2.1, height), _cols(1.0, 1.95)] = -60.0  # door leaf 6 cm behind the plane
    valid[_rows(0.9, 2.1, height), _cols(3.2, 4.8)] = False  # window: no return
    openings = find_openings(depth, valid, cover, 2.7, OrthoParams())
    assert [o.kind for o in openings] == ["door", "window"]
    door, window = openings
    for found, true in ((door, (1.0, 0.0, 1.95, 2.1)), (window, (3.2, 0.9, 4.8, 2.1))):
        assert np.allclose([found.u0, found.v0, found.u1, found.v1], true, atol=0.03)
    mask = opening_mask(openings, depth.shape, RES)
    assert mask[_rows(1.0, 1.1, height), _cols(1.2, 1.3)].all() and not mask[10, 10]


def test_shadow_of_furniture_is_not_an_opening() -> None:
    depth, valid, cover = _wall()
    height = depth.shape[0]
    valid[_rows(1.0, 1.8, height), _cols(2.0, 2.9)] = False
    cover[_rows(1.0, 1.8, height), _cols(2.0, 2.9)] = True  # something stands in front of it
    assert find_openings(depth, valid, cover, 2.7, OrthoParams()) == []


def test_small_holes_and_unseen_strips_at_the_floor_are_not_openings() -> None:
    depth, valid, cover = _wall()
    height = depth.shape[0]
    valid[_rows(1.0, 1.2, height), _cols(2.0, 2.2)] = False  # 20 cm: too small
    valid[_rows(0.0, 0.9, height), _cols(4.0, 5.0)] = False  # touches the floor but too low for a door
    assert find_openings(depth, valid, cover, 2.7, OrthoParams()) == []
