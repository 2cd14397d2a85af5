"""The wall cache reads back exactly what was saved, and anything else in it is recomputed, never trusted."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import cv2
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
    lambda f: cv2.imwrite(str(f / "W1_rgb.png"), np.zeros((SHAPE[0], SHAPE[1] + 1, 3), np.uint8)),
    lambda f: cv2.imwrite(str(f / "W1_mask.png"), np.zeros((*SHAPE, 3), np.uint8)),
    lambda f: (f / "W1_highlights.png").write_bytes(b"GIF89a"),
    lambda f: (f / "W1_count.npy").unlink(),
], ids=["garbage", "nesting", "wall-without-id", "nan", "depth-shape", "count-dtype", "object-array", "rgb-size",
        "mask-in-colour", "not-a-png", "count-missing"])
def test_a_corrupt_cache_is_recomputed(tmp_path: Path, corrupt) -> None:
    folder = _saved(tmp_path / "c")
    corrupt(folder)
    assert load_wall_set(folder, np.zeros(3)) is None


def test_a_cached_wall_set_reads_an_image_only_when_it_is_used(tmp_path: Path) -> None:
    """Its faces come from walls.json alone, and an image whose body is damaged past its header (as a copy cut
    short) is found when it is read, with the file named, never as a wrong image."""
    folder = _saved(tmp_path / "c")
    png = (folder / "W1_rgb.png").read_bytes()
    (folder / "W1_rgb.png").write_bytes(png[:-12])  # cut short: its end is missing
    wall_set = load_wall_set(folder, np.zeros(3))
    assert wall_set is not None and [r.id for r in wall_set.records()] == ["W1"]
    assert wall_set.faces[0].wall.inliers == 10 and wall_set.pixel_size_m == OrthoParams().pixel_size_m
    with pytest.raises(AsisError, match=r"wall cache unreadable: W1_rgb.png unreadable .*asis walls --force"):
        wall_set.image("W1")
    (folder / "W1_rgb.png").write_bytes(png)
    image = wall_set.image("W1")
    assert image is not None and image.depth_mm.shape == SHAPE and wall_set.image("W9") is None


def test_images_read_when_used_keep_the_last_read_within_their_budget(monkeypatch: pytest.MonkeyPatch) -> None:
    from pipeline import wallimages
    from pipeline.wallimages import Face, ReadWhenUsed

    faces = [Face(WallRecord(id=f"W{k}", origin=(0.0, 0.0, 0.0), u=(1.0, 0.0, 0.0), normal=(0.0, 1.0, 0.0),
                             width=1.0, height=1.0), None, 0.005) for k in range(3)]  # type: ignore[arg-type]
    read: list[str] = []

    def reader(face: Face) -> np.ndarray:
        read.append(face.record.id)
        return np.zeros(100, np.uint8)  # type: ignore[return-value]  # 100 bytes an image

    images = ReadWhenUsed(faces, reader)  # type: ignore[arg-type]
    monkeypatch.setattr(wallimages, "image_bytes", len)
    for index in (0, 0, -1, 0):  # no budget: only the last one read is kept
        images[index]
    assert read == ["W0", "W2", "W0"]
    images.keep_bytes = 200  # two of them
    read.clear()
    for index in (1, 0, 1, 2, 0, 1):
        images[index]
    assert read == ["W1", "W2", "W0", "W1"]
    assert len(images) == 3 and len(list(images)) == 3 and len(images[1:]) == 2
    with pytest.raises(IndexError):
        images[3]


def test_a_cached_wall_set_keeps_its_last_image_and_pickles_without_it(tmp_path: Path) -> None:
    wall_set = load_wall_set(_saved(tmp_path / "c"), np.zeros(3))
    assert wall_set is not None
    first = wall_set.image("W1")
    assert first is not None and wall_set.image("W1") is first  # the last one read is kept
    copied = pickle.loads(pickle.dumps(wall_set))  # as a task would carry it: the faces, not what was read
    assert copied.image("W1") is not first and copied.image("W1").depth_mm.shape == SHAPE
    from pipeline.wallimages import image_bytes

    assert image_bytes(first) == SHAPE[0] * SHAPE[1] * (3 + 3 + 4 + 2 + 1 + 1 + 1)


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
