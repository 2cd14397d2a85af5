"""The raw points' 1- vs 3-gang evidence: at a sparse scan's density, points drawn from one front fit it better
than its look-alike, whatever each station's exposure."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.classify.points import PlatePoints, residual


def _fronts() -> tuple[np.ndarray, np.ndarray]:
    """A 17 px plate with a rocker's dark outline, and the same with two 2 × 2 px side toggles 15 grey levels
    darker (the outline both share is what pins each station's gain)."""
    plain = np.full((17, 17), 220.0, np.float32)
    plain[3:14, 7:10] = 190.0
    plain[4:13, 8] = 220.0
    toggles = plain.copy()
    toggles[7:9, 4:6] -= 15.0
    toggles[7:9, 11:13] -= 15.0
    return plain, toggles


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
@pytest.mark.parametrize("truth", [0, 1])
def test_points_of_a_sparse_scan_fit_the_front_they_came_from(seed: int, truth: int) -> None:
    rng = np.random.default_rng(seed)
    fronts = _fronts()
    count = int(0.35 * 17 * 17)  # the corridor end walls' density
    x, y = rng.uniform(0.0, 17.0, count), rng.uniform(0.0, 17.0, count)
    station = rng.integers(0, 2, count)
    column, row = np.minimum(x.astype(int), 16), np.minimum(y.astype(int), 16)
    gain, offset = np.array([0.8, 1.1])[station], np.array([10.0, -20.0])[station]
    grey = gain * fronts[truth][row, column] + offset + rng.normal(0.0, 2.0, count)
    plate = PlatePoints(grey.astype(np.float32), station, x, y)
    fits = [residual(plate, front)[0] for front in fronts]
    assert fits[truth] < fits[1 - truth]

