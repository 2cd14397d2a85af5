"""Free-standing objects: a planted box on a synthetic floor is found, boxed to 3 cm / 5° and recognised."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from distributed import get_task_stream

from pipeline.distributed import Cluster as DaskCluster
from pipeline.distributed import Connection
from pipeline.freestanding import Cluster, completed, detect_free_standing, find_objects, recognise
from pipeline.library import LibraryError, load_library
from pipeline.models import DetectionsFile, FreeStandingParams, LibraryEntry
from pipeline.progress import Progress
from pipeline.tiles import Points, in_box
from pipeline.walls import Wall

RNG = np.random.default_rng(5)


def _wall() -> Wall:
    """A 6 m wall from x = 6 to 0 at y = 0 (u = Z × normal = −X), facing +Y (the room), 2.6 m high."""
    return Wall(origin=np.array([6.0, 0.0, 0.0]), normal=np.array([0.0, 1.0, 0.0]), width=6.0, height=2.6,
                inliers=0, rms_m=0.0, id="W1", storey="S1", room="R1")


def _grid(size: tuple[float, float], step: float = 0.008) -> np.ndarray:
    a, b = np.meshgrid(np.arange(0, size[0], step), np.arange(0, size[1], step))
    return np.column_stack([a.ravel(), b.ravel()])


def _box_surface(center: tuple[float, float], size: tuple[float, float, float], yaw_deg: float, *,
                 seen: str = "front back left right top") -> np.ndarray:
    """Points on the `seen` sides of an upright box standing on z = 0 (front: its −y side; bottom unseen)."""
    sx, sy, sz = size
    local = []
    sides = {"front": (-sx / 2, -sy / 2, sx, 0), "back": (-sx / 2, sy / 2, sx, 0), "left": (-sx / 2, -sy / 2, 0, sy),
             "right": (sx / 2, -sy / 2, 0, sy)}
    for x0, y0, dx, dy in (sides[name] for name in seen.split() if name in sides):
        grid = _grid((max(abs(dx), abs(dy)), sz))
        t = grid[:, 0] / max(abs(dx), abs(dy))
        local.append(np.column_stack([x0 + t * dx, y0 + t * dy, grid[:, 1]]))
    if "top" in seen:
        top = _grid((sx, sy))
        local.append(np.column_stack([top[:, 0] - sx / 2, top[:, 1] - sy / 2, np.full(len(top), sz)]))
    points = np.concatenate(local)
    yaw = math.radians(yaw_deg)
    turn = np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])
    points[:, :2] = points[:, :2] @ turn.T + np.asarray(center)
    return points


def _scene(*, box_yaw_deg: float = 23.0) -> tuple[np.ndarray, np.ndarray]:
    """A floor, a wall with a socket on it, and a 0.5 × 0.4 × 0.9 m box turned by `box_yaw_deg` 20 cm off the
    wall; 2 mm range noise."""
    floor = _grid((6.0, 3.0), 0.01)
    floor = np.column_stack([floor, np.zeros(len(floor))])
    wall = _grid((6.0, 2.6), 0.01)
    wall = np.column_stack([wall[:, 0], np.zeros(len(wall)), wall[:, 1]])
    socket = _grid((0.08, 0.08), 0.004)
    socket = np.column_stack([4.0 + socket[:, 0], np.full(len(socket), 0.009), 0.26 + socket[:, 1]])
    box = _box_surface((2.0, 0.55), (0.5, 0.4, 0.9), box_yaw_deg)
    xyz = np.concatenate([floor, wall, socket, box]) \
        + RNG.normal(0, 0.002, (len(floor) + len(wall) + len(socket) + len(box), 3))
    rgb = np.concatenate([np.full((len(floor), 3), 120), np.full((len(wall), 3), 230), np.full((len(socket), 3), 250),
                          np.tile([200, 30, 30], (len(box), 1))]).astype(np.uint8)
    return xyz.astype(np.float32), rgb


def _yaw_error(a: float, b: float, period: float = 180.0) -> float:
    return abs((a - b + period / 2) % period - period / 2)


def test_a_turned_box_on_the_floor_is_boxed_within_3_cm_and_5_degrees() -> None:
    xyz, rgb = _scene(box_yaw_deg=23.0)
    found = find_objects(xyz, rgb, floor_z=0.0, faces=[_wall()])
    assert len(found) == 1  # the socket on the wall is no free-standing object
    box = found[0]
    assert np.linalg.norm(box.center - np.array([2.0, 0.55, 0.45])) < 0.03
    sizes = sorted(box.size[:2])
    assert abs(sizes[0] - 0.4) < 0.03 and abs(sizes[1] - 0.5) < 0.03 and abs(box.size[2] - 0.9) < 0.03
    assert min(_yaw_error(box.yaw_deg, 23.0), _yaw_error(box.yaw_deg, 113.0)) < 5.0


def test_a_box_seen_from_its_front_and_one_side_only_is_turned_right() -> None:
    """The L a scanner sees: its hull's hypotenuse gives a rectangle of the same area, turned by ~20°."""
    points = _box_surface((2.0, 0.6), (1.0, 0.35, 1.9), 200.0, seen="front left")
    found = find_objects(points.astype(np.float32), np.full((len(points), 3), 150, np.uint8), floor_z=0.0,
                         faces=[_wall()])
    assert len(found) == 1
    assert _yaw_error(found[0].yaw_deg, 200.0, period=180.0) < 2.0
    assert abs(found[0].size[0] - 1.0) < 0.02 and abs(found[0].size[1] - 0.35) < 0.02


