"""The two-storey example building: deterministic, and its truth (faces, walls, components) where the scans see it."""

from __future__ import annotations

import hashlib
from collections import Counter
from pathlib import Path

import cv2
import numpy as np
import pytest

from app.cli import main
from examples.building import generate_building
from examples.building.components import LIBRARY_MODELS
from examples.building.house import House, make_house
from examples.building.house_scene import build_house_surfaces
from examples.building.house_truth import WALLS_TRUTH_FILE, building_truth, house_truth_objects
from examples.building.scanner import station_scans
from pipeline.evaluate import TruthFile
from pipeline.geometry import WallFrame
from pipeline.models import UNKNOWN, BuildingTruth, TruthFace, read_json_model
from pipeline.project import Project, open_project

SEEDS = [0, 1, 7, 13]
TEST_STEP_DEG = 2.0
"""~430 k points over the ~33 stations, in a few seconds."""


@pytest.fixture(scope="module")
def building(tmp_path_factory: pytest.TempPathFactory) -> Project:
    return generate_building(tmp_path_factory.mktemp("house") / "house", seed=5, angular_step_deg=TEST_STEP_DEG)


def _points(project: Project) -> np.ndarray:
    return np.concatenate([np.asarray(s.xyz, np.float64) for s in project.load_scans()]) + project.offset


def _fingerprint(house: House, seed: int, step: float) -> str:
    digest = hashlib.sha256(repr(house_truth_objects(house, np.zeros(3))).encode())
    digest.update(building_truth(house, np.zeros(3)).model_dump_json().encode())
    for scan in station_scans(house, build_house_surfaces(house), seed, step):
        digest.update(scan.points.tobytes())
        digest.update(scan.colours.tobytes())
    return digest.hexdigest()


def test_same_seed_same_building_other_seed_other_plan() -> None:
    assert _fingerprint(make_house(3), 3, 6.0) == _fingerprint(make_house(3), 3, 6.0)
    first, other = make_house(3).plan, make_house(4).plan
    assert (first.length, first.depth) != (other.length, other.depth)
    assert [(r.x0, r.x1) for r in first.rooms] != [(r.x0, r.x1) for r in other.rooms]


@pytest.mark.parametrize("seed", SEEDS)
def test_storeys_rooms_and_stations(seed: int) -> None:
    house = make_house(seed)
    plan = house.plan
    lower, upper = plan.storeys
    assert 0.2 <= upper.floor_z - lower.ceiling_z <= 0.3  # a slab between the storeys
    assert all(2.5 <= s.height <= 2.9 for s in plan.storeys)
    assert len(plan.rooms) >= 10 and len(house.stations) >= 20
    assert len({tuple(np.round(r.paint)) for r in plan.rooms}) >= 6  # rooms painted differently
    kinds = Counter(r.kind for r in plan.rooms)
    assert kinds["stair"] == 2 and kinds["corridor"] == 2 and kinds["bathroom"] == 2 and kinds["kitchen"] == 1
    assert {plan.room(plan.face(t[0]).room).kind for t in house.tiles} == {"bathroom", "kitchen"}
    for storey in plan.storeys:  # every storey: rooms with 1-3 stations, every kind of component
        rooms = [r for r in plan.rooms if r.storey == storey.id]
        assert all(1 <= house.station_rooms.count(r.id) <= 4 for r in rooms)
        on_storey = {i.model.name for i in house.items if house.wall(i.wall).storey == storey.id}
        assert {m.name for m in LIBRARY_MODELS} - {"socket_1gang", "socket_2gang", "socket_3gang",
                                                   "switch_3gang"} <= on_storey
        assert any(n.startswith("socket_") for n in on_storey) and "radiator" in on_storey
    stair = plan.stair
    heights = [high[2] for _, high in stair.steps]
    assert np.allclose(np.diff(heights), stair.riser) and stair.risers * stair.riser == pytest.approx(upper.floor_z)
    assert 0.15 <= stair.riser <= 0.19
    doors = [d for d in plan.doors if len(d.rooms) == 2]
    assert any(d.open for d in doors) and any(not d.open for d in doors)
    windows = [(f, o) for f in plan.faces for o in plan.openings[f.id] if o.kind == "window"]
    assert len(windows) >= 8 and all(plan.wall(f.wall).outer for f, _ in windows)


