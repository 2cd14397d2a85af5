"""The wall cache reads back exactly what was saved, and anything else in it is recomputed, never trusted."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pipeline.errors import AsisError
from pipeline.models import OrthoParams, WallParams, WallRecord
from pipeline.wallcache import load_wall_image, load_wall_set, save_wall_set
from pipeline.wallimages import WallImage, WallSet
from pipeline.walls import Wall

SHAPE = (6, 8)


def _saved(folder: Path) -> Path:
    record = WallRecord(id="W1", origin=(1.0, 2.0, 0.0), u=(1.0, 0.0, 0.0), normal=(0.0, 1.0, 0.0), width=0.04,
                        height=0.03)
    wall = Wall(np.array([1.0, 2.0, 0.0]), np.array([0.0, 1.0, 0.0]), 0.04, 0.03, 10, 0.001, "W1")
    rgb = np.full((*SHAPE, 3), 120, np.uint8)
    depth = np.zeros(SHAPE, np.float32)
    valid = np.ones(SHAPE, bool)
    image = WallImage(record, wall, rgb, rgb, depth, np.ones(SHAPE, np.uint16), valid, valid,
                      np.zeros(SHAPE, bool))
    folder.mkdir(parents=True)
    save_wall_set(folder, WallSet([image], 0.0, 2.7, [], {"W1": (3.0, 1.0)}), WallParams(), OrthoParams())
    return folder


def test_a_saved_wall_set_reads_back(tmp_path: Path) -> None:
    wall_set = load_wall_set(_saved(tmp_path / "c"), np.zeros(3))
    assert wall_set is not None and [i.record.id for i in wall_set.images] == ["W1"]
    assert wall_set.images[0].depth_mm.shape == SHAPE and wall_set.colour_spread == {"W1": (3.0, 1.0)}


@pytest.mark.parametrize("corrupt", [
    lambda f: (f / "walls.json").write_bytes(b"\xff\xfe garbage"),
    lambda f: (f / "walls.json").write_text("[" * 50_000 + "]" * 50_000),
    lambda f: (f / "walls.json").write_text(json.dumps(
        json.loads((f / "walls.json").read_text()) | {"walls": [{"origin": [0, 0, 0]}]})),
    lambda f: (f / "walls.json").write_text((f / "walls.json").read_text().replace('"floor_z": 0.0',
                                                                                   '"floor_z": NaN')),
    lambda f: np.save(f / "W1_depth.npy", np.zeros((3, 3), np.float32)),
    lambda f: np.save(f / "W1_count.npy", np.zeros(SHAPE, np.float64)),
    lambda f: np.save(f / "W1_depth.npy", np.full(SHAPE, None, object), allow_pickle=True),
], ids=["garbage", "nesting", "wall-without-id", "nan", "depth-shape", "count-dtype", "object-array"])
def test_a_corrupt_cache_is_recomputed(tmp_path: Path, corrupt) -> None:
    folder = _saved(tmp_path / "c")
    corrupt(folder)
    assert load_wall_set(folder, np.zeros(3)) is None


def test_one_wall_reads_back_alone_and_a_missing_one_is_named(tmp_path: Path) -> None:
    folder = _saved(tmp_path / "c")
    image = load_wall_image(folder, "W1")
    assert image.record.id == "W1" and image.depth_mm.shape == SHAPE and image.visible.all()
    with pytest.raises(AsisError) as caught:
        load_wall_image(folder, "W9")
    assert str(caught.value) == f"{folder / 'walls.json'}: no wall W9 in the wall cache"
    with pytest.raises(AsisError) as caught:
        load_wall_image(tmp_path / "elsewhere", "W1")
    assert str(caught.value) == f"{tmp_path / 'elsewhere'}: no wall cache here (no walls.json)"


def test_the_pixel_size_reads_back_from_the_cache_parameters(tmp_path: Path) -> None:
    folder = tmp_path / "c"
    record = WallRecord(id="W1", origin=(0.0, 0.0, 0.0), u=(1.0, 0.0, 0.0), normal=(0.0, 1.0, 0.0), width=0.037,
                        height=0.026)  # 7.4 × 5.2 pixels of 5 mm, rounded up to 8 × 6
    wall = Wall(np.zeros(3), np.array([0.0, 1.0, 0.0]), 0.037, 0.026, 10, 0.001, "W1")
    rgb = np.full((*SHAPE, 3), 120, np.uint8)
    valid = np.ones(SHAPE, bool)
    image = WallImage(record, wall, rgb, rgb, np.zeros(SHAPE, np.float32), np.ones(SHAPE, np.uint16), valid, valid,
                      np.zeros(SHAPE, bool), 0.005)
    folder.mkdir(parents=True)
    save_wall_set(folder, WallSet([image], 0.0, 2.7, [], {}), WallParams(), OrthoParams(pixel_size_m=0.005))
    wall_set = load_wall_set(folder, np.zeros(3))
    assert wall_set is not None and wall_set.images[0].pixel_size_m == 0.005
    assert load_wall_image(folder, "W1").pixel_size_m == 0.005


def test_the_colour_gains_read_back_exactly_and_an_older_cache_without_them_still_reads(tmp_path: Path) -> None:
    folder = _saved(tmp_path / "old")
    summary = json.loads((folder / "walls.json").read_text())
    assert summary["station_gains"] is None  # a wall set made without gains keeps none
    del summary["station_gains"]  # as a cache written before the gains were kept
    (folder / "walls.json").write_text(json.dumps(summary))
    old = load_wall_set(folder, np.zeros(3))
    assert old is not None and old.gains is None and [i.record.id for i in old.images] == ["W1"]

    gains = np.array([[1.0, 0.9, 1.1], [0.8123457, 1.2345679, 1.0000001]], np.float32)
    old.gains = gains
    again = tmp_path / "new"
    again.mkdir()
    save_wall_set(again, old, WallParams(), OrthoParams())
    kept = load_wall_set(again, np.zeros(3))
    assert kept is not None and kept.gains is not None and kept.gains.dtype == np.float32
    np.testing.assert_array_equal(kept.gains, gains)


class _Counted:
    """`store_station_gains` counting its calls."""

    def __init__(self) -> None:
        self.calls = 0

    def __call__(self, store, walls) -> np.ndarray:
        self.calls += 1
        return np.full((len(store.stations), 3), 0.5, np.float32)


def test_wall_gains_are_the_wall_sets_own_and_an_older_cache_computes_them_once(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from pipeline import wallcache

    class Store:
        stations = [object(), object()]

    counted = _Counted()
    monkeypatch.setattr(wallcache, "store_station_gains", counted)
    folder = _saved(tmp_path / "c")
    wall_set = load_wall_set(folder, np.zeros(3))
    assert wall_set is not None and wall_set.gains is None
    gains = wallcache.wall_gains(folder, wall_set, Store())  # type: ignore[arg-type]
    assert counted.calls == 1 and (gains == 0.5).all() and wall_set.gains is gains
    reread = load_wall_set(folder, np.zeros(3))  # the next run reads them from walls.json
    assert reread is not None and reread.gains is not None
    np.testing.assert_array_equal(wallcache.wall_gains(folder, reread, Store()), gains)  # type: ignore[arg-type]
    assert counted.calls == 1
