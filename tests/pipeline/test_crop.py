"""Local crops: every point near the wall's rectangle, none beyond it, a uniform sample over the budget."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.crop import wall_crop
from pipeline.io import Scan

WALL = {"id": "W1", "origin": [100.0, 50.0, 0.0], "u": [1.0, 0.0, 0.0], "v": [0.0, 0.0, 1.0],
        "normal": [0.0, -1.0, 0.0], "width": 4.0, "height": 2.5}


def _scan(xyz: np.ndarray) -> Scan:
    return Scan("s", Path("s.ply"), xyz.astype(np.float32), np.full((len(xyz), 3), 128, np.uint8), True, None)


def test_crop_keeps_the_points_near_the_wall_only() -> None:
    offset = np.array([100.0, 50.0, 0.0])  # the world frame is far away; scans are local
    rng = np.random.default_rng(1)
    near = np.column_stack([rng.uniform(0, 4, 500), rng.uniform(-0.2, 0.2, 500), rng.uniform(0, 2.5, 500)])
    far = np.column_stack([rng.uniform(0, 4, 300), rng.uniform(-3, -0.5, 300), rng.uniform(0, 2.5, 300)])
    beside = np.column_stack([rng.uniform(4.3, 6, 200), np.zeros(200), rng.uniform(0, 2.5, 200)])
    crop = wall_crop([_scan(np.vstack([near, far, beside])), _scan(np.zeros((0, 3)))], WALL, offset)
    assert crop.available == len(crop.xyz) == 500
    assert np.allclose(np.sort(crop.xyz[:, 0]), np.sort(near[:, 0]), atol=1e-5)


def test_crop_over_budget_is_a_sample_of_the_region() -> None:
    rng = np.random.default_rng(2)
    points = np.column_stack([rng.uniform(0, 4, 10_000), np.zeros(10_000), rng.uniform(0, 2.5, 10_000)])
    crop = wall_crop([_scan(points)], WALL, np.array([100.0, 50.0, 0.0]), budget=1000)
    assert crop.available == 10_000 and len(crop.xyz) == 1000
    assert len(np.unique(crop.xyz, axis=0)) == 1000
    assert abs(float(crop.xyz[:, 0].mean()) - 2.0) < 0.2, "the sample spreads over the wall"
