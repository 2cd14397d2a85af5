"""Floor finishes (issue 15, part 1, "and floors likewise"): a top-down orthoimage of each storey's floor,
classified per cell into floor tiles, parquet, carpet, vinyl or polished concrete and fused into regions as a
wall's finishes are (`classify.classify_cells`, the same descriptors and fusion; a forest of its own, trained on
floor cells, `model.load_floor_classifier`).

A storey's floor is where its wall faces start (every face's origin is on its room's floor), over the plan
extent of those faces. The floor image is the wall rasteriser (`pipeline.ortho.rasterise`) on a horizontal
frame — u = +x, v = +y, normal = +z, so row 0 is the storey's far (+y) edge, as a plan is drawn — over the
points within `FLOOR_BAND_M` of the floor height, with the scans' colour gains the walls were imaged with
(`WallSet.gains`: kept in the wall cache, or computed by `build_wall_images` from scan files). The light is not
flattened: on a wall the plain paint shows the light field, but a floor's finishes differ room by room, so a
flattening at room scale would take each floor's colour, the strongest cue between parquet, carpet and tiles,
away (the forest learns the lamps' range from training cells under other gains instead). Furniture and things
standing on the floor hide it: there it is not seen and takes its neighbours' finish, as a wall does behind a
socket.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pipeline.finishes.cache import save_finish_map, save_seen
from pipeline.finishes.classes import FLOOR_FINISHES
from pipeline.finishes.classify import classify_cells
from pipeline.finishes.features import floor_cell_features, grid_shape, surface_pixels
from pipeline.finishes.model import FinishClassifier, load_floor_classifier
from pipeline.finishes.record import FinishMap, FloorFinishes
from pipeline.geometry import WallFrame
from pipeline.io import Scan
from pipeline.models import FinishParams, OrthoParams
from pipeline.ortho import rasterise
from pipeline.progress import Progress
from pipeline.project import Project
from pipeline.tiles import TileStore, project_store
from pipeline.wallcache import wall_gains
from pipeline.wallimages import WallSet
from pipeline.walls import Wall

FLOOR_BAND_M = 0.03
"""Points this close above or below a storey's floor height are its floor (a sill, a rug's edge or a stair's
bottom tread are not; furniture stands higher)."""
MARGIN_M = 0.05
"""The floor image reaches this far beyond the storey's faces."""
_X, _Y, _Z = np.eye(3)


@dataclass(frozen=True)
class StoreyFloor:
    """Where a storey's floor is: local metres."""

    storey: str
    floor_z: float
    bounds: tuple[float, float, float, float]
    """(x0, y0, x1, y1) plan extent of the image."""

    @property
    def frame(self) -> WallFrame:
        """u = +x, v = +y, normal = +z, origin at (x0, y0, floor_z): u × v = normal, as a wall's frame."""
        x0, y0, _, _ = self.bounds
        return WallFrame(np.array([x0, y0, self.floor_z]), _X, _Y, _Z)


@dataclass(frozen=True)
class FloorImage:
    """The top-down orthoimage of one storey's floor (pixel (r, c) covers x ∈ x0 + [c, c + 1)·res,
    y ∈ y0 + [H − 1 − r, H − r)·res, as a wall's does in u and v)."""

    floor: StoreyFloor
    rgb: np.ndarray
    """(H, W, 3) uint8: the scans' colour gains applied."""
    depth_mm: np.ndarray
    """(H, W) float32 height above the floor, NaN where not seen."""
    count: np.ndarray
    """(H, W) uint16 points per pixel."""
    valid: np.ndarray
    """(H, W) bool observed (or a filled pinhole)."""
    pixel_size_m: float


class _Slab(Wall):
    """A storey's floor as the rasteriser takes a wall: its frame horizontal, its 'height' along +y."""

    floor: StoreyFloor | None = None

    @property
    def frame(self) -> WallFrame:
        assert self.floor is not None
        return self.floor.frame


def storey_floors(wall_set: WallSet) -> list[StoreyFloor]:
    """Each storey's floor height (the median of its faces' bottom edges) and the plan extent of its faces.

    A project of one room (faces without a storey) has one floor, "S1".
    """
    by_storey: dict[str, list[Wall]] = {}
    for image in wall_set.images:
        by_storey.setdefault(image.wall.storey or "S1", []).append(image.wall)
    floors = []
    for storey, walls in sorted(by_storey.items()):
        ends = np.array([end for w in walls for end in (w.origin, w.origin + w.frame.u * w.width)], float)
        low, high = ends[:, :2].min(axis=0) - MARGIN_M, ends[:, :2].max(axis=0) + MARGIN_M
        floor_z = float(np.median([w.origin[2] for w in walls]))
        floors.append(StoreyFloor(storey, floor_z, (float(low[0]), float(low[1]), float(high[0]), float(high[1]))))
    return floors


