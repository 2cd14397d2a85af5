"""The learned classifier's descriptor: described in a stack, each place reads as it does alone, and the
stacked resampling and percentiles are OpenCV's and numpy's."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from pipeline.classify.descriptor import _area_resize, _percentiles, describe, describe_windows, window

PIXEL_M = 0.005


def _scene(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A wall with a proud bright plate, noisy depth and a third of the pixels unseen."""
    rgb = rng.integers(120, 200, (60, 90, 3)).astype(np.uint8)
    depth = rng.normal(0.0, 1.0, (60, 90)).astype(np.float32)
    rgb[20:37, 30:47] = 240
    depth[20:37, 30:47] += 10.0
    depth[rng.random(depth.shape) < 0.3] = np.nan
    return rgb, depth


@pytest.mark.parametrize("shape", [(17, 17), (17, 31), (30, 60)])
def test_a_place_described_in_a_stack_reads_as_it_does_alone(shape: tuple[int, int]) -> None:
    rgb, depth = _scene(np.random.default_rng(3))
    centres = [(38.5, 28.5), (39.0, 27.2), (20.0, 15.0), (2.0, 30.0)]  # the last one leaves the image
    alone = np.array([describe(rgb, depth, c, shape, pixel_size_m=PIXEL_M) for c in centres])
    windows = [window(rgb, depth, c, shape) for c in centres]
    stacked = describe_windows(np.stack([w[0] for w in windows]), np.stack([w[1] for w in windows]), shape,
                               pixel_size_m=PIXEL_M)
    assert np.isfinite(stacked).all()
    assert np.abs(stacked - alone).max() < 1e-5
    assert np.abs(alone[0] - alone[2]).max() > 0.1  # the plate and plain wall do differ


@pytest.mark.parametrize("size", [(17, 17, 24), (17, 31, 24), (112, 34, 24), (24, 24, 6), (30, 60, 6)])
def test_the_stacked_resampling_is_opencvs_area_resize(size: tuple[int, int, int]) -> None:
    height, width, side = size
    images = np.random.default_rng(0).uniform(0, 255, (3, height, width)).astype(np.float32)
    expected = np.stack([cv2.resize(image, (side, side), interpolation=cv2.INTER_AREA) for image in images])
    assert np.abs(_area_resize(images, side) - expected).max() < 1e-3


def test_percentiles_of_rows_are_numpys_over_the_finite_values() -> None:
    rng = np.random.default_rng(1)
    values = rng.normal(size=(5, 40))
    values[rng.random(values.shape) < 0.4] = np.nan
    values[4] = np.nan
    result = _percentiles(values, (10, 50, 90))
    for row, got in zip(values[:4], result[:4]):
        np.testing.assert_allclose(got, np.percentile(row[np.isfinite(row)], (10, 50, 90)))
    assert np.isnan(result[4]).all()
