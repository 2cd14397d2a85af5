"""Storeys from the floors and ceilings the scanners stood between (issue 11).

A building has no one floor and one ceiling. Each station stands on a floor: the highest horizontal surface
it saw 0.5–2.5 m below itself, near it in plan, at least half as strong as the strongest there (a histogram
of its own points' heights: a floor or ceiling is a sharp peak, walls spread evenly). Its ceiling is the
strongest surface above it. Storeys are the clusters of the stations' floor heights; a stair landing makes no
storey unless it has floor area of its own (its stations join the storey below), so a station on a landing
halfway up does not chain two storeys into one. A storey whose stations saw no floor is reported; its floor is
where the walls around its stations end below them (else its ceiling less the other storeys' room height,
else its scanners' height less theirs).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pipeline.geometry import rows_where
from pipeline.models import BuildingParams

_BIN_M = 0.01
_TYPICAL_STATION_HEIGHT_M = 1.5
"""Scanner height above its floor when no station saw one."""


@dataclass
class StationLevels:
    """Where one station stands: local metres, None when not seen."""

    position: np.ndarray
    """(3,) the scanner, or its points' centre (x, y) and an estimated height when the origin is unknown."""
    floor_z: float | None
    ceiling_z: float | None
    lowest_z: float | None = None
    """Where the station's walls end below it (0.5th percentile of its points 0.5–2.5 m down), for a floor not seen."""


@dataclass
class Storey:
    id: str
    """"S1", "S2"… bottom-up; "B2-S1"… in a survey of several buildings."""
    floor_z: float
    """Local metres: the median floor of its stations (estimated when `floor_seen` is False)."""
    ceiling_z: float | None
    name: str
    stations: list[int] = field(default_factory=list)
    floor_seen: bool = True
    building: str | None = None
    """"B1", "B2"… when the survey holds several buildings (`pipeline.building.regions`), else None."""


def station_levels(points: np.ndarray, station: np.ndarray, origins: np.ndarray, params: BuildingParams
                   ) -> list[StationLevels]:
    """Floor and ceiling under and over each station, from the points it saw near itself."""
    order = np.argsort(station, kind="stable")
    bounds = np.searchsorted(station[order], np.arange(len(origins) + 1))
    levels = []
    for k, origin in enumerate(origins):
        own = np.take(points, order[bounds[k]:bounds[k + 1]], axis=0)  # ~4× a fancy index on (n, 3)
        if len(own) == 0:
            levels.append(StationLevels(np.asarray(origin, float), None, None))
            continue
        if not np.isfinite(origin).all():
            levels.append(_unknown_origin(own))
            continue
        # x and y apart: the same float64 squares as summing an (n, 2) array along its short axis, at a third
        near = own[(own[:, 0] - origin[0]) ** 2 + (own[:, 1] - origin[1]) ** 2 < params.station_radius_m**2, 2]
        nearest, farthest = params.floor_depth_m
        floor = _peak(near, origin[2] - farthest, origin[2] - nearest, highest=True)
        ceiling = _peak(near, origin[2] + 0.3, origin[2] + 6.0, highest=False)
        below = own[(own[:, 2] >= origin[2] - farthest) & (own[:, 2] <= origin[2] - nearest), 2]
        lowest = float(np.percentile(below, 0.5)) if len(below) >= 50 else None
        levels.append(StationLevels(np.asarray(origin, float), floor, ceiling, lowest))
    return levels


def _unknown_origin(own: np.ndarray) -> StationLevels:
    """Without a scanner position: the lowest and highest strong surfaces of everything the station saw."""
    z = own[:, 2]
    floor = _peak(z, float(z.min()), float(z.max()), highest=False, lowest=True)
    ceiling = _peak(z, (floor or float(z.min())) + 1.5, float(z.max()), highest=False)
    centre = np.median(own[:, :2], axis=0)
    height = (floor + _TYPICAL_STATION_HEIGHT_M) if floor is not None else float(np.median(z))
    return StationLevels(np.array([centre[0], centre[1], height]), floor, ceiling)


def _peak(z: np.ndarray, low: float, high: float, *, highest: bool, lowest: bool = False) -> float | None:
    """Height of a strong horizontal surface among heights `z` in [low, high], refined to the median near it.

    The strongest peak; with `highest` (`lowest`), the highest (lowest) peak holding at least half as many
    points: a floor under a table top is the nearer surface below the scanner when it is as large.
    """
    z = z[(z >= low) & (z <= high)]
    if len(z) < 50:
        return None
    bins = np.arange(low, high + _BIN_M, _BIN_M)
    counts, edges = np.histogram(z, bins)
    smooth = np.convolve(counts, np.ones(3), mode="same")
    spread = max(float(np.median(smooth)), 1.0)
    strong = np.flatnonzero((smooth >= 0.5 * smooth.max()) & (smooth >= 8 * spread))
    if len(strong) == 0:
        return None
    k = strong[-1] if highest else strong[0] if lowest else int(np.argmax(smooth))
    centre = (edges[k] + edges[k + 1]) / 2
    return float(np.median(z[np.abs(z - centre) < 0.02]))