def test_stray_returns_off_a_face_do_not_stretch_the_box() -> None:
    """Three returns 3.3 cm past a seen side, among its dense points (DBSCAN core points, so the core filter
    keeps them): the box ends at the side's surface, not at them."""
    points = _box_surface((2.0, 0.6), (1.0, 0.45, 1.05), 0.0, seen="back right top")
    strays = np.array([[2.533, 0.55, 0.98], [2.534, 0.62, 1.0], [2.533, 0.7, 1.01]])
    xyz = np.concatenate([points, strays]).astype(np.float32)
    found = find_objects(xyz, np.full((len(xyz), 3), 150, np.uint8), floor_z=0.0, faces=[_wall()])
    assert len(found) == 1
    assert abs(found[0].size[0] - 1.0) < 0.01 and abs(found[0].center[0] - 2.0) < 0.005


def test_a_long_object_stands_before_the_wall_along_its_long_side() -> None:
    """A 1.0 × 0.35 m shelf 7 cm off the wall behind it, its end 5 cm off a side wall: it stands against the
    wall behind it (its x along that wall), though its end is nearer the side wall."""
    points = _box_surface((4.05, 0.245), (1.0, 0.35, 1.9), 0.0, seen="back right")
    side = Wall(origin=np.array([3.5, 0.0, 0.0]), normal=np.array([1.0, 0.0, 0.0]), width=3.0, height=2.6,
                inliers=0, rms_m=0.0, id="W2", storey="S1", room="R1")
    found = find_objects(points.astype(np.float32), np.full((len(points), 3), 150, np.uint8), floor_z=0.0,
                         faces=[_wall(), side])
    assert len(found) == 1 and found[0].wall.id == "W1"
    assert abs(found[0].size[0] - 1.0) < 0.02 and abs(found[0].size[1] - 0.35) < 0.02


