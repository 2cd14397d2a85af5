"""Wall segmentation recovers planted planes: orientation, position, extents, facing the room."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline.models import WallParams
from pipeline.walls import _pieces, _polished, _ransac_lines, segment_walls
from tests.pipeline.synthetic import box_room, plane_points


def _match(found, truth):
    """For each true wall, the found wall facing the same way closest to it."""
    pairs = []
    for wall in truth:
        best = max(found, key=lambda f: f.normal @ wall["normal"] - abs((f.origin - wall["origin"]) @ wall["normal"]))
        pairs.append((best, wall))
    return pairs


@pytest.mark.parametrize("yaw, seed", [(0.0, 0), (27.0, 1), (-61.5, 2)])
def test_noisy_planes_give_normals_within_a_fifth_of_a_degree(yaw: float, seed: int) -> None:
    scan, truth = box_room(yaw_deg=yaw, shift=(3.0, -7.0, 0.4), seed=seed)
    segmentation = segment_walls([scan])
    assert len(segmentation.walls) == 4
    assert segmentation.floor_z == pytest.approx(0.4, abs=0.002)
    assert segmentation.ceiling_z == pytest.approx(3.1, abs=0.002)
    for found, wall in _match(segmentation.walls, truth):
        angle = np.degrees(np.arccos(np.clip(found.normal @ wall["normal"], -1, 1)))
        assert angle < 0.2
        assert abs((found.origin - wall["origin"]) @ wall["normal"]) < 0.002
        assert abs((found.origin - wall["origin"]) @ wall["u"]) < 0.01, "origin at the bottom-left corner"
        assert found.width == pytest.approx(wall["width"], abs=0.02)
        assert np.allclose(np.cross(found.u, [0, 0, 1]), found.normal), "u × v = normal"


def test_all_floor_finds_no_wall() -> None:
    rng = np.random.default_rng(0)
    floor = plane_points(rng, (0, 0, 0), (1, 0, 0), (0, 1, 0), (5, 5), 0.02, 0.002)
    from pipeline.io import Scan

    scan = Scan("floor.ply", None, floor.astype(np.float32), np.zeros((len(floor), 3), np.uint8), False,
                np.array([2.5, 2.5, 1.5]))
    segmentation = segment_walls([scan])
    assert segmentation.walls == []
    assert any("no wall found" in w for w in segmentation.warnings)


def test_tilted_planes_are_not_walls() -> None:
    rng = np.random.default_rng(3)
    tilt = np.deg2rad(25)
    slope = plane_points(rng, (0, 0, 0), (1, 0, 0), (0, np.sin(tilt), np.cos(tilt)), (5, 2.5), 0.02, 0.002)
    from pipeline.io import Scan

    scan = Scan("ramp.ply", None, slope.astype(np.float32), np.zeros((len(slope), 3), np.uint8), False, None)
    segmentation = segment_walls([scan])
    assert segmentation.walls == []
    assert any("from vertical" in w for w in segmentation.warnings)


def test_too_few_points_is_a_warning() -> None:
    scan, _ = box_room(spacing=0.5, clutter=0)
    scan.xyz = scan.xyz[:50]
    segmentation = segment_walls([scan])
    assert segmentation.walls == [] and "too few points" in segmentation.warnings[0]


def test_segmentation_is_deterministic() -> None:
    scan, _ = box_room(yaw_deg=12, seed=5)
    first, again = segment_walls([scan]), segment_walls([scan])
    assert [w.id for w in first.walls] == [w.id for w in again.walls]
    assert first.walls and all(np.array_equal(a.origin, b.origin) and a.width == b.width
                               for a, b in zip(first.walls, again.walls, strict=True))


def _narrow_room_ring(rng: np.random.Generator) -> np.ndarray:
    """What a 14.5 × 1.8 m room's faces give the plane search: two long faces, two short ends, clutter."""
    def face(n: int, start: tuple[float, float], end: tuple[float, float]) -> np.ndarray:
        t = rng.uniform(0, 1, n)
        points = np.c_[np.outer(1 - t, start) + np.outer(t, end), rng.uniform(0.1, 2.7, n)]
        return points + rng.normal(0, 0.005, (n, 3)) * [1, 1, 0]

    return np.vstack([face(13000, (0, 0), (14.5, 0)), face(11000, (0, 1.8), (14.5, 1.8)),
                      face(2100, (0, 0), (0, 1.8)), face(2100, (14.5, 0), (14.5, 1.8)),
                      rng.uniform((0, 0, 0.1), (14.5, 1.8, 2.7), (3000, 3))])


