"""The buildings of a survey: storeys are found per region, each at its own heights (issue 11).

A survey may hold several buildings (a terrace of houses, a campus), each with its floors at its own levels. One
set of storeys for all of them chains first floors at 2.80 and 3.14 m into one storey whose heights fit neither:
on a terrace of 11 houses, the houses whose ceilings were the lowest lost whole rooms.

Two stations stand in one region when their floors meet in plan. A station sees its own floor and, through the
doors, the next rooms'; the floor of the storey above lies over the one below, so a building's stations are one
region. A closed door leaves a gap of a few centimetres between two rooms' floors, so one footprint is grown by
a cell before they are compared; from inside one building nothing of another's floor is seen, and a party wall
is thicker than that cell.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix, csc_matrix, csr_matrix
from scipy.sparse.csgraph import connected_components

from pipeline.building.storeys import StationLevels
from pipeline.geometry import rows_where

REGION_CELL_M = 0.1
"""Plan cells in which floors are compared."""
FLOOR_BAND_M = 0.03
"""A station's floor: its points this close to its floor height."""
MIN_SHARED_CELLS = 4
"""Cells two stations' floors must share (one grown by a cell) to be one region: a few floor points seen through
a window do not join two buildings."""
REACH_M = 0.6
"""A region's plan reaches this far beyond its floors: its walls, outer ones included (25–50 cm thick)."""


def station_regions(points: np.ndarray, station: np.ndarray, levels: list[StationLevels], *,
                    min_area_m2: float) -> list[np.ndarray]:
    """The stations of each region (sorted indices into `levels`), ordered by their first station.

    Only stations indoors (under a ceiling and over a floor they saw) join regions: a station out on the street
    takes the pavement for its floor, which meets every front door's hall. The others, and the stations of a
    region with less floor than `min_area_m2` (a landing, a cupboard seen through no door), join the region whose
    floors lie most under their points in plan, else that of the nearest indoor station; with no station indoors,
    all are one region.
    """
    keys = _keys(_cells(points[:, :2]))
    order = np.argsort(station, kind="stable")
    bounds = np.searchsorted(station[order], np.arange(len(levels) + 1))
    own = [order[bounds[k]:bounds[k + 1]] for k in range(len(levels))]
    floors = [np.unique(keys[rows[np.abs(points[rows, 2] - np.float32(level.floor_z)) < FLOOR_BAND_M]])
              if _indoors(level) else np.zeros(0, np.int64) for rows, level in zip(own, levels)]
    columns = np.unique(np.concatenate([*floors, np.zeros(0, np.int64)]))
    if len(columns) == 0:
        return [np.arange(len(levels))]
    footprint = _incidence(floors, columns).tocsc()
    links = []
    for k, floor in enumerate(floors):  # one station's grown footprint at a time: the memory of one floor
        shared = _shared(footprint, columns, np.unique((floor[:, None] + _NEIGHBOURS[None]).ravel()))
        linked = np.flatnonzero(shared >= MIN_SHARED_CELLS)
        links.append(np.stack([np.full(len(linked), k), linked]))
    pairs = np.concatenate(links, axis=1)
    graph = coo_matrix((np.ones(pairs.shape[1]), (pairs[0], pairs[1])), shape=(len(levels), len(levels)))
    _, label = connected_components(graph, directed=False)
    area = {value: len(np.unique(np.concatenate([floors[k] for k in np.flatnonzero(label == value)])))
            * REGION_CELL_M**2 for value in np.unique(label)}
    anchored = np.array([len(floor) > 0 and area[label[k]] >= min_area_m2 for k, floor in enumerate(floors)])
    if not anchored.any():
        return [np.arange(len(levels))]
    footprint = _incidence([floor if anchored[k] else floor[:0] for k, floor in enumerate(floors)], columns).tocsc()
    positions = np.array([level.position[:2] for level in levels], float)
    for loose in np.flatnonzero(~anchored):  # the region of what it stands over, else of the nearest
        under = _shared(footprint, columns, np.unique(keys[own[loose]]))
        if under.max() > 0:
            label[loose] = label[int(np.argmax(under))]
            continue
        distance = np.linalg.norm(positions[anchored] - positions[loose], axis=1)
        if np.isfinite(distance).any():
            label[loose] = label[np.flatnonzero(anchored)[int(np.nanargmin(distance))]]
    regions = [np.flatnonzero(label == value) for value in np.unique(label)]
    return sorted(regions, key=lambda members: int(members[0]))