def test_a_shelf_seen_only_from_its_front_is_kept_and_an_open_door_leaf_is_not() -> None:
    """Both are thin planes 2 m high; the leaf stands at its door opening's edge (x = 4, u = 2 on W1), hinged
    there and swung into the room, the shelf's front 50 cm off the wall away from any door."""
    shelf = _box_surface((2.0, 0.5), (1.0, 0.02, 1.9), 0.0, seen="front back")
    leaf = _box_surface((3.98, 0.5), (0.04, 0.9, 2.0), 0.0, seen="left right")
    xyz = np.concatenate([shelf, leaf]) + RNG.normal(0, 0.002, (len(shelf) + len(leaf), 3))
    rgb = np.full((len(xyz), 3), 150, np.uint8)
    found = find_objects(xyz.astype(np.float32), rgb, floor_z=0.0, faces=[_wall()], doors={"W1": [(2.0, 2.9)]})
    assert len(found) == 1 and np.linalg.norm(found[0].center[:2] - (2.0, 0.5)) < 0.03
    assert abs(found[0].size[0] - 1.0) < 0.03 and abs(found[0].size[2] - 1.9) < 0.03
    assert find_objects(xyz.astype(np.float32), rgb, floor_z=0.0, faces=[_wall()]) == [], \
        "no openings known: a thin plane is taken for a leaf"
    side = Wall(origin=np.array([3.5, 0.0, 0.0]), normal=np.array([1.0, 0.0, 0.0]), width=3.0, height=2.6,
                inliers=0, rms_m=0.0, id="W2", storey="S1", room="R1")  # parallel to the leaf, 46 cm from it
    no_door = find_objects(xyz.astype(np.float32), rgb, floor_z=0.0, faces=[_wall(), side], doors={"W1": []})
    assert len(no_door) == 2, "the leaf is left out for its opening, not for its thinness"
    with_door = find_objects(xyz.astype(np.float32), rgb, floor_z=0.0, faces=[_wall(), side],
                             doors={"W1": [(2.0, 2.9)], "W2": []})
    assert len(with_door) == 1 and with_door[0].wall.id == "W1", "the shelf stands before the wall behind it"


def test_a_socket_on_the_wall_is_not_a_free_standing_object() -> None:
    xyz, rgb = _scene()
    keep = ~((xyz[:, 0] > 1.5) & (xyz[:, 0] < 2.5) & (xyz[:, 1] > 0.1))  # the box taken away
    assert find_objects(xyz[keep], rgb[keep], floor_z=0.0, faces=[_wall()]) == []


def _entry(name: str, size_mm: tuple[float, float, float]) -> LibraryEntry:
    return LibraryEntry(name=name, ifc_class="IfcFurniture", size_mm=size_mm, free_standing=True)


def _cluster(size: tuple[float, float, float], colour: tuple[float, float, float]) -> Cluster:
    return Cluster(np.array([1.0, 0.5, size[2] / 2]), np.array(size), 0.0, np.array(colour), 500, _wall())


def test_recognition_picks_the_entry_of_the_right_size_and_colour() -> None:
    bin_, cabinet = _entry("bin", (320, 450, 320)), _entry("cabinet", (500, 900, 400))
    colours = {"bin": [np.array([60.0, 70.0, 60.0])], "cabinet": [np.array([200.0, 30.0, 30.0])]}
    seen_front_only = _cluster((0.49, 0.05, 0.91), (150, 25, 25))  # darker, and its depth unseen
    fits = recognise(seen_front_only, [bin_, cabinet], colours)
    assert [entry.name for entry, _ in fits] == ["cabinet"]
    assert recognise(_cluster((0.33, 0.31, 0.45), (55, 62, 55)), [bin_, cabinet], colours)[0][0].name == "bin"
    # same size as the cabinet, other colour: the colour decides between two entries of one size
    red_bin = _entry("red_bin", (500, 900, 400))
    fits = recognise(seen_front_only, [red_bin, cabinet], {**colours, "red_bin": [np.array([40.0, 40.0, 200.0])]})
    assert fits[0][0].name == "cabinet"


def test_a_hidden_back_takes_the_entry_depth_toward_the_wall() -> None:
    seen = Cluster(np.array([1.0, 0.5, 0.45]), np.array([0.5, 0.1, 0.9]), 0.0, np.zeros(3), 500, _wall())
    box = completed(seen, _entry("cabinet", (500, 900, 400)))
    assert box.size[1] == pytest.approx(0.4) and box.center[1] == pytest.approx(0.35)
    near = Cluster(np.array([1.0, 0.2, 0.45]), np.array([0.5, 0.1, 0.9]), 0.0, np.zeros(3), 500, _wall())
    assert completed(near, _entry("cabinet", (500, 900, 400))).size[1] == pytest.approx(0.25)  # not through it


