"""Orthoimages: planted objects land at the right pixel and protrusion; point order does not matter."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.models import OrthoParams
from pipeline.ortho import rasterise, shadows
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


def _flat_wall() -> Wall:
    """2 m × 1.5 m in the plane y = 2 facing +y: u = Z × (0, 1, 0) = (−1, 0, 0), so s runs toward −x."""
    return Wall(np.array([1.0, 2.0, 0.0]), np.array([0.0, 1.0, 0.0]), 2.0, 1.5, 0, 0.0)


def _pixel(wall: Wall, s: float, t: float, pixel_size_m: float = RES) -> tuple[int, int]:
    height = int(np.ceil(wall.height / pixel_size_m - 1e-9))
    return height - 1 - int(np.floor(t / pixel_size_m)), int(np.floor(s / pixel_size_m))


def test_points_land_in_the_pixel_their_wall_coordinates_name_up_to_the_image_edges() -> None:
    wall = _flat_wall()
    frame = wall.frame
    s = np.array([0.0001, 1.9999, 0.0001, 1.9999, 1.0025, 2.0001, -0.0001, 1.0, 1.0])
    t = np.array([0.0001, 0.0001, 1.4999, 1.4999, 0.7525, 0.7, 0.7, 1.5001, -0.0001])
    depth = np.array([0.01, -0.01, 0.0, 0.0, 0.29, 0.0, 0.0, 0.0, 0.0])
    extra_s, extra_t = np.array([0.5, 0.6]), np.array([0.5, 0.5])
    points = np.concatenate([frame.to_world(s, t, depth), frame.to_world(extra_s, extra_t, [0.31, -0.16])])
    raster = rasterise(points.astype(np.float32), np.full((len(points), 3), 50, np.uint8), wall,
                       OrthoParams(pinhole_px=0))
    assert raster.count.shape == (300, 400)
    inside = [_pixel(wall, a, b) for a, b in zip(s[:5], t[:5], strict=True)]
    assert [tuple(p) for p in np.argwhere(raster.count > 0)] == sorted(inside)  # the rest is off the image
    np.testing.assert_allclose([raster.depth_mm[p] for p in inside], [10.0, -10.0, 0.0, 0.0, 290.0], atol=0.01)


def test_each_pixel_names_the_scan_with_most_points_and_gains_and_weights_shape_its_colour() -> None:
    wall = _flat_wall()
    frame = wall.frame
    s, t = np.array([0.5, 0.5, 0.5, 1.0, 1.0]) + 0.0025, np.full(5, 0.5025)
    points = frame.to_world(s, t).astype(np.float32)
    station = np.array([0, 1, 1, 2, 0])
    colours = np.array([[100, 100, 100], [40, 40, 40], [40, 40, 40], [200, 100, 50], [100, 100, 100]], np.uint8)
    gains = np.array([[1.0, 1.0, 1.0], [2.0, 2.0, 2.0], [0.5, 1.0, 1.0]], np.float32)

    def weigh(xyz: np.ndarray, scans: np.ndarray) -> np.ndarray:
        assert len(xyz) == len(scans)
        return np.where(scans == 0, 3.0, 1.0).astype(np.float32)

    raster = rasterise(points, colours, wall, OrthoParams(pinhole_px=0), station=station, gains=gains, weigh=weigh)
    lone = rasterise(points[3:4], colours[3:4], wall, OrthoParams(pinhole_px=0), station=station[3:4])
    assert lone.station[_pixel(wall, 1.0025, 0.5025)] == 2, "one point is a majority"
    empty = rasterise(np.zeros((0, 3), np.float32), np.zeros((0, 3), np.uint8), wall, station=np.zeros(0, int))
    assert (empty.station == -1).all() and not empty.valid.any()
    first, second = _pixel(wall, 0.5025, 0.5025), _pixel(wall, 1.0025, 0.5025)
    assert raster.station[first] == 1 and raster.station[second] == 0  # a tie goes to the lower index
    assert (raster.station == -1).sum() == raster.station.size - 2 and raster.station.dtype == np.int16
    np.testing.assert_array_equal(raster.rgb[first], [60, 60, 60])  # as scanned: the plain mean
    np.testing.assert_array_equal(raster.balanced[first], [92, 92, 92])  # (3·100 + 80 + 80) / 5
    np.testing.assert_array_equal(raster.balanced[second], [100, 100, 88])  # (3·100 + (100, 100, 50)) / 4
    assert raster.count[first] == 3 and raster.count[second] == 2


def test_the_scan_map_of_a_wall_costs_its_own_scans_not_the_projects() -> None:
    """Scans 30,000 and 30,001 of a large project on a 12 × 3 m wall: a pixels × scans table of votes would
    take 1.4 M × 30,002 × 8 bytes (over 300 GB); the map is the same as for scans 0 and 1."""
    wall = Wall(origin=np.zeros(3), normal=np.array([0.0, 1.0, 0.0]), width=12.0, height=3.0, inliers=0, rms_m=0.0)
    rng = np.random.default_rng(3)
    s, t = rng.uniform(0, 12, 50_000), rng.uniform(0, 3, 50_000)
    points = wall.frame.to_world(s, t).astype(np.float32)
    colours = np.full((len(points), 3), 128, np.uint8)
    scans = rng.integers(0, 2, len(points))
    few = rasterise(points, colours, wall, OrthoParams(pinhole_px=0), station=scans)
    many = rasterise(points, colours, wall, OrthoParams(pinhole_px=0), station=scans + 30_000)
    assert few.station is not None and many.station is not None and (few.station >= 0).sum() > 40_000
    np.testing.assert_array_equal(many.station, np.where(few.station >= 0, few.station + 30_000, -1))


def test_a_one_pixel_spike_takes_its_neighbours_median_and_a_pinhole_their_mean() -> None:
    wall = _flat_wall()
    frame = wall.frame
    cols, rows = np.meshgrid(np.arange(40, 60), np.arange(40, 60))
    s, t = (cols.ravel() + 0.5) * RES, (rows.ravel() + 0.5) * RES
    depth = np.where(cols.ravel() < 50, 0.004, 0.006)  # a 2 mm step the despiking must leave alone
    spike = (cols.ravel() == 45) & (rows.ravel() == 45)
    hole = (cols.ravel() == 50) & (rows.ravel() == 52)  # on the step: 3 of its 8 neighbours are lower
    depth[spike] = 0.05
    keep = ~hole
    points = frame.to_world(s[keep], t[keep], depth[keep]).astype(np.float32)
    colours = np.where((cols.ravel() < 50)[keep, None], 60, 120).astype(np.uint8).repeat(3, axis=1)
    raster = rasterise(points, colours, wall, OrthoParams(pinhole_px=1))
    assert raster.depth_mm[_pixel(wall, 45.5 * RES, 45.5 * RES)] == pytest.approx(4.0, abs=1e-3)
    assert raster.depth_mm[_pixel(wall, 49.5 * RES, 45.5 * RES)] == pytest.approx(4.0, abs=1e-3)
    assert raster.depth_mm[_pixel(wall, 50.5 * RES, 45.5 * RES)] == pytest.approx(6.0, abs=1e-3)
    filled = _pixel(wall, 50.5 * RES, 52.5 * RES)
    assert raster.valid[filled] and raster.count[filled] == 0
    assert raster.depth_mm[filled] == pytest.approx((3 * 4.0 + 5 * 6.0) / 8, abs=1e-3)
    assert np.abs(raster.rgb[filled].astype(int) - (3 * 60 + 5 * 120) / 8).max() <= 0.5
    assert not raster.valid[_pixel(wall, 30.5 * RES, 30.5 * RES)]


def test_clutter_shadows_the_wall_where_rays_from_every_scanner_through_it_meet_the_wall() -> None:
    wall = _flat_wall()
    frame = wall.frame
    params = OrthoParams(pixel_size_m=0.01)
    # a 10 cm square of clutter 0.9 m in front of the wall, at pixel centres s 0.955–1.045, t 0.705–0.795
    a, b = (grid.ravel() for grid in np.meshgrid(np.arange(10) * 0.01 + 0.955, np.arange(10) * 0.01 + 0.705))
    clutter = frame.to_world(a, b, 0.9)
    on_wall = frame.to_world(0.305, 1.205, 0.1)  # a cable within the wall band: shadows nothing
    beyond = frame.to_world(1.105, 1.305, 2.5)  # behind the scanners: shadows nothing (not s 0.6, t 0.8)
    cloud = np.vstack([clutter, on_wall, beyond]).astype(np.float32)
    high = frame.to_world(1.0, 1.2, 2.0)  # 2 m out, higher: the shadow (×1.8) falls lower, at t ≈ 0.38
    beside = frame.to_world(1.6, 1.2, 2.0)  # and 0.6 m to the side: it falls at s ≈ 0.51
    behind = frame.to_world(1.0, 0.75, -1.0)  # behind the wall: sees nothing of this side
    unknown = np.full(3, np.nan)
    one = shadows(cloud, wall, np.array([high, behind, unknown]), params)
    assert one.shape == (150, 200)
    assert one[_pixel(wall, 1.0, 0.38, 0.01)] and one[_pixel(wall, 1.13, 0.25, 0.01)]
    assert not one[_pixel(wall, 1.0, 0.75, 0.01)] and not one[_pixel(wall, 1.0, 1.12, 0.01)]
    assert not one[_pixel(wall, 0.305, 1.205, 0.01)] and not one[_pixel(wall, 0.6, 0.8, 0.01)]
    other = shadows(cloud, wall, np.array([beside]), params)
    assert other[_pixel(wall, 0.51, 0.38, 0.01)] and not other[_pixel(wall, 1.0, 0.38, 0.01)]
    both = shadows(cloud, wall, np.array([high, beside]), params)
    assert not both.any(), "each scanner sees what the other one's shadow hides"
    straight = shadows(cloud, wall, np.array([unknown]), params)  # no scanner known: straight behind
    rows, cols = np.nonzero(straight)
    assert (rows.min(), rows.max(), cols.min(), cols.max()) == (70 - 7, 79 + 7, 95 - 7, 104 + 7)
    far = shadows(frame.to_world(a, b, 1.2).astype(np.float32), wall, np.array([unknown]), params)
    assert not far.any(), "things more than a metre out cast no straight shadow"


def test_shadows_reach_the_image_edges_and_no_further() -> None:
    wall = _flat_wall()
    frame = wall.frame
    corners = frame.to_world([0.005, 1.995, 2.005], [0.005, 1.495, 0.755], 0.5).astype(np.float32)
    covered = shadows(corners, wall, np.array([np.full(3, np.nan)]), OrthoParams(pixel_size_m=0.01))
    assert covered[149, 0] and covered[142, 7] and not covered[141, 8]  # bottom left, dilated by 7 px
    assert covered[0, 199] and covered[7, 192] and not covered[8, 191]  # top right
    assert not covered[60:90, :10].any(), "a point past the right edge does not wrap to the left one"


def test_a_window_of_the_image_is_the_images_own_pixels_off_its_edges() -> None:
    """A large floor is imaged window by window: each holds the whole image's pixels, but for the despiking and
    pinhole filling near its edges, which see only the window."""
    wall = _wall(yaw=31.0)
    rng = np.random.default_rng(4)
    plane = _wall_points(wall, spacing=0.006)  # sparse: pinholes to fill
    plane = plane[rng.random(len(plane)) < 0.8].astype(np.float32)
    colours = rng.integers(0, 255, (len(plane), 3)).astype(np.uint8)
    station = rng.integers(0, 3, len(plane))
    gains = np.array([[1.0, 1.0, 1.0], [1.3, 1.2, 1.1], [0.8, 0.9, 1.0]], np.float32)
    params = OrthoParams(pinhole_px=2)
    whole = rasterise(plane, colours, wall, params, station=station, gains=gains)
    row, col, rows, cols = window = (40, 60, 100, 120)
    part = rasterise(plane, colours, wall, params, station=station, gains=gains, window=window, majority=False)
    assert part.valid.shape == (rows, cols) and part.station is None and whole.station is not None
    reach = 2 * params.pinhole_px + 2
    inner = (slice(reach, rows - reach), slice(reach, cols - reach))
    of_whole = (slice(row + reach, row + rows - reach), slice(col + reach, col + cols - reach))
    for name in ("rgb", "balanced", "depth_mm", "count", "valid"):
        np.testing.assert_array_equal(getattr(part, name)[inner], getattr(whole, name)[of_whole], err_msg=name)
    assert (whole.valid[of_whole] & ~(whole.count[of_whole] > 0)).any()  # some pinholes were filled there
    corner = rasterise(plane, colours, wall, params, station=station, gains=gains, window=(0, 0, 50, 50))
    np.testing.assert_array_equal(corner.balanced[:45, :45], whole.balanced[:45, :45])  # the image's own edge


def test_without_the_colours_as_scanned_the_balanced_image_and_the_rest_are_the_same() -> None:
    """The floors take only the balanced colours: leaving the colours as scanned out changes no other pixel."""
    wall = _wall(yaw=17.0)
    rng = np.random.default_rng(5)
    plane = _wall_points(wall, spacing=0.006)
    plane = plane[rng.random(len(plane)) < 0.8].astype(np.float32)  # sparse: pinholes to fill
    colours = rng.integers(0, 255, (len(plane), 3)).astype(np.uint8)
    station = rng.integers(0, 3, len(plane))
    gains = np.array([[1.0, 1.0, 1.0], [1.3, 1.2, 1.1], [0.8, 0.9, 1.0]], np.float32)
    params = OrthoParams(pinhole_px=2)
    full = rasterise(plane, colours, wall, params, station=station, gains=gains, majority=False)
    balanced = rasterise(plane, colours, wall, params, station=station, gains=gains, majority=False,
                         as_scanned=False)
    assert (full.rgb != full.balanced).any()  # the gains make the two differ
    for name in ("balanced", "depth_mm", "count", "valid"):
        np.testing.assert_array_equal(getattr(balanced, name), getattr(full, name), err_msg=name)
    assert balanced.rgb is balanced.balanced
