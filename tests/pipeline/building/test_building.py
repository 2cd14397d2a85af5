"""A planted two-storey building: storeys, rooms and every wall face recovered, nothing from furniture or stairs."""

from __future__ import annotations

import time

import numpy as np
import pytest

from pipeline.building import Building, segment_building
from tests.pipeline.synthetic import PlantedBuilding, ray_cast_building, two_storey_building


def _segmented(yaw_deg: float, cast: bool = False, **kwargs) -> tuple[PlantedBuilding, Building]:
    make = ray_cast_building if cast else two_storey_building
    planted = make(yaw_deg=yaw_deg, shift=(2.0, -3.0, 0.4), **kwargs)
    started = time.perf_counter()
    building = segment_building(planted.xyz, planted.station, planted.origins)
    print(f"yaw {yaw_deg}°: {len(planted.xyz):,} points segmented in {time.perf_counter() - started:.1f} s")
    return planted, building


@pytest.fixture(scope="module", params=[(0.0, False), (23.0, False), (31.0, True)],
                ids=["axis-aligned", "yaw 23°", "ray-cast, yaw 31°"])
def segmented(request) -> tuple[PlantedBuilding, Building]:
    return _segmented(*request.param)


def _room_of(building: Building, station: int) -> str | None:
    return next((room.id for room in building.rooms if station in room.stations), None)


def _closest(building: Building, face: dict):
    return max(building.walls, key=lambda found: found.normal @ face["normal"]
               - abs((found.origin - face["origin"]) @ face["normal"])
               - abs((found.origin - face["origin"]) @ face["u"]) / 10 - abs(found.origin[2] - face["origin"][2]))


def test_storeys_within_2_cm(segmented) -> None:
    planted, building = segmented
    assert [s.id for s in building.storeys] == [s["id"] for s in planted.storeys]
    for found, true in zip(building.storeys, planted.storeys, strict=True):
        assert found.floor_z == pytest.approx(true["floor_z"], abs=0.02)
        assert found.ceiling_z == pytest.approx(true["ceiling_z"], abs=0.02)
    assert not building.warnings


def test_rooms_as_planted_with_each_station_in_its_own(segmented) -> None:
    planted, building = segmented
    assert len(building.rooms) == len(planted.rooms)
    for room in planted.rooms:
        found = {_room_of(building, k) for k in room["stations"]}
        (found_id,) = found
        assert found_id is not None, room["id"]
        assert found_id.startswith(room["storey"] + "-")
        assert next(r for r in building.rooms if r.id == found_id).stations == room["stations"]


def _assert_faces_as_planted(planted: PlantedBuilding, building: Building) -> None:
    """Every planted face found within 0.5°, 5 mm and 3 cm, in its storey and room; none spurious."""
    matched = set()
    for face in planted.faces:
        found = _closest(building, face)
        angle = np.degrees(np.arccos(np.clip(found.normal @ face["normal"], -1, 1)))
        assert angle < 0.5, face["id"]
        assert abs((found.origin - face["origin"]) @ face["normal"]) < 0.005, face["id"]
        assert abs((found.origin - face["origin"]) @ face["u"]) < 0.03, face["id"]
        assert found.width == pytest.approx(face["width"], abs=0.03), face["id"]
        assert found.height == pytest.approx(face["height"], abs=0.03), face["id"]
        assert found.origin[2] == pytest.approx(face["origin"][2], abs=0.02), face["id"]
        planted_room = next(r for r in planted.rooms if r["id"] == face["room"])
        assert found.room == _room_of(building, planted_room["stations"][0]), face["id"]
        assert found.storey == face["storey"], face["id"]
        matched.add(found.id)
    assert len(matched) == len(planted.faces), "one found face per planted face"
    assert len(building.walls) == len(planted.faces), "no spurious face"
    assert len({w.id for w in building.walls}) == len(building.walls)


def test_every_face_within_half_a_degree_5_mm_and_3_cm_in_its_storey_and_room(segmented) -> None:
    _assert_faces_as_planted(*segmented)


def test_no_face_on_the_cabinet_or_the_stair(segmented) -> None:
    planted, building = segmented
    for face in building.walls:
        middle = planted.to_plan(face.origin + face.u * face.width / 2)
        things = [planted.cabinet, planted.stair, *planted.cupboards]
        for low, high in things:
            inside = (middle[:2] > low[:2] - 0.05) & (middle[:2] < high[:2] + 0.05)
            assert not inside.all(), f"{face.id} stands on furniture or a stair"


def test_partitions_are_two_faces_of_one_wall_with_its_thickness(segmented) -> None:
    planted, building = segmented
    by_id = {w.id: w for w in building.walls}
    for face in planted.faces:
        found = _closest(building, face)
        if face["thickness"] is None:
            assert found.thickness is None and found.partner is None, face["id"]
            continue
        assert found.thickness == pytest.approx(face["thickness"], abs=0.005), face["id"]
        partner = by_id[found.partner]
        assert partner.room != found.room and partner.normal @ found.normal < -0.999
        assert partner.thickness == pytest.approx(face["thickness"], abs=0.005)


