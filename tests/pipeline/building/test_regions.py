"""Regions of a survey: stations whose floors meet in plan are one building, whatever their levels."""

from __future__ import annotations

import numpy as np

from pipeline.building.regions import region_points, station_regions
from pipeline.building.storeys import StationLevels


def _floor(x0: float, x1: float, z: float, step: float = 0.05) -> np.ndarray:
    xs, ys = np.meshgrid(np.arange(x0, x1, step), np.arange(0.0, 4.0, step))
    return np.column_stack([xs.ravel(), ys.ravel(), np.full(xs.size, z)]).astype(np.float32)


def _survey(parts: list[tuple[np.ndarray, int]]) -> tuple[np.ndarray, np.ndarray]:
    return (np.concatenate([p for p, _ in parts]),
            np.concatenate([np.full(len(p), k, np.uint16) for p, k in parts]))


def _level(x: float, floor_z: float | None) -> StationLevels:
    return StationLevels(np.array([x, 2.0, 1.5 if floor_z is None else floor_z + 1.5]), floor_z, None)


def test_floors_that_meet_or_lie_over_each_other_are_one_building_and_a_gap_parts_two() -> None:
    """Stations 0 and 1 see one floor each side of a closed door (a 4 cm gap); 2 stands on the storey above
    them; 3 is in a house 30 cm away (a party wall); 4 saw no floor but stands over house 3's; 5 saw nothing
    of any floor and stands nearest station 3."""
    points, station = _survey([(_floor(0.0, 3.0, 0.0), 0), (_floor(3.04, 6.0, 0.0), 1), (_floor(0.0, 6.0, 3.0), 2),
                               (_floor(6.3, 10.0, 0.3), 3), (_floor(7.0, 9.0, 1.0), 4),
                               (np.array([[20.0, 2.0, 5.0]], np.float32), 5)])
    levels = [_level(1.5, 0.0), _level(4.5, 0.0), _level(3.0, 3.0), _level(8.0, 0.3), _level(8.0, None),
              _level(11.0, None)]
    regions = station_regions(points, station, levels)
    assert [r.tolist() for r in regions] == [[0, 1, 2], [3, 4, 5]]
    first, second = region_points(points, station, regions, levels)
    assert first[:, 0].max() < 6.15 < second[:, 0].min(), "attached houses part along their party wall"
    assert 20.0 not in second[:, 0], "a point 10 m from every floor is in no building"


def test_with_no_floor_seen_the_stations_are_one_region() -> None:
    points, station = _survey([(_floor(0.0, 3.0, 1.0), 0), (_floor(10.0, 13.0, 1.0), 1)])
    assert [r.tolist() for r in station_regions(points, station, [_level(1.5, None), _level(11.5, None)])] == [[0, 1]]