def _indoors(level: StationLevels) -> bool:
    return level.floor_z is not None and level.ceiling_z is not None


def _shared(footprint: csc_matrix, columns: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """(stations,) how many of the cell keys `cells` each station's floor covers."""
    at = np.searchsorted(columns, cells)
    present = at[(at < len(columns)) & (columns[np.minimum(at, len(columns) - 1)] == cells)]
    return np.asarray(footprint[:, present].sum(axis=1)).ravel()


def region_points(points: np.ndarray, station: np.ndarray, regions: list[np.ndarray],
                  levels: list[StationLevels]) -> list[np.ndarray]:
    """Each region's share of `points` (rows). A point within `REACH_M` in plan of an indoor station's floor goes
    to the region of the nearest such floor, so two attached houses part along their party wall; any other
    point to the region of the station that saw it (a building whose floor no station saw keeps its points)."""
    region_of = np.zeros(len(levels), np.int32)
    for r, members in enumerate(regions):
        region_of[members] = r + 1
    label = region_of[station]
    floor_z = np.array([level.floor_z if _indoors(level) else np.nan for level in levels], np.float32)
    on_floor = np.abs(points[:, 2] - floor_z[station]) < FLOOR_BAND_M  # NaN: never
    if on_floor.any():
        cells = _cells(points[:, :2])
        seen = cells[on_floor]
        reach = int(np.ceil(REACH_M / REGION_CELL_M))
        low, high = seen.min(axis=0) - reach, seen.max(axis=0) + reach  # the floors' box: not the points' spread
        owner = np.zeros(tuple(int(v) for v in high - low + 1), np.int32)  # region + 1 of the floors' cells
        owner[seen[:, 0] - low[0], seen[:, 1] - low[1]] = region_of[station[on_floor]]
        distance, (near_x, near_y) = ndimage.distance_transform_edt(owner == 0, return_indices=True)
        nearest = np.where(distance * REGION_CELL_M <= REACH_M, owner[near_x, near_y], 0)
        inside = np.all((cells >= low) & (cells <= high), axis=1)
        at = cells[inside] - low
        near = nearest[at[:, 0], at[:, 1]]
        label[np.flatnonzero(inside)[near > 0]] = near[near > 0]
    return [rows_where(points, label == r + 1) for r in range(len(regions))]


def _cells(xy: np.ndarray) -> np.ndarray:
    """(n, 2) int64 plan cells of points (n, 2)."""
    return np.floor(xy / REGION_CELL_M).astype(np.int64)


_SPAN = np.int64(2**32)
"""A cell's key is x · 2³² + y: cells are unique and a neighbour's key is a sum, for any |y| < 2³¹ cells."""
_NEIGHBOURS = np.array([dx * _SPAN + dy for dx in (-1, 0, 1) for dy in (-1, 0, 1)], np.int64)


def _keys(cells: np.ndarray) -> np.ndarray:
    return cells[:, 0] * _SPAN + cells[:, 1]


def _incidence(per_station: list[np.ndarray], columns: np.ndarray) -> csr_matrix:
    """(stations × columns) 0/1: which of the cell keys `columns` (sorted) each station's keys cover."""
    rows = np.repeat(np.arange(len(per_station)), [len(keys) for keys in per_station])
    cols = np.searchsorted(columns, np.concatenate([*per_station, np.zeros(0, np.int64)]))
    return coo_matrix((np.ones(len(rows), np.float32), (rows, cols)),
                      shape=(len(per_station), len(columns))).tocsr()