def test_a_storey_without_floor_is_a_warning_and_its_rooms_are_still_found() -> None:
    planted, building = _segmented(0.0, without_floor=("S2",))
    assert [s.id for s in building.storeys] == ["S1", "S2"]
    assert any(w.startswith("S2: no floor seen") for w in building.warnings), building.warnings
    assert not any(w.startswith("S1") for w in building.warnings)
    assert building.storeys[0].floor_seen and not building.storeys[1].floor_seen
    assert building.storeys[1].floor_z == pytest.approx(planted.storeys[1]["floor_z"], abs=0.02), "where walls end"
    assert len(building.rooms) == len(planted.rooms)
    _assert_faces_as_planted(planted, building)


def test_too_few_points_is_a_warning() -> None:
    building = segment_building(np.zeros((10, 3), np.float32), np.zeros(10, np.uint16), np.zeros((1, 3)))
    assert building.walls == [] and "too few points" in building.warnings[0]


def test_without_scanner_positions_the_stations_still_find_their_rooms() -> None:
    """Origins unknown (NaN): each station stands at the centre of what it saw, on the lowest surface it saw."""
    planted = two_storey_building(yaw_deg=10.0)
    building = segment_building(planted.xyz, planted.station, np.full_like(planted.origins, np.nan))
    assert [s.floor_z for s in building.storeys] == pytest.approx([s["floor_z"] for s in planted.storeys], abs=0.02)
    assert [r.stations for r in building.rooms] == [r["stations"] for r in planted.rooms]
    _assert_faces_as_planted(planted, building)


def test_a_station_on_a_stair_landing_makes_no_storey() -> None:
    """A landing halfway up (1.5 m) would chain the two storeys' floors; its 2 m² of floor make it part of S1."""
    from tests.pipeline.synthetic import plane_points

    planted = two_storey_building()
    rng = np.random.default_rng(7)
    landing = plane_points(rng, (8.3, 4.2, 1.5), (1, 0, 0), (0, 1, 0), (1.4, 1.4), 0.02, 0.002)
    xyz = np.concatenate([planted.xyz, landing.astype(np.float32)])
    station = np.concatenate([planted.station, np.full(len(landing), len(planted.origins), np.uint16)])
    origins = np.vstack([planted.origins, [9.0, 4.9, 2.6]])
    building = segment_building(xyz, station, origins)
    assert [s.id for s in building.storeys] == ["S1", "S2"]
    assert building.storeys[0].floor_z == pytest.approx(0.0, abs=0.02)
    assert len(origins) - 1 in building.storeys[0].stations
    assert _room_of(building, len(origins) - 1) == _room_of(building, 3), "in the stair's room"
    _assert_faces_as_planted(planted, building)


def _terrace_of_two(gap_m: float, rise_m: float) -> PlantedBuilding:
    """Two planted houses side by side, `gap_m` apart (a party wall's thickness), the second `rise_m` higher:
    its truth named as each building's storeys are ("B2-S1"), its stations after the first house's."""
    from dataclasses import replace

    houses = [two_storey_building(seed=0), two_storey_building(seed=1, shift=(10.0 + gap_m, 0.0, rise_m))]
    stations = np.cumsum([0] + [len(house.origins) for house in houses])

    def named(house: int, records: list[dict]) -> list[dict]:
        prefix = f"B{house + 1}-"
        renamed = [{**r, "id": prefix + r["id"], **{k: prefix + r[k] for k in ("storey", "room") if k in r}}
                   for r in records]
        return [{**r, "stations": [k + int(stations[house]) for k in r["stations"]]} if "stations" in r else r
                for r in renamed]

    return replace(houses[0], xyz=np.concatenate([h.xyz for h in houses]),
                   station=np.concatenate([h.station + np.uint16(stations[k]) for k, h in enumerate(houses)]),
                   origins=np.vstack([h.origins for h in houses]),
                   storeys=[s for k, h in enumerate(houses) for s in named(k, h.storeys)],
                   rooms=[r for k, h in enumerate(houses) for r in named(k, h.rooms)],
                   faces=[f for k, h in enumerate(houses) for f in named(k, h.faces)])


@pytest.mark.parametrize(("gap_m", "rise_m"), [(0.3, 0.3), (3.0, 0.0)],
                         ids=["attached, 30 cm higher", "detached, the same levels"])
def test_each_building_of_a_survey_has_its_own_storeys_at_its_own_heights(gap_m: float, rise_m: float) -> None:
    """A terrace: one set of storeys for both houses would chain their floors (0 and 0.3 m, 3.0 and 3.3 m) and
    give every room the same heights; each house is a building of its own, its storeys at its own levels, and
    every face is found as in a house alone."""
    planted = _terrace_of_two(gap_m, rise_m)
    building = segment_building(planted.xyz, planted.station, planted.origins)
    assert [s.id for s in building.storeys] == ["B1-S1", "B1-S2", "B2-S1", "B2-S2"]
    assert [s.floor_z for s in building.storeys] == pytest.approx([0.0, 3.0, rise_m, 3.0 + rise_m], abs=0.02)
    assert [s.ceiling_z for s in building.storeys] == pytest.approx([2.7, 5.6, 2.7 + rise_m, 5.6 + rise_m],
                                                                    abs=0.02)
    assert {w.building for w in building.walls} == {"B1", "B2"}
    assert all(w.storey.startswith(f"{w.building}-") for w in building.walls)
    assert not building.warnings
    _assert_faces_as_planted(planted, building)