@pytest.mark.parametrize("seed", SEEDS)
def test_faces_span_their_room_and_point_into_it(seed: int) -> None:
    house = make_house(seed)
    truth = building_truth(house, np.zeros(3))
    rooms = {r.id: r for r in truth.rooms}
    storeys = {s.id: s for s in truth.storeys}
    for face in truth.faces:
        room, storey = rooms[face.room], storeys[face.storey]
        assert room.storey == face.storey
        frame = WallFrame.from_wall(face)
        xs, ys = zip(*room.polygon)
        middle = frame.to_world(face.width / 2, face.height / 2, 0.2)
        assert min(xs) < middle[0] < max(xs) and min(ys) < middle[1] < max(ys)  # the normal points into the room
        for u in (0.0, face.width):  # from corner to corner of the room, floor to ceiling
            corner = frame.to_world(u, 0.0)
            assert min(abs(corner[0] - x) + abs(corner[1] - y) for x, y in room.polygon) < 1e-9
        assert face.origin[2] == storey.floor_z and face.height == pytest.approx(storey.ceiling_z - storey.floor_z)
        for o in face.openings:
            assert 0 <= o.u0 < o.u1 <= face.width and 0 <= o.v0 < o.v1 <= face.height


@pytest.mark.parametrize("seed", SEEDS)
def test_partitions_are_two_faces_a_thickness_apart(seed: int) -> None:
    truth = building_truth(make_house(seed), np.zeros(3))
    faces = {f.id: f for f in truth.faces}
    for wall in truth.walls:
        members = [faces[f] for f in wall.faces]
        assert {f.storey for f in members} == {wall.storey}
        sides = Counter(tuple(np.round(f.normal, 9)) for f in members)
        if wall.outer:
            assert len(sides) == 1 and 0.25 <= wall.thickness <= 0.35
            continue
        assert len(sides) == 2 and 0.10 <= wall.thickness <= 0.15
        first = members[0]
        for other in members[1:]:
            if np.dot(other.normal, first.normal) < 0:
                assert np.dot(other.normal, first.normal) == pytest.approx(-1.0)
                gap = np.dot(np.subtract(other.origin, first.origin), first.normal)
                assert gap == pytest.approx(-wall.thickness, abs=1e-9)  # behind the first face, by the thickness


@pytest.mark.parametrize("seed", SEEDS)
def test_truth_objects_lie_on_their_face(seed: int) -> None:
    house = make_house(seed)
    faces = {f.id: f for f in building_truth(house, np.zeros(3)).faces}
    objects = [o for o in house_truth_objects(house, np.zeros(3))["objects"] if o.get("box") is None]
    assert len(objects) >= 60
    for obj in objects:
        face: TruthFace = faces[obj["wall"]]
        s, t, depth = WallFrame.from_wall(face).to_wall(np.array(obj["center"]))
        half_w, half_h = obj["size"][0] / 2, obj["size"][1] / 2
        assert abs(depth) < 1e-3
        assert half_w <= s <= face.width - half_w and half_h <= t <= face.height - half_h
        assert (obj["storey"], obj["room"]) == (face.storey, face.room)
        assert obj["normal"] == list(face.normal)


@pytest.mark.parametrize("seed", SEEDS)
def test_furniture_stands_against_walls_below_the_ceiling(seed: int) -> None:
    house = make_house(seed)
    plan = house.plan
    assert len(house.furniture) >= 10
    assert any(0.05 <= f.gap <= 0.3 for f in house.furniture) and any(f.gap == 0 for f in house.furniture)
    for piece in house.furniture:
        room = plan.room(piece.room)
        storey = plan.storey(room.storey)
        low, high = piece.box
        assert 0.4 <= high[2] - low[2] <= 2.0 and low[2] == pytest.approx(storey.floor_z)
        assert high[2] < storey.ceiling_z - 0.2
        assert room.x0 <= low[0] and high[0] <= room.x1 and room.y0 <= low[1] and high[1] <= room.y1


