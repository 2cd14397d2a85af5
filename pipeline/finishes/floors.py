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

`asis detect` and the app's runs image and classify each storey in pieces of a few metres
(`pipeline.finishes.floor_pieces`: the one-piece map cell for cell, in the memory of one piece), as tasks on the
cluster when there is one; `classify_floor` classifies a whole floor image at once (training, tests).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pipeline.box_read import BoxRead, StoreBoxes
from pipeline.distributed import LONG_TASKS, Cluster, Connection, connected, run_tasks
from pipeline.finishes.cache import save_finish_map, save_seen
from pipeline.finishes.classes import FLOOR_FINISHES
from pipeline.finishes.classify import cell_regions, classify_cells
from pipeline.finishes.features import colour_medians, floor_cell_features, grid_shape, surface_pixels
from pipeline.finishes.floor_image import (
    FLOOR_BAND_M,
    FloorImage,
    StoreyFloor,
    floor_shape,
    image_floor,
    storey_floors,
)
from pipeline.finishes.floor_pieces import (
    PieceCells,
    PieceClasses,
    PieceTask,
    floor_pieces,
    piece_cells,
    piece_features,
)
from pipeline.finishes.model import FinishClassifier, load_floor_classifier
from pipeline.finishes.record import FinishMap, FloorFinishes
from pipeline.models import FinishParams, OrthoParams
from pipeline.progress import Progress, within
from pipeline.project import Project
from pipeline.tiles import project_store
from pipeline.wallcache import wall_gains
from pipeline.wallimages import WallSet


def floor_images(read: BoxRead, wall_set: WallSet, params: OrthoParams | None = None, *,
                 gains: np.ndarray | None = None) -> tuple[list[FloorImage], list[str]]:
    """Every storey's floor image, whole (training draws its cells from them; its memory grows with the storey's
    area, where `detect_floors` works in pieces), and a warning per storey whose floor no scan saw.

    Args:
        read: the points of a box (`pipeline.box_read`).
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


def read_floor(read: BoxRead, floor: StoreyFloor, params: OrthoParams | None = None, *,
               gains: np.ndarray | None = None) -> FloorImage | None:
    """One storey's floor image from the points within `FLOOR_BAND_M` of its floor, None when there are none."""
    x0, y0, x1, y1 = floor.bounds
    points = read(np.array([x0, y0, floor.floor_z - FLOOR_BAND_M]), np.array([x1, y1, floor.floor_z + FLOOR_BAND_M]))
    if len(points) == 0:
        return None
    return image_floor(points.xyz, points.rgb, floor, params, station=points.station, gains=gains)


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
    imaging_s: float = 0.0
    """Of `seconds`, the first pass over the pieces (their points read, imaged and described)."""


def detect_floors(
    read: BoxRead,
    wall_set: WallSet,
    *,
    world_offset: np.ndarray,
    ortho: OrthoParams | None = None,
    params: FinishParams | None = None,
    gains: np.ndarray | None = None,
    classifier: FinishClassifier | None = None,
    progress: Progress | None = None,
    cluster: Cluster | Connection | None = None,
    reads: Sequence[Path] = (),
) -> FloorRun:
    """Every storey's floor finish map, as `asis detect` records it, imaged and classified piece by piece
    (`pipeline.finishes.floor_pieces`): the one-piece map (`classify_floor`), in the memory of one piece.

    Args:
        read: the points of a box (`pipeline.box_read`; on a cluster a `StoreBoxes`, which pickles).
        wall_set: the walls found (their faces give each storey's floor height and extent).
        world_offset: (3,) world = local + offset, for the records' origins.
        ortho: orthoimage parameters (pixel size, pinholes).
        params: finish parameters (default `FinishParams()`).
        gains: (S, 3) the scans' colour gains the walls were imaged with (`WallSet.gains`), or None for the
            colours as scanned.
        classifier: the floors' forest (default `load_floor_classifier`, fitted where the pieces run).
        progress: told `PROGRESS_STAGE: imaging S1: k/n` and `classifying S1: k/n` as each storey's pieces are
            done, with the fraction of the whole stage; its Cancel stops the run (`Cancelled`) before anything
            is written.
        cluster: run the pieces as tasks on this Dask cluster (None: in this process, one after the other).
        reads: what the pieces read (the tile store's folder), checked to be seen by every worker.
    """
    started = time.perf_counter()
    ortho, params = ortho or OrthoParams(), params or FinishParams()
    run = FloorRun()
    floors = storey_floors(wall_set)
    with connected(cluster) as connection:
        for k, floor in enumerate(floors):
            found = storey_floor_map(read, floor, ortho=ortho, params=params, gains=gains, classifier=classifier,
                                     cluster=connection, reads=reads,
                                     progress=within(progress, k / len(floors), (k + 1) / len(floors)))
            if isinstance(found, str):
                run.warnings.append(found)
                continue
            finish_map, seen, imaging_s = found
            run.imaging_s += imaging_s
            run.maps.append(finish_map)
            run.seen.append(seen)
            run.records.append(floor_record(finish_map, floor, world_offset))
    if progress is not None:
        progress.update(PROGRESS_STAGE, 1.0)
    run.seconds = time.perf_counter() - started
    return run