def image_floor(xyz: np.ndarray, rgb: np.ndarray, floor: StoreyFloor, params: OrthoParams | None = None, *,
                station: np.ndarray | None = None, gains: np.ndarray | None = None) -> FloorImage:
    """The floor image of one storey.

    Args:
        xyz: (N, 3) points, local metres (any; those off the floor's band are left out).
        rgb: (N, 3) their colours.
        floor: the storey's floor height and extent.
        params: the orthoimage parameters (pixel size, pinholes); its band is replaced by `FLOOR_BAND_M` either
            side.
        station: (N,) the scan of each point, with `gains` (S, 3) the scans' colour gains.
    """
    params = (params or OrthoParams()).model_copy(update={"band_behind_m": FLOOR_BAND_M,
                                                           "band_front_m": FLOOR_BAND_M})
    x0, y0, x1, y1 = floor.bounds
    slab = _Slab(floor.frame.origin, _Z, x1 - x0, y1 - y0, 0, 0.0, id=f"{floor.storey} floor", storey=floor.storey)
    slab.floor = floor
    raster = rasterise(xyz, rgb, slab, params, station=station, gains=gains)
    colour = raster.balanced.copy()
    colour[~raster.valid] = 0
    return FloorImage(floor, colour, raster.depth_mm, raster.count, raster.valid, params.pixel_size_m)


FloorRead = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray | None]]
"""(lo, hi) local metres, (3,) each → the points in that box: (N, 3) xyz, (N, 3) uint8 rgb and (N,) the scan of
each (None when unknown)."""