def test_generated_project(building: Project) -> None:
    folder = building.folder
    reopened = open_project(folder)
    assert len(reopened.record.scans) >= 20
    truth = read_json_model(folder / WALLS_TRUTH_FILE, BuildingTruth, "building truth")
    objects = read_json_model(folder / "truth.json", TruthFile, "truth file").on_walls()
    assert len(objects) >= 60 and {o.type for o in objects} <= {m.name for m in LIBRARY_MODELS} | {UNKNOWN}
    assert any(o.type == UNKNOWN for o in objects)  # radiators under the windows at least
    assert cv2.imread(str(folder / "plan.png")) is not None
    points = _points(building)
    for storey in truth.storeys:  # both storeys are scanned, on their walls
        inside = (points[:, 2] > storey.floor_z + 0.3) & (points[:, 2] < storey.ceiling_z - 0.3)
        assert inside.sum() > 20_000
    seen = 0
    for face in truth.faces:  # each face's points lie on its plane: the truth is where the scans see walls
        frame = WallFrame.from_wall(face)
        s, t, depth = frame.to_wall(points)
        on = (np.abs(depth) < 0.02) & (s > 0.2) & (s < face.width - 0.2) & (t > 0.2) & (t < face.height - 0.2)
        if on.sum() >= 100:
            seen += 1
            assert np.median(np.abs(depth[on])) < 0.004, face.id
    assert seen >= 0.8 * len(truth.faces)


def test_extinguishers_stand_where_the_truth_puts_them(building: Project) -> None:
    """Even at the coarse step the scans hit each extinguisher (17 × 56 cm, 19 cm deep) at its truth centre."""
    points = _points(building)
    objects = read_json_model(building.folder / "truth.json", TruthFile, "truth file").objects
    proud = []
    for obj in (o for o in objects if o.type == "extinguisher"):
        assert obj.normal is not None
        s, t, depth = WallFrame.vertical(np.array(obj.center), np.array(obj.normal)).to_wall(points)
        body = (np.abs(s) < 0.05) & (t > -0.15) & (t < 0.2) & (depth > -0.05) & (depth < 0.3)
        if body.sum() >= 3:
            proud.append(float(np.median(depth[body])))
    assert len(proud) >= 4 and all(0.12 < d < 0.2 for d in proud), proud


def test_the_stairwell_is_open_between_the_storeys(building: Project) -> None:
    """No ceiling below the void and no floor above it, where the rest of the stairwell has both; the wall
    between the storeys shows through it."""
    truth = read_json_model(building.folder / WALLS_TRUTH_FILE, BuildingTruth, "building truth")
    points = _points(building)
    lower, upper = truth.storeys
    stair = truth.stairs[0]
    (x0, y0), _, (x1, y1), _ = stair.void
    x, y, z = points.T
    stairwell = next(r for r in truth.rooms if r.id == stair.rooms[0])
    (sx0, sy0), _, (sx1, sy1), _ = stairwell.polygon
    in_stairwell = (x > sx0 + 0.1) & (x < sx1 - 0.1) & (y > sy0 + 0.1) & (y < sy1 - 0.1)
    risers_x = x1 - stair.going * np.arange(stair.risers)  # the flight's risers cross every height below it
    off_risers = np.min(np.abs(x[:, None] - risers_x[None, :]), axis=1) > 0.03
    over_void = (x > x0 + 0.1) & (x < x1 - 0.1) & (y > y0 + 0.1) & (y < y1 - 0.1) & off_risers
    beside = in_stairwell & ~((x > x0 - 0.1) & (x < x1 + 0.1) & (y > y0 - 0.1))
    for level_z in (lower.ceiling_z, upper.floor_z):
        level = np.abs(z - level_z) < 0.01
        assert (level & beside).sum() > 200 and (level & over_void).sum() == 0
    behind_flight = (x > x0 + 0.1) & (x < x1 - 0.1) & (np.abs(y - y1) < 0.01)  # the outer wall the flight is on
    assert ((z > lower.ceiling_z + 0.02) & (z < upper.floor_z - 0.02) & behind_flight).sum() > 20


