"""A box read from scans in memory is the box the tile store gives of the same scans, point for point, so a stage
written against `BoxRead` finds the same on scan files, on a project and on a cluster."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import numpy as np
import pytest

from pipeline.box_read import StoreBoxes, scans_boxes
from pipeline.io import read_scans
from pipeline.io.ply import write_ply
from pipeline.tiles import Points, TileStore, build_store
from tests.pipeline.synthetic import box_room

SHIFT = (2500.5, -4100.25, 30.0)
"""Far from the origin, so the store's offset matters."""


@pytest.fixture(scope="module")
def scene(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """Two stations of one room (different noise and scanner positions) as PLY files with poses.json."""
    folder = tmp_path_factory.mktemp("scene")
    poses = {}
    for k in range(2):
        scan, _ = box_room(shift=SHIFT, seed=k, spacing=0.03)
        write_ply(folder / f"s{k}.ply", np.asarray(scan.xyz, np.float64), np.asarray(scan.rgb))
        poses[f"s{k}.ply"] = {"origin": (np.asarray(scan.origin) + [k - 0.5, 0.3 * k, 0.0]).tolist()}
    (folder / "poses.json").write_text(json.dumps({"scans": poses}))
    return [folder / "s0.ply", folder / "s1.ply"]


@pytest.fixture(scope="module")
def store(scene: list[Path], tmp_path_factory: pytest.TempPathFactory) -> TileStore:
    return build_store(tmp_path_factory.mktemp("store") / "tiles", scene, tile_m=1.0, buffer_points=20_000)


def _assert_same(mine: Points, theirs: Points) -> None:
    for name in ("xyz", "rgb", "station", "index"):
        np.testing.assert_array_equal(getattr(mine, name), getattr(theirs, name), err_msg=name)


@pytest.mark.parametrize("box", [((4.0, 3.0, 0.0), (7.0, 5.0, 3.0)), ((-1.0, -1.0, 1.2), (9.0, 0.2, 1.3))])
def test_scans_in_memory_give_the_stores_points_of_a_box(scene: list[Path], store: TileStore,
                                                         box: tuple) -> None:
    scans = read_scans(scene).scans
    corner = np.array(SHIFT) - store.offset
    lo, hi = corner + box[0], corner + box[1]
    theirs = store.read_box(lo, hi)
    assert 1000 < len(theirs) < sum(s.n_points for s in scans)
    assert set(np.unique(theirs.station)) == {0, 1}, "both scans see the box"
    _assert_same(scans_boxes(scans)(lo, hi), theirs)


def test_a_box_on_or_just_past_a_points_coordinate_is_read_as_the_store_reads_it(scene: list[Path], store: TileStore
                                                                  ) -> None:
    scans = read_scans(scene).scans
    edge = np.float64(scans[1].xyz[1234, 0])
    on = np.array([edge, -1e5, -1e5]), np.array([edge + 0.5, 1e5, 1e5])
    past = np.array([np.nextafter(edge, np.inf), -1e5, -1e5]), on[1]  # rounds back onto the point in float32
    with_it, without = scans_boxes(scans)(*on), scans_boxes(scans)(*past)
    assert np.any(with_it.xyz[:, 0] == np.float32(edge)) and not np.any(without.xyz[:, 0] == np.float32(edge))
    _assert_same(with_it, store.read_box(*on))
    _assert_same(without, store.read_box(*past))


def test_store_boxes_pickle_and_read_the_store_where_they_are_opened(store: TileStore) -> None:
    read = pickle.loads(pickle.dumps(StoreBoxes(store.folder)))
    lo, hi = np.full(3, -1e5), np.full(3, 1e5)
    _assert_same(read(lo, hi), store.read_box(lo, hi))


def test_no_scans_read_as_an_empty_box() -> None:
    points = scans_boxes([])(np.zeros(3), np.ones(3))
    assert len(points) == 0 and points.xyz.shape == (0, 3) and points.station.dtype == np.uint16
