"""The tile store gives back exactly the points read in memory, reads only the tiles asked for, survives an
interrupted build and refuses what it cannot trust with one line naming the file."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pipeline.errors import ScanError, TileStoreError
from pipeline.geometry import WallFrame
from pipeline.io import read_scans
from pipeline.io.ply import write_ply
from pipeline.models import OrthoParams
from pipeline.progress import Progress
from pipeline.tiles import TILES_VERSION, Points, TileCache, TileStore, build_store, in_box
from pipeline.wallimages import image_wall_from_store, image_walls, image_walls_from_store, store_station_gains
from pipeline.walls import Segmentation, Wall, merged_cloud
from tests.pipeline.synthetic import box_room, plane_points

SHIFT = (2500.5, -4100.25, 30.0)
"""Far from the origin, so the world offset matters."""


def _cabinet_room(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The box room with a cabinet 0.6 m in front of its y = 0 wall, which shadows a hole in the wall there."""
    scan, _ = box_room(shift=SHIFT, seed=seed, spacing=0.03, clutter=5000)
    room = np.asarray(scan.xyz, np.float64) - SHIFT
    hidden = (np.abs(room[:, 1]) < 0.05) & (room[:, 0] > 2.0) & (room[:, 0] < 3.0) & (room[:, 2] > 0.5) & (
        room[:, 2] < 1.5)
    rng = np.random.default_rng(seed)
    cabinet = plane_points(rng, (1.9, 0.6, 0.4), (1, 0, 0), (0, 0, 1), (1.2, 1.2), 0.01, 0.002)
    xyz = np.vstack([room[~hidden], cabinet]) + SHIFT
    rgb = np.vstack([np.asarray(scan.rgb)[~hidden], np.full((len(cabinet), 3), 90, np.uint8)])
    return xyz, rgb, np.asarray(scan.origin, np.float64)