def test_detections_of_no_wall_round_trip_through_the_detections_file(tmp_path: Path) -> None:
    xyz, rgb = _scene()
    (tmp_path / "library.json").write_text(json.dumps({"objects": [
        {"name": "crate", "ifc_class": "IfcFurniture", "size_mm": [500, 900, 400], "free_standing": True}]}))
    everything = Points(xyz, rgb, np.zeros(len(xyz), np.uint16), np.arange(len(xyz), dtype=np.uint64))
    run = detect_free_standing(lambda lo, hi: everything, [_wall()], load_library(tmp_path),
                               offset=np.array([100.0, 200.0, 10.0]), params=FreeStandingParams())
    assert [d.type for d in run.detections] == ["crate"]
    found = run.detections[0]
    assert found.wall is None and found.box is not None and found.storey == "S1" and found.room == "R1"
    assert np.linalg.norm(np.array(found.box.center) - np.array([102.0, 200.55, 10.45])) < 0.03
    document = DetectionsFile(walls=[], detections=run.detections)
    again = DetectionsFile.model_validate_json(document.model_dump_json())
    assert again.detections == run.detections


@dataclasses.dataclass(frozen=True)
class _InMemory:
    """The points of a box from points in memory; a dataclass, so a cluster's task pickles it."""

    xyz: np.ndarray
    rgb: np.ndarray

    def __call__(self, lo: np.ndarray, hi: np.ndarray) -> Points:
        rows = np.flatnonzero(in_box(self.xyz, lo, hi))
        return Points(self.xyz[rows], self.rgb[rows], np.zeros(len(rows), np.uint16), rows.astype(np.uint64))


@pytest.mark.filterwarnings("ignore:Sending large graph")  # the points in memory travel with the tasks
def test_storeys_on_two_workers_find_what_one_process_finds(tmp_path: Path) -> None:
    ground, upper = _scene(box_yaw_deg=23.0), _scene(box_yaw_deg=-40.0)
    lift = np.array([0.0, 0.0, 3.0], np.float32)
    read = _InMemory(np.concatenate([ground[0], upper[0] + lift]), np.concatenate([ground[1], upper[1]]))
    faces = []  # each storey's room closed by a far wall at y = 3 m, so its floor is read between the two
    for k, storey in enumerate(("S1", "S2")):
        near = _wall()
        far = Wall(origin=np.array([0.0, 3.0, 0.0]), normal=np.array([0.0, -1.0, 0.0]), width=6.0, height=2.6,
                   inliers=0, rms_m=0.0, id="", storey=storey, room="R1")
        for n, face in enumerate((near, far)):
            face.origin, face.storey, face.id = face.origin + k * lift, storey, f"W{2 * k + n + 1}"
        faces += [near, far]
    (tmp_path / "library.json").write_text(json.dumps({"objects": [
        {"name": "crate", "ifc_class": "IfcFurniture", "size_mm": [500, 900, 400], "free_standing": True}]}))
    library = load_library(tmp_path)
    serial = detect_free_standing(read, faces, library, offset=np.zeros(3))
    told: list[str] = []
    with Connection(DaskCluster(workers=2)) as connection, get_task_stream(client=connection.client) as stream:
        spread = detect_free_standing(read, faces, library, offset=np.zeros(3), cluster=connection,
                                      progress=Progress(lambda stage, _: told.append(stage)))
    assert [(d.type, d.storey) for d in serial.detections] == [("crate", "S1"), ("crate", "S2")]
    assert spread.detections == serial.detections
    assert len(stream.data) == 2, "one task per storey (each of one piece) ran on the workers"
    assert told[0] == "free-standing objects: 0/2" and told[-1] == "free-standing objects: 2/2"