def store_read(store: TileStore) -> FloorRead:
    """The points of a box from a project's tile store, with their scans."""
    def read(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        points = store.read_box(lo, hi)
        return points.xyz, points.rgb, points.station

    return read


def scans_read(scans: Sequence[Scan]) -> FloorRead:
    """The points of a box from scans in memory (`asis detect SCAN...`), the scan of each its index."""
    def read(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        if not scans:
            return np.zeros((0, 3), np.float32), np.zeros((0, 3), np.uint8), None
        inside = [np.flatnonzero(np.all((s.xyz >= lo) & (s.xyz <= hi), axis=1)) for s in scans]
        xyz = np.concatenate([s.xyz[k] for s, k in zip(scans, inside)])
        rgb = np.concatenate([s.rgb[k] for s, k in zip(scans, inside)])
        station = np.concatenate([np.full(len(k), n, np.uint16) for n, k in enumerate(inside)])
        return xyz, rgb, station

    return read


def floor_images(read: FloorRead, wall_set: WallSet, params: OrthoParams | None = None, *,
                 gains: np.ndarray | None = None) -> tuple[list[FloorImage], list[str]]:
    """Every storey's floor image, and a warning per storey whose floor no scan saw.

    Args:
        read: the points of a box (`store_read`, `scans_read`).
        wall_set: the project's walls (`storey_floors` finds the floors from their faces).
        params: orthoimage parameters.
        gains: (S, 3) the scans' colour gains the walls were imaged with (`WallSet.gains`), or None for the
            colours as scanned.
    """
    images, warnings = [], []
    for floor in storey_floors(wall_set):
        image = read_floor(read, floor, params, gains=gains)
        if image is None:
            warnings.append(no_floor_warning(floor))
        else:
            images.append(image)
    return images, warnings


def read_floor(read: FloorRead, floor: StoreyFloor, params: OrthoParams | None = None, *,
               gains: np.ndarray | None = None) -> FloorImage | None:
    """One storey's floor image from the points within `FLOOR_BAND_M` of its floor, None when there are none."""
    x0, y0, x1, y1 = floor.bounds
    xyz, rgb, station = read(np.array([x0, y0, floor.floor_z - FLOOR_BAND_M]),
                             np.array([x1, y1, floor.floor_z + FLOOR_BAND_M]))
    if len(xyz) == 0:
        return None
    return image_floor(xyz, rgb, floor, params, station=station, gains=gains if station is not None else None)


def no_floor_warning(floor: StoreyFloor) -> str:
    return f"{floor.storey}: no point on its floor at {floor.floor_z:.2f} m; no floor finishes"


@dataclass
class FloorRun:
    """What `detect_floors` found: the detections file's records, the maps (for the cache) and warnings."""

    records: list[FloorFinishes] = field(default_factory=list)
    maps: list[FinishMap] = field(default_factory=list)
    seen: list[np.ndarray] = field(default_factory=list)
    """Per map, (H, W) bool the floor image's pixels the scans saw (what evaluation counts)."""
    warnings: list[str] = field(default_factory=list)
    seconds: float = 0.0


def detect_floors(
    read: FloorRead,
    wall_set: WallSet,
    *,
    world_offset: np.ndarray,
    ortho: OrthoParams | None = None,
    params: FinishParams | None = None,
    gains: np.ndarray | None = None,
    classifier: FinishClassifier | None = None,
    progress: Progress | None = None,
) -> FloorRun:
    """Every storey's floor finish map, as `asis detect` records it.

    Args:
        read: the points of a box (`store_read`, `scans_read`).
        wall_set: the walls found (their faces give each storey's floor height and extent).
        world_offset: (3,) world = local + offset, for the records' origins.
        ortho: orthoimage parameters (pixel size, light flattening).
        params: finish parameters (default `FinishParams()`).
        gains: (S, 3) the scans' colour gains the walls were imaged with (`WallSet.gains`), or None for the
            colours as scanned.
        classifier: the floors' forest (default `load_floor_classifier`).
        progress: told `PROGRESS_STAGE` before each storey's imaging and classifying, with the fraction done;
            its Cancel stops the run between them (`Cancelled`), before anything is written.
    """
    started = time.perf_counter()
    run = FloorRun()
    floors = storey_floors(wall_set)
    steps = 2 * len(floors)
    for k, floor in enumerate(floors):
        _tell(progress, f"imaging {floor.storey}", 2 * k, steps)
        image = read_floor(read, floor, ortho, gains=gains)
        if image is None:
            run.warnings.append(no_floor_warning(floor))
            continue
        _tell(progress, f"classifying {floor.storey}", 2 * k + 1, steps)
        finish_map = classify_floor(image, params=params, classifier=classifier)
        if finish_map is None:
            run.warnings.append(f"{floor.storey}: its floor was not seen; no floor finishes")
            continue
        run.maps.append(finish_map)
        run.seen.append(image.valid)
        run.records.append(floor_record(finish_map, image.floor, world_offset))
    if progress is not None:
        progress.update(PROGRESS_STAGE, 1.0)
    run.seconds = time.perf_counter() - started
    return run


PROGRESS_STAGE = "floor finishes"
"""The stage the floors report progress under: "floor finishes: imaging S1", "floor finishes: classifying S1",
then "floor finishes" at 1.0."""


def _tell(progress: Progress | None, what: str, done: int, total: int) -> None:
    if progress is not None:
        progress.update(f"{PROGRESS_STAGE}: {what}", done / max(total, 1))


def classify_floor(image: FloorImage, *, params: FinishParams | None = None,
                   classifier: FinishClassifier | None = None) -> FinishMap | None:
    """The floor finish map of a storey (`FinishMap.wall` is `floor_map_id`, its v is plan y), None when the
    image sees no floor at all.

    Args:
        image: the storey's floor image.
        params: window size, fusion and region thresholds (default `FinishParams()`).
        classifier: the floors' forest (default `load_floor_classifier`).
    """
    params = params or FinishParams()
    surface = surface_pixels(image.valid, image.valid, image.depth_mm)
    if not surface.any():
        return None
    classifier = classifier or load_floor_classifier(params.trees)
    area = np.ones(grid_shape(surface.shape, params.cell_px), bool)
    labels, regions = classify_cells(image.rgb, surface, image.depth_mm, area, pixel_size_m=image.pixel_size_m,
                                     params=params, classifier=classifier, describe=floor_cell_features)
    cell_m, top_m = params.cell_px * image.pixel_size_m, image.rgb.shape[0] * image.pixel_size_m
    return FinishMap(floor_map_id(image.floor.storey), cell_m, top_m, labels, regions, FLOOR_FINISHES)


def floor_map_id(storey: str) -> str:
    """The id a storey's floor finish map goes by in the wall cache (beside the walls' maps, W1…)."""
    return f"floor-{storey}"


def floor_record(finish_map: FinishMap, floor: StoreyFloor, world_offset: np.ndarray) -> FloorFinishes:
    """The detections file's form of a storey's floor finish map."""
    x0, y0, x1, y1 = floor.bounds
    wall_form = finish_map.record(x1 - x0, y1 - y0)
    corner = floor.frame.origin + np.asarray(world_offset, float)
    return FloorFinishes(storey=floor.storey, origin=(float(corner[0]), float(corner[1]), float(corner[2])),
                         cell_size_m=finish_map.cell_size_m, regions=wall_form.regions)


def project_floors(project: Project, wall_set: WallSet, cache: Path, params: FinishParams | None = None, *,
                   progress: Progress | None = None) -> FloorRun:
    """Every storey's floor finish map of a project (its tile store, with the colour gains its walls in the wall
    cache `cache` were imaged with), the maps saved in that cache: what `asis detect PROJECT` and the review
    app's runs do. `progress` as `detect_floors`'s."""
    started = time.perf_counter()
    params = params or FinishParams()
    store = project_store(project)
    run = detect_floors(store_read(store), wall_set, world_offset=project.offset, ortho=project.record.ortho,
                        params=params, gains=wall_gains(cache, wall_set, store), progress=progress)
    for finish_map, seen in zip(run.maps, run.seen):
        save_finish_map(cache, finish_map, params.model_dump())
        save_seen(cache, finish_map.wall, seen)
    run.seconds = time.perf_counter() - started  # with the gains of an older wall cache, when computed here
    return run
