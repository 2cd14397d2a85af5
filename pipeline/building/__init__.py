"""The building before any wall image: storeys, rooms and each room's wall faces (DESIGN.md §3.1, issue 11).

`segment_building` takes a sample of the whole project (a few million points at most) with the station of
each point and the scanner positions; `read`, when given, returns the full-density points of a box so each
face's plane is refitted on all its points. Problems are warnings, never exceptions or hangs.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pipeline.box_read import BoxRead
from pipeline.building.faces import RoomTask, faces_of_room, pair_faces, ring_points
from pipeline.building.regions import region_points, station_regions
from pipeline.building.rooms import PlanGrid, Room, find_rooms
from pipeline.building.storeys import StationLevels, Storey, find_storeys, station_levels
from pipeline.distributed import Cluster, Connection, run_tasks
from pipeline.models import BuildingParams, WallParams
from pipeline.progress import Progress, within
from pipeline.walls import Wall

__all__ = ["Building", "Layout", "PlanGrid", "Room", "StationLevels", "Storey", "building_params",
           "find_layout", "segment_building"]


@dataclass
class Building:
    storeys: list[Storey]
    rooms: list[Room]
    walls: list[Wall]
    """Faces, ids W1… by storey, room, then the direction they face; `storey`, `room` set on each."""
    warnings: list[str] = field(default_factory=list)


def building_params(params: WallParams | BuildingParams | None) -> BuildingParams:
    """Building parameters, wrapping plain wall parameters with the building defaults."""
    if isinstance(params, BuildingParams):
        return params
    return BuildingParams(walls=params or WallParams())


@dataclass
class Layout:
    """Storeys and rooms without faces."""

    storeys: list[Storey]
    rooms: list[Room]
    warnings: list[str] = field(default_factory=list)

    @property
    def single_room(self) -> bool:
        """One storey holding at most one room: the plain segmentation of `pipeline.walls` applies."""
        return len(self.storeys) <= 1 and len(self.rooms) <= 1


def find_layout(points: np.ndarray, station: np.ndarray, origins: np.ndarray,
                params: WallParams | BuildingParams | None = None) -> Layout:
    """Storeys and rooms (histograms and plan rasters, no plane fits): cheap enough to decide how to segment.

    Args: as `segment_building`.
    """
    settings = building_params(params)
    origins = np.asarray(origins, float).reshape(-1, 3)
    if len(points) < 1000 or len(origins) == 0:
        return Layout([], [], [f"too few points or stations to find a building ({len(points):,} points)"])
    levels = station_levels(points, station, origins, settings)
    regions = station_regions(points, station, levels, min_area_m2=settings.min_storey_area_m2)
    several = len(regions) > 1
    shares = region_points(points, station, regions, levels) if several else [points]
    storeys, rooms, warnings = [], [], []
    for k, (stations, share) in enumerate(zip(regions, shares)):
        found_storeys, problems = find_storeys(levels, settings, share, stations=stations,
                                               building=f"B{k + 1}" if several else None)
        warnings.extend(problems)
        for storey in found_storeys:
            found, problems = find_rooms(share, storey, levels, settings)
            rooms.extend(found)
            warnings.extend(problems)
        storeys.extend(found_storeys)
    return Layout(storeys, rooms, warnings)


def segment_building(
    points: np.ndarray,
    station: np.ndarray,
    origins: np.ndarray,
    params: WallParams | BuildingParams | None = None,
    progress: Progress | None = None,
    *,
    read: BoxRead | None = None,
    layout: Layout | None = None,
    cluster: Cluster | Connection | None = None,
    reads: Sequence[Path] = (),
) -> Building:
    """Storeys, rooms and wall faces of a building.

    Args:
        points: (N, 3) float32, local metres: a sample of the whole project (a few million points at most).
        station: (N,) uint16, the station that saw each point (an index into `origins`).
        origins: (k, 3) scanner positions, local metres; a row of NaN where unknown.
        params: building thresholds, or wall thresholds with the building defaults.
        progress: told each stage with the fraction done.
        read: (low (3,), high (3,)) → the full-density points of that box (`pipeline.box_read`), to refit
            each face on all its points; without it faces are fitted on `points`.
        layout: storeys and rooms already found by `find_layout` on the same points.
        cluster: each room's faces as a task on this Dask cluster (`read` must then pickle: a `StoreBoxes`);
            None: in this process, one room after the other.
        reads: what the rooms' tasks read (the tile store's folder), checked to be seen by every worker.

    Returns:
        Storeys bottom-up per building (S1…, or B1-S1… when the survey holds several), rooms (S1-R1…), faces
        (W1… by building, storey, room, then direction) and warnings.
    """
    settings = building_params(params)
    _report(progress, "storeys and rooms", 0.1)
    layout = layout or find_layout(points, station, origins, settings)
    warnings = list(layout.warnings)
    faces: list[Wall] = []
    tasks = [RoomTask(ring_points(points, station, room, settings), room, settings, read) for room in layout.rooms]
    for room, found in zip(layout.rooms, run_tasks(faces_of_room, tasks, cluster=cluster, what="faces of the rooms",
                                                   progress=within(progress, 0.3, 0.9), reads=reads), strict=True):
        if not found:
            warnings.append(f"{room.id}: no wall face found")
        faces.extend(_ordered(found))
    building_of = {storey.id: storey.building for storey in layout.storeys}
    for k, face in enumerate(faces):
        face.id = f"W{k + 1}"
        face.building = building_of.get(face.storey or "")
    for storey in layout.storeys:
        pair_faces([face for face in faces if face.storey == storey.id], settings)
    _report(progress, "building found", 1.0)
    return Building(layout.storeys, layout.rooms, faces, warnings)


def _ordered(faces: list[Wall]) -> list[Wall]:
    """One room's faces by the direction they face, then their position along their normal and their start."""
    def key(face: Wall) -> tuple[int, float, float]:
        azimuth = int(round(np.degrees(np.arctan2(face.normal[1], face.normal[0])))) % 360
        return azimuth, round(face.offset, 2), round(float(face.u @ face.origin), 2)

    return sorted(faces, key=key)


def _report(progress: Progress | None, stage: str, fraction: float) -> None:
    if progress is not None:
        progress.update(stage, fraction)