def test_plane_search_gives_the_same_planes_every_run() -> None:
    """Open3D's own early stop races its threads: with one seed, 7 of 12 runs on this ring differed."""
    points = _narrow_room_ring(np.random.default_rng(1))
    runs = {tuple((round(line.offset, 6), line.support) for line in _ransac_lines(points, WallParams(), len(points))[0])
            for _ in range(6)}
    assert len(runs) == 1
    (planes,) = runs
    assert sum(support > 1900 for _, support in planes) == 4  # both long faces and both ends


def test_a_leaning_plane_is_polished_onto_the_whole_face() -> None:
    """A three-point hypothesis 2.4° off a 1.8 m face holds part of it; refitting takes it all, level."""
    rng = np.random.default_rng(4)
    face = np.c_[rng.normal(0, 0.004, 2000), rng.uniform(0, 1.8, 2000), rng.uniform(0.1, 2.7, 2000)]
    clutter = rng.uniform((0.3, 0, 0), (2, 1.8, 2.7), (500, 3))
    points = np.vstack([face, clutter])
    leaning = np.array([np.cos(np.deg2rad(2.4)), -np.sin(np.deg2rad(2.4)), 0.0])
    start = np.flatnonzero(np.abs((points - [0, 0.9, 0]) @ leaning) < 0.02)
    assert len(start) < 1700
    normal, inliers = _polished(points, leaning, start, 0.02)
    assert np.degrees(np.arccos(abs(normal[0]))) < 0.2 and normal[0] > 0
    assert np.isin(np.arange(2000), inliers).mean() > 0.99


def test_example_walls_match_the_true_ones_when_rotated(small_example) -> None:
    """On the example building turned by an arbitrary yaw: planes within 0.5° and 5 mm, extents within 3 cm."""
    from tests.pipeline.synthetic import rotation_z

    scans = small_example.load_scans()
    rotation = rotation_z(33.0)
    for scan in scans:
        scan.xyz = (np.asarray(scan.xyz, np.float64) @ rotation.T).astype(np.float32)
        scan.origin = rotation @ scan.origin
    truth = json.loads((small_example.folder / "truth_walls.json").read_text())["walls"]
    for wall in truth:
        for key in ("origin", "u", "normal"):
            wall[key] = rotation @ (np.asarray(wall[key]) - (small_example.offset if key == "origin" else 0))
    segmentation = segment_walls(scans, WallParams())
    assert len(segmentation.walls) == len(truth), "every wall found, none spurious"
    for found, wall in _match(segmentation.walls, truth):
        assert np.degrees(np.arccos(np.clip(found.normal @ wall["normal"], -1, 1))) < 0.5
        assert abs((found.origin - wall["origin"]) @ wall["normal"]) < 0.005
        assert abs((found.origin - wall["origin"]) @ wall["u"]) < 0.03
        assert found.width == pytest.approx(wall["width"], abs=0.03)
        assert found.height == pytest.approx(wall["height"], abs=0.03)


@pytest.mark.parametrize("seed", range(5))
def test_a_plane_is_cut_exactly_where_its_sorted_points_leave_a_long_gap(seed: int) -> None:
    """`_pieces` bins instead of sorting; its pieces are those of the sorted values' gaps, ties and edges too."""
    rng = np.random.default_rng(seed)
    for _ in range(200):
        starts = rng.uniform(-20, 20, rng.integers(1, 5))
        u = np.concatenate([rng.uniform(a, a + rng.uniform(0, 5), rng.integers(1, 60)) for a in starts])
        if rng.random() < 0.3:
            u = np.round(u)  # repeated values, and gaps of exactly the threshold
        max_gap = float(rng.choice([1.0, 2.0, rng.uniform(0.1, 3)]))
        order = np.argsort(u, kind="stable")
        expected = np.split(order, np.flatnonzero(np.diff(u[order]) > max_gap) + 1)
        found = _pieces(u, max_gap)
        assert [np.sort(piece).tolist() for piece in expected] == [piece.tolist() for piece in found]
