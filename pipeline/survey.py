"""Steps 1–4 of a project out of core: its tile store, storeys, rooms and faces, then each face's orthoimage
as a task, into the project's wall cache.

The scans are read once into the tile store (`pipeline.tiles`). Segmentation finds the storeys and rooms on the
store's even sample, then fits each room's faces as a task (on its ring of the sample, each face refitted on the
full-density points of its box); each face is imaged by a task that opens
the store, reads the face's band and the things that may shadow it, and writes the images into the cache
folder itself, so that only paths and small records travel between processes or machines
(`pipeline.distributed`). Memory is bounded by the sample and by one face's points, not by the project: the
`WallSet` returned reads each face's images from the cache when they are used (`ReadWhenUsed`; the 435 faces
of a terrace of 11 houses have 4.3 GB of them).
A single room of at most `IN_MEMORY_POINTS` is segmented in memory as `segment_walls` always did.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from pipeline.box_read import StoreBoxes
from pipeline.distributed import Cluster, Connection, connected, run_tasks
from pipeline.models import OrthoParams, WallParams, WallRecord
from pipeline.progress import Progress
from pipeline.project import Project
from pipeline.tiles import TileStore, project_store
from pipeline.wallcache import cache_folder, load_wall_set, save_wall_image, write_summary
from pipeline.wallimages import WallSet, assess, image_wall_from_store, sparse_warning, store_station_gains
from pipeline.walls import Segmentation, Wall, building_sample_points, segment_as_building, segment_walls

IN_MEMORY_POINTS = 40_000_000
"""Up to this many points (~0.6 GB), a project of one room is segmented in memory, as `segment_walls` does."""


def project_walls(project: Project, progress: Progress | None = None, *, force: bool = False,
                  cluster: Cluster | Connection | None = None) -> tuple[WallSet, bool]:
    """The project's walls with their orthoimages, and whether they came from the cache.

    Args:
        project: an open project; its scans and parameters (`walls`, `ortho`) are the cache key.
        progress: tile store, segmentation and orthoimage progress, and Cancel.
        force: recompute even when a valid cache exists.
        cluster: fit each room's faces and image each face as tasks on this Dask cluster (its workers must see
            the project folder).

    Returns the `WallSet` (world-frame `WallRecord`s, with storey and room in a building, and (H, W) images
    at `ortho.pixel_size_m`) and whether it was read from the cache. Stale caches are removed.
    """
    wall_params, ortho_params = project.record.walls, project.record.ortho
    folder = cache_folder(project)
    if not force:
        cached = load_wall_set(folder, project.offset)
        if cached is not None:
            return cached, True
    store = project_store(project, progress)
    with connected(cluster) as connection:  # a local cluster starts once for the rooms and the faces
        segmentation = segment_store(store, wall_params, progress, cluster=connection)
        (folder / "walls.json").unlink(missing_ok=True)
        folder.mkdir(parents=True, exist_ok=True)
        gains = store_station_gains(store, segmentation.walls)
        structure = imaging_structure(segmentation)
        tasks = [ImageTask(store.folder, folder, wall, structure, ortho_params, gains)
                 for wall in segmentation.walls]
        imaged = run_tasks(image_face, tasks, cluster=connection, progress=progress, what="orthoimages",
                           reads=[store.folder, folder])
    warnings = list(segmentation.warnings)
    if not any(station.has_colour for station in store.stations):
        warnings.append("no scan has colour: orthoimages are depth-only (grey), colour recognition finds nothing")
    kept = [face for face in imaged if face.kept]
    for face in imaged:  # wall by wall, as `collect_wall_set` tells them
        if not face.kept:
            warnings.append(f"{face.record.id}: no point on the wall; skipped")
        elif face.sparse:
            warnings.append(face.sparse)
    write_summary(folder, [face.record for face in kept], [face.wall for face in kept],
                  floor_z=segmentation.floor_z, ceiling_z=segmentation.ceiling_z, warnings=warnings,
                  colour_spread={face.record.id: face.spread for face in kept if face.spread is not None},
                  wall_params=wall_params, ortho_params=ortho_params, station_gains=gains)
    for stale in folder.parent.iterdir():
        if stale.is_dir() and stale.name != folder.name:
            shutil.rmtree(stale, ignore_errors=True)
    wall_set = load_wall_set(folder, project.offset)
    if wall_set is None:
        raise RuntimeError(f"{folder}: the wall cache just written does not read back")
    return wall_set, False


def segment_store(store: TileStore, params: WallParams, progress: Progress | None = None, *,
                  cluster: Cluster | Connection | None = None) -> Segmentation:
    """Storeys, rooms and faces of a tile store's points (see the module docstring for the memory bound); with
    `cluster`, each room's faces are a task there."""
    sample = store.sample(building_sample_points(params), seed=params.seed)

    large = store.n_points > IN_MEMORY_POINTS
    read = store.read_box if cluster is None else StoreBoxes(store.folder)  # a task carries the store's path
    found = segment_as_building(sample.xyz, sample.station, store.origins(), params, progress, read,
                                always=large, cluster=cluster, reads=[store.folder])
    if found is not None:
        return found
    everything = store.read_box(np.full(3, -np.inf), np.full(3, np.inf))
    return segment_walls(store.as_scans(everything), params, progress)


@dataclass(frozen=True)
class ImageTask:
    """One face's orthoimage as a task: paths and the (small) segmentation, never points."""

    store: Path
    cache: Path
    wall: Wall
    structure: Segmentation
    """Every face, floor and ceiling (what is not clutter) and the rooms (whose stations see each face), without
    their plan masks (`imaging_structure`)."""
    params: OrthoParams
    gains: np.ndarray
    """(S, 3) per-scan colour gains, computed once for all faces."""


@dataclass(frozen=True)
class ImagedFace:
    """What the caller needs of an imaged face; its images are in the cache folder."""

    record: WallRecord
    wall: Wall
    kept: bool
    """False when no point of the face was seen (its images are not written)."""
    spread: tuple[float, float] | None
    sparse: str
    """Why too little of it was seen to recognise on (`sparse_warning`), or ""."""


def imaging_structure(segmentation: Segmentation) -> Segmentation:
    """The segmentation an image task carries: its rooms without their plan masks, which imaging does not read
    (it takes each room's stations and heights). A mask covers its storey's whole plan grid, so the masks grow
    with rooms × storey area: 81 MB on a terrace of 11 houses, sent with every task. These rooms have no plan:
    their grids keep their shape, so `area_m2`, `outline` and `grid.lookup` are not for them."""
    return replace(segmentation, rooms=[replace(room, mask=np.zeros((0, 0), bool)) for room in segmentation.rooms])


def image_face(task: ImageTask) -> ImagedFace:
    """Image one face from the store and write its images into the cache: the task a worker runs."""
    store = TileStore.open(task.store)
    image = image_wall_from_store(store, task.wall, task.structure, task.params, gains=task.gains)
    seen, spread = assess(image)
    kept = bool(image.valid.any())
    if kept:
        save_wall_image(task.cache, image)
    return ImagedFace(image.record, image.wall, kept, spread, "" if seen else sparse_warning(image))
