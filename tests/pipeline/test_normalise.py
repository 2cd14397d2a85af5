"""Colour normalisation: stations agree, light is flat, flash highlights go, objects stay."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.models import OrthoParams
from pipeline.normalise import flatten_illumination, median_levels, plain_wall, remove_highlights, station_gains
from pipeline.walls import Wall
from tests.pipeline.synthetic import plane_points


def test_station_gains_undo_exposure_and_white_balance() -> None:
    wall = Wall(np.zeros(3), np.array([0.0, 1.0, 0.0]), 4.0, 2.5, 0, 0.0)
    rng = np.random.default_rng(0)
    points = plane_points(rng, wall.origin, wall.u, [0, 0, 1], (4, 2.5), 0.01, 0.001)
    station = rng.integers(0, 3, len(points)).astype(np.uint16)
    paint = np.array([220.0, 215.0, 205.0])
    factors = np.array([[1.0, 1.0, 1.0], [0.7, 0.75, 0.8], [1.1, 1.0, 0.85]])
    colours = np.clip(paint * factors[station], 0, 255).astype(np.uint8)
    gains = station_gains(points.astype(np.float32), colours, station, [wall], 3)
    balanced = colours * gains[station]
    for s in range(3):
        np.testing.assert_allclose(np.median(balanced[station == s], axis=0),
                                   np.median(balanced, axis=0), atol=2.0)


def _lit_wall(shape=(300, 800), seed=0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    height, width = shape
    x = np.linspace(0, 1, width)[None, :, None]
    light = 0.6 + 0.4 * np.cos(np.pi * x * 1.5) ** 2  # lamps 2.7 m apart on a 4 m wall
    image = np.clip(np.array([230.0, 226.0, 218.0]) * light + rng.normal(0, 1.5, (*shape, 3)), 0, 255)
    return image.astype(np.uint8), np.ones(shape, bool), np.zeros(shape, np.float32)


def test_light_is_flattened_and_objects_keep_their_contrast() -> None:
    image, valid, depth = _lit_wall()
    image[100:140, 300:360] = (200, 30, 30)  # a red sign
    depth[100:140, 300:360] = 2.0
    flat = flatten_illumination(image, plain_wall(image, valid, depth), 0.005, OrthoParams().illumination_scale_m)
    wall_area = np.ones(valid.shape, bool)
    wall_area[90:150, 290:370] = False
    assert flat[wall_area].std(axis=0).mean() < 0.35 * image[wall_area].std(axis=0).mean()
    sign = flat[105:135, 305:355].mean(axis=(0, 1))
    assert sign[0] > 2.5 * sign[1], "the sign is still red"


def test_flash_highlight_is_found_and_inpainted() -> None:
    image, valid, depth = _lit_wall((300, 600), seed=1)
    image[:] = (170, 200, 215)  # glazed blue-grey tiles
    yy, xx = np.mgrid[:300, :600]
    blob = np.exp(-((yy - 150) ** 2 + (xx - 300) ** 2) / (2 * 30.0**2))
    lit = image * (1 - 0.9 * blob[..., None]) + 252 * 0.9 * blob[..., None]
    head_on = (blob > 0.05).astype(np.float32)
    fixed, mask = remove_highlights(lit.astype(np.uint8), valid, depth, 0.005, head_on)
    assert mask[150, 300] and not mask[20, 20]
    assert np.abs(fixed[150, 300].astype(int) - (170, 200, 215)).max() < 25
    assert np.abs(fixed[20, 20].astype(int) - (170, 200, 215)).max() <= 1


def test_bright_print_away_from_the_scanner_is_not_a_highlight() -> None:
    image, valid, depth = _lit_wall((300, 600), seed=2)
    image[:] = (120, 60, 60)
    image[140:170, 200:400] = (250, 250, 250)  # white lettering on a poster
    fixed, mask = remove_highlights(image, valid, depth, 0.005, np.zeros((300, 600), np.float32))
    assert not mask.any()
    np.testing.assert_array_equal(fixed, image)


def test_params_defaults_are_the_papers() -> None:
    assert OrthoParams().pixel_size_m == 0.005


def _plain_wall_per_pixel(image: np.ndarray, valid: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """`plain_wall` divided out per pixel, in float32 with float64 bins: the arithmetic its tables replace."""
    flat = valid & (np.abs(depth) < 4.0)
    values = image[flat].astype(np.float32)
    chroma = values[:, :2] / np.maximum(values.sum(axis=1, keepdims=True), 1.0)
    cell = np.minimum((chroma.astype(np.float64) * 80).astype(np.int64), 79)
    histogram = np.bincount(cell[:, 0] * 80 + cell[:, 1], minlength=6400)
    mode = (np.array(divmod(int(np.argmax(histogram)), 80)) + 0.5) / 80
    offset = chroma - mode
    plain = flat.copy()
    plain[flat] = np.einsum("ij,ij->i", offset, offset) < 0.025**2
    return plain


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_plain_wall_is_the_per_pixel_chromaticity_test(seed: int) -> None:
    image, valid, depth = _lit_wall((200, 300), seed=seed)
    rng = np.random.default_rng(seed)
    image[rng.random(valid.shape) < 0.3] = rng.integers(0, 256, 3)  # a second colour, and many ratios on bin edges
    image[:20] = 0  # black: sum 0
    depth[rng.random(valid.shape) < 0.1] = np.nan
    plain = plain_wall(image, valid, depth)
    np.testing.assert_array_equal(plain, _plain_wall_per_pixel(image, valid, depth))
    assert 0.3 < plain.mean() < 0.9


@pytest.mark.parametrize("points", [1, 2, 101, 102, 5000])
def test_the_median_colour_is_numpys_median_of_the_levels(points: int) -> None:
    colours = np.random.default_rng(points).integers(0, 256, (points, 3), dtype=np.uint8)
    expected = np.median(colours.astype(np.float32), axis=0)
    median = median_levels(colours)
    np.testing.assert_array_equal(median, expected)
    assert median.dtype == expected.dtype