def test_cli_builds_the_building(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "house"
    assert main(["example", "--building", str(out), "--angular-step-deg", "4", "--seed", "2"]) == 0
    assert open_project(out).record.name == "house"
    assert (out / WALLS_TRUTH_FILE).is_file() and (out / "plan.png").is_file()
    capsys.readouterr()
    assert main(["example", "--building", str(tmp_path / "other"), "--stations", "3"]) == 2
    assert capsys.readouterr().err == ("asis: --stations: the building places its own stations (1-3 per room); "
                                       "leave it out\n")


@pytest.mark.parametrize("seed", SEEDS)
def test_every_finish_on_every_building_and_several_per_room(seed: int) -> None:
    from pipeline.finishes.classes import FINISHES

    house = make_house(seed)
    assert {r.finish for r in house.finishes} == set(FINISHES)
    per_room: dict[str, set[str]] = {}
    for region in house.finishes:
        per_room.setdefault(house.plan.face(region.face).room, set()).add(region.finish)
    assert sum(len(kinds) >= 2 for kinds in per_room.values()) >= 0.6 * len(house.plan.rooms)
    truth = building_truth(house, np.zeros(3))
    for face in truth.faces:
        first = face.finishes[0]
        assert (first.u0, first.v0, first.u1, first.v1) == (0.0, 0.0, face.width, face.height)
        tiles = [(r.u0, r.v0, r.u1, r.v1) for r in face.finishes if r.finish == "tiles"]
        assert tiles == face.tiles
        assert len(face.covered) == sum(1 for item in house.items if item.wall == face.id)


def test_finishes_leave_the_rest_of_the_building_as_it_was(monkeypatch: pytest.MonkeyPatch) -> None:
    import examples.building.house as house_module

    finished = make_house(7)
    monkeypatch.setattr(house_module, "plan_finishes", lambda *_: [])
    bare = make_house(7)
    assert not bare.finishes and finished.finishes
    assert [(i.model.name, i.wall, i.u, i.v) for i in bare.items] == [
        (i.model.name, i.wall, i.u, i.v) for i in finished.items]
    np.testing.assert_array_equal(bare.stations, finished.stations)


@pytest.mark.parametrize("seed", SEEDS)
def test_every_floor_finish_on_every_building_each_room_floored(seed: int) -> None:
    from pipeline.finishes.classes import FLOOR_FINISHES

    house = make_house(seed)
    assert {r.finish for r in house.floors} == set(FLOOR_FINISHES)
    truth = building_truth(house, np.array([10.0, 20.0, 0.0]))
    for room, plan_room in zip(truth.rooms, house.plan.rooms):
        first = room.floor[0]
        assert (first.x0, first.y0, first.x1, first.y1) == (plan_room.x0 + 10, plan_room.y0 + 20, plan_room.x1 + 10,
                                                             plan_room.y1 + 20)
        assert all(plan_room.x0 + 10 <= r.x0 < r.x1 <= plan_room.x1 + 10 for r in room.floor)
    bathrooms = [r for r in truth.rooms if r.kind == "bathroom"]
    assert bathrooms and all(r.floor[0].finish == "floor_tiles" for r in bathrooms)
    assert any(len(r.floor) >= 2 for r in truth.rooms), "some room has a second floor region"


def test_floor_finishes_leave_the_rest_of_the_building_as_it_was(monkeypatch: pytest.MonkeyPatch) -> None:
    import examples.building.house as house_module

    floored = make_house(7)
    monkeypatch.setattr(house_module, "plan_floors", lambda *_: [])
    bare = make_house(7)
    assert not bare.floors and floored.floors
    assert [(i.model.name, i.wall, i.u, i.v) for i in bare.items] == [
        (i.model.name, i.wall, i.u, i.v) for i in floored.items]
    assert bare.finishes == floored.finishes and bare.standing == floored.standing
    np.testing.assert_array_equal(bare.stations, floored.stations)
