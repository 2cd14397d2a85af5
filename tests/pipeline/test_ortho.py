"""Orthoimages: planted objects land at the right pixel and protrusion; point order does not matter."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.models import OrthoParams
from pipeline.ortho import rasterise
from pipeline.walls import Wall
from tests.pipeline.synthetic import plane_points, rotation_z

RES = 0.005


def _wall(yaw: float = 0.0) -> Wall:
    rotation = rotation_z(yaw)
    return Wall(rotation @ np.array([1.0, 2.0, 0.0]), rotation @ np.array([0.0, 1.0, 0.0]), 2.0, 1.5, 0, 0.0)


def _wall_points(wall: Wall, seed: int = 0, spacing: float = 0.0025) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return plane_points(rng, wall.origin, wall.u, [0, 0, 1], (wall.width, wall.height), spacing, 0.0005)


def test_planted_box_at_the_right_pixel_and_protrusion() -> None:
    wall = _wall(yaw=23.0)
    rng = np.random.default_rng(1)
    plane = _wall_points(wall)
    # a 60 × 40 mm box 12 mm proud, its lower-left corner at u = 0.80 m, v = 0.30 m
    a = rng.uniform(0.80, 0.86, 20000)
    b = rng.uniform(0.30, 0.34, 20000)
    box = wall.origin + np.outer(a, wall.u) + np.outer(b, [0, 0, 1]) + np.outer(np.full(20000, 0.012), wall.normal)
    hidden = (np.abs(plane @ wall.u - wall.origin @ wall.u - 0.83) < 0.03) & (np.abs(plane[:, 2] - 0.32) < 0.02)
    xyz = np.concatenate([plane[~hidden], box]).astype(np.float32)
    raster = rasterise(xyz, np.full((len(xyz), 3), 128, np.uint8), wall, OrthoParams(pinhole_px=0))
    height = raster.depth_mm.shape[0]
    rows = slice(height - int(0.34 / RES), height - int(0.30 / RES))
    cols = slice(int(0.80 / RES), int(0.86 / RES))
    np.testing.assert_allclose(raster.depth_mm[rows, cols], 12.0, atol=1.0)
    assert np.abs(np.nanmedian(raster.depth_mm) - 0.0) < 1.0
    # one pixel outside the box is wall again
    assert abs(raster.depth_mm[rows.start + 2, cols.stop + 1]) < 1.0
    assert abs(raster.depth_mm[rows.start - 1, cols.start + 2]) < 1.0


def test_image_reads_like_the_wall_seen_from_the_room() -> None:
    """Text on the wall reads left to right: a mark at the left end of u is in the left columns."""
    wall = _wall(yaw=-40.0)
    plane = _wall_points(wall, spacing=0.01)
    colours = np.full((len(plane), 3), 200, np.uint8)
    u = (plane - wall.origin) @ wall.u
    colours[(u < 0.2) & (plane[:, 2] > 1.2)] = (255, 0, 0)
    raster = rasterise(plane.astype(np.float32), colours, wall, OrthoParams(pixel_size_m=0.02))
    assert raster.rgb[:5, :5, 0].mean() > 240 and raster.rgb[:5, :5, 1].mean() < 20
    assert raster.rgb[-5:, -5:, 1].mean() > 180


def test_pinholes_are_filled_and_big_holes_stay() -> None:
    wall = _wall()
    plane = _wall_points(wall, spacing=0.002)
    u = (plane - wall.origin) @ wall.u
    v = plane[:, 2]
    pinhole = (np.abs(u - 0.5025) < 0.0025) & (np.abs(v - 0.5025) < 0.0025)
    big = (np.abs(u - 1.5) < 0.1) & (np.abs(v - 0.7) < 0.1)
    xyz = plane[~pinhole & ~big].astype(np.float32)
    raster = rasterise(xyz, np.full((len(xyz), 3), 90, np.uint8), wall)
    height = raster.valid.shape[0]
    assert raster.valid[height - 1 - 100, 100]
    assert raster.count[height - 1 - 100, 100] == 0, "filled, not observed"
    assert not raster.valid[height - 1 - 140, 300]


def test_range_outliers_do_not_make_spikes() -> None:
    wall = _wall()
    plane = _wall_points(wall, spacing=0.004)
    rng = np.random.default_rng(2)
    picked = rng.choice(len(plane), 200, replace=False)
    plane[picked] += np.outer(rng.uniform(0.05, 0.25, 200), wall.normal)  # points thrown toward the room
    raster = rasterise(plane.astype(np.float32), np.zeros((len(plane), 3), np.uint8), wall)
    assert np.nanmax(np.abs(raster.depth_mm)) < 15.0


@settings(max_examples=8, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_permuting_points_gives_the_same_orthoimage(seed: int) -> None:
    wall = _wall(yaw=11.0)
    rng = np.random.default_rng(seed)
    xyz = _wall_points(wall, seed, spacing=0.01).astype(np.float32)
    xyz += np.outer(rng.uniform(-0.02, 0.05, len(xyz)), wall.normal).astype(np.float32)
    colours = rng.integers(0, 256, (len(xyz), 3)).astype(np.uint8)
    order = rng.permutation(len(xyz))
    first = rasterise(xyz, colours, wall)
    second = rasterise(xyz[order], colours[order], wall)
    np.testing.assert_array_equal(first.valid, second.valid)
    np.testing.assert_array_equal(first.count, second.count)
    np.testing.assert_allclose(first.depth_mm, second.depth_mm, atol=1e-3, equal_nan=True)
    assert np.abs(first.rgb.astype(int) - second.rgb).max() <= 1