def storey_floor_map(
    read: BoxRead,
    floor: StoreyFloor,
    *,
    ortho: OrthoParams,
    params: FinishParams,
    gains: np.ndarray | None = None,
    classifier: FinishClassifier | None = None,
    cluster: Cluster | Connection | None = None,
    reads: Sequence[Path] = (),
    progress: Progress | None = None,
) -> tuple[FinishMap, np.ndarray, float] | str:
    """One storey's floor finish map from its pieces, its (H, W) seen pixels and the first pass's seconds; or
    the warning why it has none. Arguments as `detect_floors`'s (`progress` filled by this storey alone)."""
    tasks = [PieceTask(read, piece, ortho, params, gains)
             for piece in floor_pieces(floor, ortho.pixel_size_m, params.cell_px)]
    started = time.perf_counter()
    described = run_tasks(piece_features, tasks, cluster=cluster, reads=reads, progress=within(progress, 0.0, 0.5),
                          what=f"{PROGRESS_STAGE}: imaging {floor.storey}", priority=LONG_TASKS)
    imaging_s = time.perf_counter() - started
    if not any(piece.points for piece in described):
        return no_floor_warning(floor)
    if not any(piece.surface_px for piece in described):
        return f"{floor.storey}: its floor was not seen; no floor finishes"
    seen = np.concatenate([piece.colours for piece in described])
    medians = colour_medians(*seen.T) if len(seen) else (1.0, 0.0, 0.0)  # no whole cell seen: none is classified
    cells = run_tasks(piece_cells, [PieceClasses(piece, medians, params.trees, classifier) for piece in described],
                      cluster=cluster, progress=within(progress, 0.5, 1.0),
                      what=f"{PROGRESS_STAGE}: classifying {floor.storey}", priority=LONG_TASKS)
    described.clear()  # classified: their descriptors are not held through the storey's fusion
    palette = FLOOR_FINISHES if classifier is None else classifier.palette
    finish_map, valid = _assemble(floor, tasks, cells, ortho.pixel_size_m, params, palette)
    return finish_map, valid, imaging_s


def _assemble(floor: StoreyFloor, tasks: Sequence[PieceTask], cells: Sequence[PieceCells], pixel_size_m: float,
              params: FinishParams, palette: tuple[str, ...]) -> tuple[FinishMap, np.ndarray]:
    """The storey's finish map from its pieces' probabilities (fused and made regions over the whole storey),
    and its seen pixels."""
    shape = floor_shape(floor, pixel_size_m)
    grid = grid_shape(shape, params.cell_px)
    probabilities = np.zeros((*grid, len(palette)), np.float32)
    classified = np.zeros(grid, bool)
    valid = np.zeros(shape, bool)
    for task, piece in zip(tasks, cells, strict=True):
        row, col, rows, cols = task.piece.cells(params.cell_px)
        probabilities[row:row + rows, col:col + cols] = piece.probabilities
        classified[row:row + rows, col:col + cols] = piece.classified
        row, col, rows, cols = task.piece.core
        valid[row:row + rows, col:col + cols] = piece.valid
    cell_m = params.cell_px * pixel_size_m
    labels, regions = cell_regions(probabilities, classified, np.ones(grid, bool), cell_m=cell_m, params=params,
                                   palette=palette)
    return FinishMap(floor_map_id(floor.storey), cell_m, shape[0] * pixel_size_m, labels, regions,
                     FLOOR_FINISHES), valid


PROGRESS_STAGE = "floor finishes"
"""The stage the floors report progress under: "floor finishes: imaging S1: 1/4", "floor finishes: classifying
S1: 1/4", then "floor finishes" at 1.0."""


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
                   progress: Progress | None = None, cluster: Cluster | Connection | None = None) -> FloorRun:
    """Every storey's floor finish map of a project (its tile store, with the colour gains its walls in the wall
    cache `cache` were imaged with), the maps saved in that cache: what `asis detect PROJECT` and the review
    app's runs do. `progress` and `cluster` as `detect_floors`'s."""
    started = time.perf_counter()
    params = params or FinishParams()
    store = project_store(project)
    run = detect_floors(StoreBoxes(store.folder), wall_set, world_offset=project.offset, ortho=project.record.ortho,
                        params=params, gains=wall_gains(cache, wall_set, store), progress=progress,
                        cluster=cluster, reads=[store.folder])
    for finish_map, seen in zip(run.maps, run.seen):
        save_finish_map(cache, finish_map, params.model_dump())
        save_seen(cache, finish_map.wall, seen)
    run.seconds = time.perf_counter() - started  # with the gains of an older wall cache, when computed here
    return run