def test_a_long_storey_in_pieces_finds_what_it_finds_read_whole(tmp_path: Path,
                                                                monkeypatch: pytest.MonkeyPatch) -> None:
    """Objects across the pieces' edges are found once each, with the boxes and colours of the storey read
    whole; a long bench across an edge too."""
    from pipeline import freestanding

    length = 24.0
    floor = _grid((length, 3.0), 0.02)
    wall = _grid((length, 2.6), 0.02)
    near = Wall(origin=np.array([length, 0.0, 0.0]), normal=np.array([0.0, 1.0, 0.0]), width=length, height=2.6,
                inliers=0, rms_m=0.0, id="W1", storey="S1", room="R1")
    far = Wall(origin=np.array([0.0, 3.0, 0.0]), normal=np.array([0.0, -1.0, 0.0]), width=length, height=2.6,
               inliers=0, rms_m=0.0, id="W2", storey="S1", room="R1")
    cores = freestanding.storey_pieces([near, far])
    edges = sorted({core[2] for core in cores if math.isfinite(core[2])})
    assert len(cores) == 3 and len(edges) == 2
    objects = [((3.0, 0.45), (0.5, 0.4, 0.9)), ((edges[0] - 0.5, 0.45), (2.4, 0.4, 0.45)),
               ((edges[1] + 0.05, 0.45), (0.5, 0.4, 0.9)), ((20.0, 0.45), (0.5, 0.4, 0.9))]
    parts = [np.column_stack([floor, np.zeros(len(floor))]),
             np.column_stack([wall[:, 0], np.zeros(len(wall)), wall[:, 1]]),
             np.column_stack([wall[:, 0], np.full(len(wall), 3.0), wall[:, 1]])]
    parts += [_box_surface(centre, size, 0.0, seen="front left right top") for centre, size in objects]
    xyz = np.concatenate(parts) + RNG.normal(0, 0.002, (sum(map(len, parts)), 3))
    rgb = np.concatenate([np.full((len(part), 3), 60 + 30 * k) for k, part in enumerate(parts)]).astype(np.uint8)
    read = _InMemory(xyz.astype(np.float32), rgb)
    (tmp_path / "library.json").write_text(json.dumps({"objects": [
        {"name": "crate", "ifc_class": "IfcFurniture", "size_mm": [500, 900, 400], "free_standing": True},
        {"name": "bench", "ifc_class": "IfcFurniture", "size_mm": [2400, 450, 400], "free_standing": True}]}))
    library = load_library(tmp_path)
    pieces = detect_free_standing(read, [near, far], library, offset=np.zeros(3))
    monkeypatch.setattr(freestanding, "PIECE_M", 100.0)
    assert len(freestanding.storey_pieces([near, far])) == 1
    whole = detect_free_standing(read, [near, far], library, offset=np.zeros(3))
    assert sorted(round(d.box.center[0], 1) for d in whole.detections if d.box) == sorted(
        round(c[0], 1) for c, _ in objects)
    assert [d.type for d in whole.detections].count("bench") == 1
    assert sorted(d.model_dump_json() for d in pieces.detections) == sorted(
        d.model_dump_json() for d in whole.detections)


def test_a_free_standing_entry_without_a_size_names_the_file(tmp_path: Path) -> None:
    (tmp_path / "library.json").write_text(json.dumps({"objects": [{"name": "bin", "free_standing": True}]}))
    with pytest.raises(LibraryError) as raised:
        load_library(tmp_path)
    assert str(raised.value) == f"{tmp_path / 'library.json'}: object 'bin': size_mm: Field required"


def test_a_detection_with_neither_wall_nor_box_is_refused() -> None:
    document = {"walls": [], "detections": [{"id": "d-1", "type": "bin", "wall": None, "center": [0, 0, 0], "u": 0,
                                              "v": 0, "width": 0.3, "height": 0.4, "score": 0.9, "alpha": 0,
                                              "source": "depth"}]}
    with pytest.raises(ValueError, match="needs its box"):
        DetectionsFile.model_validate(document)