@pytest.fixture(scope="module")
def scene(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """Two stations of one room (different noise, colour and scanner positions) as PLY files with poses.json."""
    folder = tmp_path_factory.mktemp("scene")
    poses = {}
    for k in range(2):
        xyz, rgb, centre = _cabinet_room(k)
        origin = centre + (k - 0.5) * np.array([2.0, 0.6, 0.0])
        write_ply(folder / f"s{k}.ply", xyz, rgb + np.uint8(10 * k))
        poses[f"s{k}.ply"] = {"origin": origin.tolist()}
    (folder / "poses.json").write_text(json.dumps({"scans": poses}))
    return [folder / "s0.ply", folder / "s1.ply"]


@pytest.fixture(scope="module")
def reference(scene: list[Path]):
    return read_scans(scene)


@pytest.fixture(scope="module")
def store(scene: list[Path], tmp_path_factory: pytest.TempPathFactory) -> TileStore:
    return build_store(tmp_path_factory.mktemp("store") / "tiles", scene, tile_m=1.0, buffer_points=20_000)


def _everything(store: TileStore):
    return store.read_box(np.full(3, -1e5), np.full(3, 1e5))


def test_every_point_comes_back_exactly_with_the_offset(store: TileStore, reference) -> None:
    xyz, station = merged_cloud(reference.scans)
    rgb = np.concatenate([s.rgb for s in reference.scans])
    points = _everything(store)
    np.testing.assert_array_equal(points.xyz, xyz)
    np.testing.assert_array_equal(points.rgb, rgb)
    np.testing.assert_array_equal(points.station, station)
    np.testing.assert_array_equal(points.index, np.arange(len(xyz)))
    np.testing.assert_array_equal(store.offset, reference.offset)
    assert abs(store.offset[0]) > 1000, "the far-off scene was recentred"
    np.testing.assert_array_equal(store.origins(), np.array([s.origin for s in reference.scans]))
    assert [s.name for s in store.stations] == ["s0.ply", "s1.ply"]
    assert len(store.manifest.tiles) > 20, "the room spans many 1 m tiles"


def test_points_read_become_the_scans_the_in_memory_stages_take(store: TileStore, reference) -> None:
    scans = store.as_scans(_everything(store))
    for mine, theirs in zip(scans, reference.scans, strict=True):
        assert (mine.name, mine.has_colour, mine.warnings) == (theirs.name, theirs.has_colour, theirs.warnings)
        np.testing.assert_array_equal(mine.xyz, theirs.xyz)
        np.testing.assert_array_equal(mine.rgb, theirs.rgb)
        np.testing.assert_array_equal(mine.origin, theirs.origin)
    corner = np.array(SHIFT) - store.offset
    part = store.as_scans(store.read_box(corner + [4.0, 3.0, 0.0], corner + [7.0, 5.0, 3.0]))
    assert [s.name for s in part] == ["s0.ply", "s1.ply"] and all(0 < s.n_points < 50_000 for s in part)


def test_a_band_is_the_brute_force_filter_of_all_points(store: TileStore, reference) -> None:
    xyz, _ = merged_cloud(reference.scans)
    origin = np.array([1.3, 0.4, 0.2]) + (np.array(SHIFT) - reference.offset)
    frame = WallFrame.vertical(origin, np.array([np.sin(0.3), np.cos(0.3), 0.0]))
    band = store.read_band(frame, width=2.5, height=1.5, behind_m=0.2, front_m=0.4)
    depth = frame.depth_of(xyz)
    s, t, _ = frame.to_wall(xyz)
    inside = np.flatnonzero((depth > -np.float32(0.2)) & (depth < np.float32(0.4)) & (s >= 0) & (s <= 2.5)
                            & (t >= 0) & (t <= 1.5))
    assert len(inside) > 1000
    np.testing.assert_array_equal(band.index, inside)
    np.testing.assert_array_equal(band.xyz, xyz[inside])


def test_only_the_tiles_a_read_needs_are_opened(store: TileStore) -> None:
    total = len(store.manifest.tiles)
    corner = np.array(SHIFT) - store.offset  # the room's, local frame
    lo = corner + np.array([0.2, 0.2, 0.1])
    hi = lo + np.array([0.5, 0.5, 0.5])  # within one 1 m tile, or at most 2 × 2 × 2 of them
    before = store.tiles_read
    box = store.read_box(lo, hi)
    opened = store.tiles_read - before
    assert 1 <= opened <= 8 < total
    assert len(box) and np.all((box.xyz >= lo.astype(np.float32)) & (box.xyz <= hi.astype(np.float32)))
    before = store.tiles_read
    frame = WallFrame.vertical(corner + [6.0, 0.0, 0.0], np.array([-1.0, 0.0, 0.0]))
    band = store.read_band(frame, width=4.0, height=2.7, behind_m=0.15, front_m=0.3)
    opened = store.tiles_read - before
    assert len(band) > 1000
    assert opened <= 2 * 5 * 3 < total, "one wall of the room: a slab of tiles, not the room"


def test_an_interrupted_build_continues_with_the_scans_not_done(scene: list[Path], reference, tmp_path: Path
                                                                ) -> None:
    class Stop(Exception):
        pass

    def stop_in_second_scan(stage: str, fraction: float) -> None:
        if stage == "reading s1.ply":
            raise Stop

    folder = tmp_path / "tiles"
    with pytest.raises(Stop):
        build_store(folder, scene, tile_m=1.0, buffer_points=20_000, progress=Progress(stop_in_second_scan))
    assert (folder / "scans" / "0000.json").is_file() and not (folder / "scans" / "0001.json").exists()
    assert list((folder / "tiles").glob("*/s0001-*.parquet")), "the second scan had written parts"
    with pytest.raises(TileStoreError, match="no tile store here"):
        TileStore.open(folder)

    stages: list[str] = []
    store = build_store(folder, scene, tile_m=1.0, buffer_points=20_000,
                        progress=Progress(lambda stage, fraction: stages.append(stage)))
    assert "reading s1.ply" in stages and "reading s0.ply" not in stages, "the first scan was not read again"
    xyz, _ = merged_cloud(reference.scans)
    np.testing.assert_array_equal(_everything(store).xyz, xyz)
    listed = {f"{'_'.join(map(str, e.key))}/{p}" for e in store.manifest.tiles for p in e.parts}
    on_disk = {f"{p.parent.name}/{p.name}" for p in (folder / "tiles").glob("*/s*-*[0-9].parquet")}
    assert on_disk == listed, "the interrupted scan's parts were removed, not kept beside the new ones"


def test_a_complete_store_is_opened_not_rebuilt_and_a_changed_input_rebuilds(scene: list[Path], tmp_path: Path
                                                                               ) -> None:
    folder = tmp_path / "tiles"
    first = build_store(folder, scene[:1], tile_m=1.0)
    stages: list[str] = []
    again = build_store(folder, scene[:1], tile_m=1.0, progress=Progress(lambda s, f: stages.append(s)))
    assert stages == [] and again.manifest == first.manifest
    both = build_store(folder, scene, tile_m=1.0)
    assert [s.name for s in both.stations] == ["s0.ply", "s1.ply"]


def test_a_manifest_of_another_version_is_one_clear_error_and_a_build_replaces_it(scene: list[Path],
                                                                                   tmp_path: Path) -> None:
    folder = tmp_path / "tiles"
    build_store(folder, scene[:1], tile_m=2.0)
    manifest = json.loads((folder / "manifest.json").read_text())
    manifest["version"] = TILES_VERSION + 1
    (folder / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(TileStoreError) as refused:
        TileStore.open(folder)
    assert str(refused.value) == (f"{folder / 'manifest.json'}: a tile store of format 'asis-tiles' version "
                                  f"{TILES_VERSION + 1}; this asis reads version {TILES_VERSION}: delete {folder} "
                                  "and it is rebuilt")
    rebuilt = build_store(folder, scene[:1], tile_m=2.0)
    assert rebuilt.manifest.version == TILES_VERSION and rebuilt.n_points > 0


@pytest.mark.parametrize("damage", ["garbage", "truncated", "missing"])
def test_a_corrupt_tile_file_is_named(scene: list[Path], tmp_path: Path, damage: str) -> None:
    folder = tmp_path / "tiles"
    store = build_store(folder, scene[:1], tile_m=2.0)
    entry = store.manifest.tiles[0]
    part = folder / "tiles" / "_".join(map(str, entry.key)) / entry.parts[0]
    data = part.read_bytes()
    if damage == "missing":
        part.unlink()
    else:
        part.write_bytes(b"not parquet at all" * 10 if damage == "garbage" else data[: len(data) // 2])
    with pytest.raises(TileStoreError) as refused:
        _everything(TileStore.open(folder))
    problem = "tile file missing" if damage == "missing" else "corrupt tile file ("
    assert str(refused.value).startswith(f"{part}: {problem}")
    assert "delete the tile store and it is rebuilt" in str(refused.value)


def test_a_build_interrupted_while_finishing_reads_no_scan_again(scene: list[Path], tmp_path: Path) -> None:
    def stop_finishing(stage: str, fraction: float) -> None:
        if stage == "tile overviews" and fraction > 0.5:
            raise KeyboardInterrupt

    folder = tmp_path / "tiles"
    with pytest.raises(KeyboardInterrupt):
        build_store(folder, scene[:1], tile_m=2.0, progress=Progress(stop_finishing))
    assert not (folder / "manifest.json").exists()
    stages: list[str] = []
    store = build_store(folder, scene[:1], tile_m=2.0, progress=Progress(lambda s, f: stages.append(s)))
    assert set(stages) == {"tile overviews"}
    assert store.n_points == len(read_scans(scene[:1]).scans[0].xyz) == len(_everything(store))


def test_nan_points_are_dropped_and_an_all_nan_scan_is_refused(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    xyz = rng.uniform(0, 3, (5000, 3))
    xyz[::7, 1] = np.nan
    write_ply(tmp_path / "some.ply", xyz)
    write_ply(tmp_path / "none.ply", np.full((100, 3), np.nan))
    store = build_store(tmp_path / "tiles", [tmp_path / "some.ply"])
    points = _everything(store)
    assert len(points) == store.n_points == 5000 - len(xyz[::7])
    assert store.stations[0].dropped_nonfinite == len(xyz[::7]) and not store.stations[0].has_colour
    assert np.isfinite(points.xyz).all() and (points.rgb == 128).all()
    with pytest.raises(ScanError, match="none.ply: empty cloud: all 100 points have NaN"):
        build_store(tmp_path / "bad", [tmp_path / "some.ply", tmp_path / "none.ply"])
    with pytest.raises(TileStoreError, match="no tile store here"):
        TileStore.open(tmp_path / "bad")
    empty = build_store(tmp_path / "empty", [])
    assert empty.n_points == 0 and len(_everything(empty)) == 0 and len(empty.sample(10)) == 0


def test_the_sample_is_even_over_surfaces_not_dense_near_the_scanner(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    dense = plane_points(rng, (0, 0, 0), (1, 0, 0), (0, 1, 0), (2.0, 2.0), 0.004, 0.001)  # 10 pts per cm²...
    sparse = plane_points(rng, (3, 0, 0), (1, 0, 0), (0, 1, 0), (2.0, 2.0), 0.0126, 0.001)  # ...10× fewer
    write_ply(tmp_path / "floor.ply", np.vstack([dense, sparse]))
    store = build_store(tmp_path / "tiles", [tmp_path / "floor.ply"], overview_voxel_m=0.05)
    sample = store.sample(2000, seed=3)
    assert len(sample) == 2000
    x = sample.xyz[:, 0] + store.offset[0]
    on_dense, on_sparse = int(np.sum(x < 2.5)), int(np.sum(x >= 2.5))
    assert len(dense) / len(sparse) > 9
    assert 0.85 < on_dense / on_sparse < 1.15, (on_dense, on_sparse)
    again = store.sample(2000, seed=3)
    np.testing.assert_array_equal(again.index, sample.index)


def test_a_wall_imaged_from_the_store_equals_the_in_memory_image(store: TileStore, reference) -> None:
    _, truth = box_room(shift=SHIFT)
    local = np.array(SHIFT) - reference.offset
    walls = [Wall(np.asarray(w["origin"]) - reference.offset, np.asarray(w["normal"]), w["width"], w["height"],
                  0, 0.0, f"W{k + 1}") for k, w in enumerate(truth)]  # the true walls: no RANSAC in this test
    segmentation = Segmentation(float(local[2]), float(local[2]) + 2.7, walls)
    params = OrthoParams(pixel_size_m=0.01)
    in_memory = image_walls(reference.scans, segmentation, reference.offset, params)
    gains = store_station_gains(store, segmentation.walls)
    assert not np.allclose(gains, 1.0), "the second scan is brighter: gains differ from one"
    assert len(in_memory.images) == 4
    behind_cabinet = next(image for image in in_memory.images if image.wall.normal[1] > 0.9)
    assert (~behind_cabinet.valid).sum() > 5000 and behind_cabinet.record.openings == [], (
        "the hole behind the cabinet is a shadow, not a window: the clutter counts")
    from_store = image_walls_from_store(store, segmentation, params)
    assert from_store.records() == in_memory.records()
    assert (from_store.warnings, from_store.colour_spread) == (in_memory.warnings, in_memory.colour_spread)
    for image, expected in zip(from_store.images, in_memory.images, strict=True):
        for name in ("rgb_raw", "rgb", "depth_mm", "count", "valid", "visible", "highlights"):
            np.testing.assert_array_equal(getattr(image, name), getattr(expected, name), err_msg=name)
    before = store.tiles_read
    image_wall_from_store(store, behind_cabinet.wall, segmentation, params, gains=gains)
    band_tiles = len(store.band(behind_cabinet.wall.frame, width=6.0, height=2.7, behind_m=0.15, front_m=0.3).keys)
    opened = store.tiles_read - before
    assert band_tiles < opened <= len(store.manifest.tiles), "band and shadow region: each tile read once"


def test_a_projects_store_holds_its_scans_in_project_order(scene: list[Path], tmp_path: Path) -> None:
    from pipeline.project import create_project
    from pipeline.tiles import project_store

    project, _ = create_project(tmp_path / "project", scene[::-1])
    store = project_store(project)
    assert (tmp_path / "project" / "cache" / "tiles" / "manifest.json").is_file()
    assert [s.name for s in store.stations] == [r.name for r in project.record.scans] == ["s1.ply", "s0.ply"]
    scans = project.load_scans()
    xyz, station = merged_cloud(scans)
    points = _everything(store)
    np.testing.assert_array_equal(points.xyz, xyz)
    np.testing.assert_array_equal(points.station, station)
    np.testing.assert_array_equal(store.offset, project.offset)
    np.testing.assert_array_equal(store.origins(), np.array([s.origin for s in scans]))
    stages: list[str] = []
    project_store(project, Progress(lambda stage, fraction: stages.append(stage)))
    assert stages == [], "a current store is opened, not read again"


def test_build_memory_does_not_grow_with_the_number_of_points(tmp_path: Path) -> None:
    """Peak of numpy's allocations (tracemalloc) while building from 0.3 M and from 4× as many points: about
    equal: one reader chunk (262,144 points) and the buffer, whatever the size of the cloud."""
    import tracemalloc

    rng = np.random.default_rng(2)
    peaks = []
    for n in (300_000, 1_200_000):
        path = tmp_path / f"cloud{n}.ply"
        write_ply(path, rng.uniform(0, 20, (n, 3)).astype(np.float32), rng.integers(0, 255, (n, 3)).astype(np.uint8))
        tracemalloc.start()
        store = build_store(tmp_path / f"tiles{n}", [path], tile_m=4.0, buffer_points=100_000)
        peaks.append(tracemalloc.get_traced_memory()[1])
        tracemalloc.stop()
        assert store.n_points == n
    print(f"build peaks {peaks[0] / 2**20:.1f} MB and {peaks[1] / 2**20:.1f} MB")
    assert peaks[1] < 1.15 * peaks[0]


def test_in_box_keeps_exactly_the_points_on_or_inside_the_bounds() -> None:
    """Float32 points against float64 bounds compare exactly: a point a float32 step outside is out."""
    lo, hi = np.array([0.1, -1.0, 2.0]), np.array([0.3, 1.0, 2.5])
    inside = np.array([[0.2, 0.0, 2.2], [0.1, -1.0, 2.0]], np.float32)  # on lo: float32 0.1 rounds up
    points = np.vstack([inside, [[0.4, 0.0, 2.2], [0.2, 0.0, 2.6], [0.2, -1.5, 2.2]]]).astype(np.float32)
    expected = np.all((points >= lo) & (points <= hi), axis=1)
    assert np.array_equal(in_box(points, lo, hi), expected)
    assert in_box(points, lo, hi).tolist() == [True, True, False, False, False]


def test_a_tile_read_again_is_not_decoded_again(store: TileStore) -> None:
    corner = np.array(SHIFT) - store.offset
    lo, hi = corner + np.array([0.5, 0.5, 0.2]), corner + np.array([2.5, 2.0, 1.5])
    first = store.read_box(lo, hi)
    other = TileStore.open(store.folder)  # what each face's task does: its own handle on the same store
    again = other.read_box(lo, hi)
    assert other.tiles_read >= 1 and other.tiles_opened == 0, "every tile came from the process's cache"
    for name in ("xyz", "rgb", "station", "index"):
        np.testing.assert_array_equal(getattr(again, name), getattr(first, name), err_msg=name)


def test_an_uncached_read_leaves_the_tile_cache_as_it_was(store: TileStore, monkeypatch: pytest.MonkeyPatch) -> None:
    from pipeline import tiles

    monkeypatch.setattr(tiles, "_CACHE", tiles.TileCache(tiles.TILE_CACHE_BYTES))
    corner = np.array(SHIFT) - store.offset
    lo, hi = corner + np.array([0.5, 0.5, 0.2]), corner + np.array([2.5, 2.0, 1.5])
    handles = [TileStore.open(store.folder) for _ in range(4)]
    reads = [handles[0].read_box(lo, hi, cached=False), handles[1].read_box(lo, hi, cached=False),
             handles[2].read_box(lo, hi), handles[3].read_box(lo, hi)]
    opened = [handle.tiles_opened for handle in handles]
    assert opened[0] >= 1 and opened == [opened[0], opened[0], opened[0], 0], "decoded each time until cached"
    for read in reads[1:]:
        np.testing.assert_array_equal(read.xyz, reads[0].xyz)


def test_the_tile_cache_keeps_to_its_budget_dropping_the_least_recently_used() -> None:
    def tile(n: int) -> Points:
        return Points(np.zeros((n, 3), np.float32), np.zeros((n, 3), np.uint8), np.zeros(n, np.uint16),
                      np.arange(n, dtype=np.uint64))

    size = 25 * 1000  # bytes of a 1,000-point tile: 12 xyz + 3 rgb + 2 station + 8 index a point
    cache = TileCache(budget=3 * size)
    for key in "abc":
        cache.put((key,), tile(1000))
    assert cache.get(("a",)) is not None  # a is now the most recently used: b goes first
    cache.put(("d",), tile(1000))
    assert [cache.get((key,)) is not None for key in "abcd"] == [True, False, True, True]
    cache.put(("big",), tile(4000))  # larger than the whole budget: not kept, nothing dropped for it
    assert cache.get(("big",)) is None and cache.get(("c",)) is not None
    kept = cache.get(("a",))
    assert kept is not None and not kept.xyz.flags.writeable, "readers share the arrays: read-only"
