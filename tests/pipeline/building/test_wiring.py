"""The building segmentation behind `segment_walls` and the wall images: faces with their own heights."""

from __future__ import annotations

import json
import pickle

import numpy as np
import pytest
from distributed import get_task_stream

from pipeline.distributed import Cluster, Connection
from pipeline.io import Scan
from pipeline.io.ply import write_ply
from pipeline.models import OrthoParams, WallParams
from pipeline.ortho import image_shape
from pipeline.progress import Progress
from pipeline.survey import imaging_structure, segment_store
from pipeline.tiles import TileStore, build_store
from pipeline.wallimages import image_wall_from_store, image_walls, store_station_gains
from pipeline.walls import Segmentation, segment_walls
from tests.pipeline.synthetic import two_storey_building


@pytest.fixture(scope="module")
def scans() -> list[Scan]:
    planted = two_storey_building(shift=(1.0, 2.0, 0.4))
    grey = np.full((len(planted.xyz), 3), 180, np.uint8)
    return [Scan(f"station_{k + 1}.ply", None, planted.xyz[planted.station == k],  # type: ignore[arg-type]
                 grey[planted.station == k], True, origin) for k, origin in enumerate(planted.origins)]


@pytest.fixture(scope="module")
def segmentation(scans: list[Scan]) -> Segmentation:
    return segment_walls(scans)


def test_segment_walls_gives_the_faces_of_each_room_with_storey_and_heights(segmentation) -> None:
    assert [s.id for s in segmentation.storeys] == ["S1", "S2"]
    assert len(segmentation.rooms) == 5 and len(segmentation.walls) == 20
    assert segmentation.floor_z == pytest.approx(0.4, abs=0.01)
    assert segmentation.ceiling_z == pytest.approx(6.0, abs=0.01)
    upper = [w for w in segmentation.walls if w.storey == "S2"]
    assert len(upper) == 8 and all(w.room is not None and w.room.startswith("S2-") for w in upper)
    for wall in segmentation.walls:
        floor = 0.4 if wall.storey == "S1" else 3.4
        assert wall.origin[2] == pytest.approx(floor, abs=0.01), wall.id
        assert wall.height == pytest.approx(2.7 if wall.storey == "S1" else 2.6, abs=0.01), wall.id
        assert wall.rms_m < 0.003, wall.id


def test_each_face_is_imaged_between_its_own_floor_and_ceiling(scans, segmentation) -> None:
    params = OrthoParams(pixel_size_m=0.02)
    wall_set = image_walls(scans, segmentation, np.zeros(3), params)
    assert len(wall_set.images) == len(segmentation.walls)
    for image in wall_set.images:
        assert image.rgb.shape[:2] == image_shape(image.wall, params.pixel_size_m)
        assert image.record.storey == image.wall.storey and image.record.room == image.wall.room
        assert image.valid.mean() > 0.6, image.record.id  # no storey's points fall off its faces' images


@pytest.fixture(scope="module")
def store(scans: list[Scan], tmp_path_factory: pytest.TempPathFactory) -> TileStore:
    folder = tmp_path_factory.mktemp("building")
    for scan in scans:
        write_ply(folder / scan.name, np.asarray(scan.xyz, np.float64), np.asarray(scan.rgb))
    (folder / "poses.json").write_text(json.dumps({"scans": {s.name: {"origin": list(s.origin)} for s in scans}}))
    return build_store(folder / "tiles", [folder / s.name for s in scans])


def test_the_rooms_faces_on_two_workers_are_the_faces_found_in_one_process(store: TileStore) -> None:
    serial = segment_store(store, WallParams())
    told: list[str] = []
    with Connection(Cluster(workers=2)) as connection, get_task_stream(client=connection.client) as stream:
        spread = segment_store(store, WallParams(), Progress(lambda stage, _: told.append(stage)), cluster=connection)
    assert len(stream.data) == 5, "one task per room ran on the workers"
    assert len(serial.walls) == 20 and [w.record(np.zeros(3)) for w in spread.walls] == [
        w.record(np.zeros(3)) for w in serial.walls]
    assert [(r.id, r.stations) for r in spread.rooms] == [(r.id, r.stations) for r in serial.rooms]
    assert "faces of the rooms: 5/5" in told


def test_an_image_task_carries_the_rooms_without_their_plans_and_images_the_same(store: TileStore) -> None:
    segmentation = segment_store(store, WallParams())
    light = imaging_structure(segmentation)
    assert len(light.rooms) == len(segmentation.rooms) == 5
    assert len(pickle.dumps(light)) < len(pickle.dumps(segmentation)) / 3
    params, gains = OrthoParams(pixel_size_m=0.02), store_station_gains(store, segmentation.walls)
    for wall in segmentation.walls[::3]:
        full = image_wall_from_store(store, wall, segmentation, params, gains=gains)
        task = image_wall_from_store(store, wall, light, params, gains=gains)
        assert full.valid.mean() > 0.6 and task.record == full.record, wall.id
        for name in ("depth_mm", "rgb", "valid", "visible"):
            np.testing.assert_array_equal(getattr(task, name), getattr(full, name), err_msg=f"{wall.id} {name}")