def find_storeys(levels: list[StationLevels], params: BuildingParams, points: np.ndarray, *,
                 stations: np.ndarray | None = None, building: str | None = None) -> tuple[list[Storey], list[str]]:
    """Storeys bottom-up with their stations, and a warning per storey whose floor no station saw.

    Station floors within `split_level_m` of each other are one level. A level whose floor around its
    stations is smaller than `min_storey_area_m2` (a stair landing) joins the storey below: its stations
    belong to that storey, whose floor stays that of its own level. `stations`: those of one building
    (`pipeline.building.regions`; all by default), whose storeys are then named after `building` ("B2-S1").
    """
    warnings = []
    ours = np.zeros(len(levels), bool)
    ours[np.arange(len(levels)) if stations is None else stations] = True
    floors = np.array([np.nan if lv.floor_z is None or not m else lv.floor_z for lv, m in zip(levels, ours)])
    ceilings = np.array([np.nan if lv.ceiling_z is None or not m else lv.ceiling_z for lv, m in zip(levels, ours)])
    heights = np.array([lv.position[2] if m else np.nan for lv, m in zip(levels, ours)], float)
    both = np.isfinite(floors) & np.isfinite(ceilings)
    room_height = float(np.median(ceilings[both] - floors[both])) if both.any() else None
    above = float(np.median(heights[np.isfinite(floors)] - floors[np.isfinite(floors)])) if np.isfinite(
        floors).any() else _TYPICAL_STATION_HEIGHT_M
    lowest = np.array([np.nan if lv.lowest_z is None or not m else lv.lowest_z for lv, m in zip(levels, ours)])
    estimated = np.where(np.isfinite(lowest), lowest,
                         np.where(np.isfinite(ceilings) & (room_height is not None), ceilings - (room_height or 0.0),
                                  heights - above))
    guess = np.where(np.isfinite(floors), floors, estimated)
    known = np.flatnonzero(np.isfinite(guess))
    if len(known) == 0:
        return [], ["no station has a floor, a ceiling or a position: no storey found"]
    ordered = known[np.argsort(guess[known], kind="stable")]
    grouped: list[tuple[np.ndarray, list[np.ndarray]]] = []  # (the storey's own level, its landings)
    for level in np.split(ordered, np.flatnonzero(np.diff(guess[ordered]) > params.split_level_m) + 1):
        seen = level[np.isfinite(floors[level])]
        centres = np.array([levels[k].position[:2] for k in level])
        if grouped and len(seen) and _floor_area(points, float(np.median(floors[seen])), centres,
                                                 params) < params.min_storey_area_m2:
            grouped[-1][1].append(level)
        else:
            grouped.append((level, []))
    storeys = []
    for k, (own, landings) in enumerate(grouped):
        members = np.concatenate([own, *landings])
        seen = own[np.isfinite(floors[own])]
        floor_z = float(np.median(floors[seen] if len(seen) else guess[own]))
        tops = ceilings[own][np.isfinite(ceilings[own])]
        ceiling_z = float(np.median(tops)) if len(tops) else None
        storey = Storey(f"{building}-S{k + 1}" if building else f"S{k + 1}", floor_z, ceiling_z,
                        f"{building} storey {k + 1}" if building else f"storey {k + 1}",
                        sorted(int(m) for m in members), floor_seen=len(seen) > 0, building=building)
        if not storey.floor_seen:
            warnings.append(f"{storey.id}: no floor seen from its {len(own)} station(s); its floor is taken "
                            f"at {floor_z:.2f} m, where their walls end (or from their ceilings or heights)")
        if ceiling_z is None:
            warnings.append(f"{storey.id}: no ceiling seen; its walls' heights come from their points")
        storeys.append(storey)
    return storeys, warnings


def _floor_area(points: np.ndarray, floor_z: float, centres: np.ndarray, params: BuildingParams,
                cell_m: float = 0.1) -> float:
    """Square metres of open floor at `floor_z` within 1.5 station radii of `centres` (n, 2).

    Open floor: 10 cm cells with points at that height and none 5–30 cm above it (walls and furniture
    legs rise from the floor; a floor's open part, or a landing, does not).
    """
    slab = rows_where(points, (points[:, 2] > floor_z - 0.03) & (points[:, 2] < floor_z + 0.3))
    reach = (1.5 * params.station_radius_m) ** 2
    near = np.zeros(len(slab), bool)
    for centre in centres:
        near |= (slab[:, 0] - centre[0]) ** 2 + (slab[:, 1] - centre[1]) ** 2 < reach  # as station_levels
    slab = slab[near]
    cells = np.floor(slab[:, :2] / cell_m).astype(np.int64)
    key = cells[:, 0] * 1_000_003 + cells[:, 1]
    on = np.unique(key[slab[:, 2] < floor_z + 0.03])
    risen = np.unique(key[slab[:, 2] > floor_z + 0.05])
    return float(len(np.setdiff1d(on, risen, assume_unique=True))) * cell_m**2
