"""Regions of a survey: stations whose floors meet in plan are one building, whatever their levels."""

from __future__ import annotations

import numpy as np

from pipeline.building.regions import region_points, station_regions
from pipeline.building.storeys import StationLevels

AREA_M2 = 6.0


def _floor(x0: float, x1: float, z: float, y1: float = 4.0, step: float = 0.05) -> np.ndarray:
    xs, ys = np.meshgrid(np.arange(x0, x1, step), np.arange(0.0, y1, step))
    return np.column_stack([xs.ravel(), ys.ravel(), np.full(xs.size, z)]).astype(np.float32)


def _survey(parts: list[tuple[np.ndarray, int]]) -> tuple[np.ndarray, np.ndarray]:
    return (np.concatenate([p for p, _ in parts]),
            np.concatenate([np.full(len(p), k, np.uint16) for p, k in parts]))


def _level(x: float, floor_z: float | None, *, indoors: bool = True) -> StationLevels:
    z = 0.0 if floor_z is None else floor_z
    return StationLevels(np.array([x, 2.0, z + 1.5]), floor_z, z + 2.7 if indoors else None)


def test_floors_that_meet_or_lie_over_each_other_are_one_building_and_a_gap_parts_two() -> None:
    """Stations 0 and 1 see one floor each side of a closed door (a 4 cm gap); 2 stands on the storey above
    them; 3 is in a house 30 cm away (a party wall); 4 saw no floor but stands over house 3's; 5 saw nothing
    of any floor and stands nearest station 3."""
    points, station = _survey([(_floor(0.0, 3.0, 0.0), 0), (_floor(3.04, 6.0, 0.0), 1), (_floor(0.0, 6.0, 3.0), 2),
                               (_floor(6.3, 10.0, 0.3), 3), (_floor(7.0, 9.0, 1.0), 4),
                               (np.array([[20.0, 2.0, 5.0]], np.float32), 5)])
    levels = [_level(1.5, 0.0), _level(4.5, 0.0), _level(3.0, 3.0), _level(8.0, 0.3), _level(8.0, None),
              _level(11.0, None)]
    regions = station_regions(points, station, levels, min_area_m2=AREA_M2)
    assert [r.tolist() for r in regions] == [[0, 1, 2], [3, 4, 5]]
    first, second = region_points(points, station, regions, levels)
    assert first[:, 0].max() < 6.15 < second[:, 0].min(), "attached houses part along their party wall"
    assert len(first) + len(second) == len(points), "a point far from every floor goes with its station"


def test_a_station_outdoors_or_on_a_landing_joins_no_two_buildings() -> None:
    """Station 2 stands on the pavement in front of both houses (no ceiling over it) and sees into both halls:
    its floor meets both. Station 3 stands on a 1 m² landing over a stairwell, nearest house 1, whose floor
    meets no other."""
    pavement = _floor(0.0, 10.0, 0.0, y1=1.0) + np.float32([0.0, -1.0, 0.0])
    landing = _floor(4.1, 5.1, 1.6, y1=1.0) + np.float32([0.0, 1.5, 0.0])
    points, station = _survey([(_floor(0.0, 4.0, 0.0), 0), (_floor(6.0, 10.0, 0.0), 1), (pavement, 2),
                               (landing, 3)])
    levels = [_level(2.0, 0.0), _level(8.0, 0.0), _level(5.0, 0.0, indoors=False), _level(4.6, 1.6)]
    regions = [r.tolist() for r in station_regions(points, station, levels, min_area_m2=AREA_M2)]
    assert regions in ([[0, 2, 3], [1]], [[0, 3], [1, 2]]), regions


def test_with_no_station_indoors_the_stations_are_one_region() -> None:
    points, station = _survey([(_floor(0.0, 3.0, 1.0), 0), (_floor(10.0, 13.0, 1.0), 1)])
    levels = [_level(1.5, None), _level(11.5, 1.0, indoors=False)]
    assert [r.tolist() for r in station_regions(points, station, levels, min_area_m2=AREA_M2)] == [[0, 1]]
