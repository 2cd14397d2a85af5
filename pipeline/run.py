"""Orchestration of detection (DESIGN.md §3.5–3.7): per wall, depth and colour recognition, then consensus.

Progress is reported per wall and per stage; a wall that cannot be processed is skipped with a reason and
the others go on.
"""

from __future__ import annotations

import functools
import hashlib
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pipeline.classify.decide import TypeDecision, decide_type
from pipeline.classify.learned import Classifier, library_classifier
from pipeline.classify.model import load_model
from pipeline.classify.points import WallPoints
from pipeline.colour import match_colour
from pipeline.consensus import Instance, consensus
from pipeline.depth import confirm_by_relief, depth_templates, match_depth, protrusion
from pipeline.distributed import Cluster, Connection, run_tasks
from pipeline.finishes.classify import classify_finishes
from pipeline.finishes.record import FinishMap
from pipeline.geometry import WallFrame
from pipeline.library import DEFAULT_LIBRARY, Library, Template
from pipeline.models import (
    Alternative,
    Detection,
    DetectionsFile,
    DetectParams,
    FinishParams,
    LibraryEntry,
    UnknownParams,
    WallRecord,
)
from pipeline.progress import Progress
from pipeline.rivals import rivals, settle
from pipeline.tiles import TileStore
from pipeline.unknowns import unknown_detections
from pipeline.wallcache import load_wall_image
from pipeline.wallimages import WallImage, WallSet


@dataclass
class DetectionRun:
    detections: list[Detection]
    walls: list[WallRecord]
    """The walls looked at."""
    skipped: dict[str, str] = field(default_factory=dict)
    """Wall id → why it was not processed."""
    stage_seconds: dict[str, float] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    """What the user should know (a classifier cache that was rebuilt)."""
    finishes: dict[str, FinishMap] = field(default_factory=dict)
    """Wall id → its finish map, when finishes were asked for."""
    unknowns: UnknownParams | None = None
    """The parameters unknown objects were proposed with, when they were asked for."""

    def document(self, params: DetectParams, library: Library) -> DetectionsFile:
        records = {w.id: w for w in self.walls}
        extra = {} if self.unknowns is None else {"unknown_parameters": self.unknowns.model_dump()}
        return DetectionsFile(**extra,
            walls=[w.contract() for w in self.walls],
            detections=self.detections,
            finishes=[m.record(records[wall_id].width, records[wall_id].height)
                      for wall_id, m in self.finishes.items()],
            parameters=params.model_dump(),
            library=str(library.folder),
            skipped_walls=self.skipped,
            openings={w.id: [o.model_dump() for o in w.openings] for w in self.walls},
        )


def detect(
    wall_set: WallSet,
    library: Library,
    *,
    params: DetectParams | None = None,
    walls: Sequence[str] | None = None,
    progress: Progress | None = None,
    cluster: Cluster | Connection | None = None,
    cache: Path | None = None,
    classifier: Classifier | None = None,
    finishes: FinishParams | None = None,
    unknowns: UnknownParams | None = None,
    tiles: TileStore | None = None,
) -> DetectionRun:
    """Recognise the library's objects on the walls' orthoimages (steps 5–7 of DESIGN.md §3).

    Args:
        wall_set: the walls with their orthoimages, from `build_wall_images` or the project's cache.
        library: the object library; its templates are resampled to each wall's pixel size.
        params: recognition and consensus thresholds (default: the paper's).
        walls: ids of the walls to look at (default: all); unknown ids are reported in `skipped`.
        progress: told the walls done and the fraction done; its Cancel stops the run.
        cluster: run one task per wall on this Dask cluster (`pipeline.distributed`) instead of in-process.
        cache: with `cluster`, the wall cache folder `wall_set` was read from or saved to: each task reads
            its wall's orthoimage there, so every worker must see it (and the library folder).
        classifier: the learned type classifier (default: the library's, from its cache or trained now).
        finishes: also classify each wall's finishes with these parameters (`pipeline.finishes`); None: not.
        unknowns: also propose what stands proud of a wall and no library type claims, as `unknown`
            detections measured as boxes (`pipeline.unknowns`); None: not.
        tiles: the project's tile store of raw points, read near each place where look-alikes of one shape
            compete (`pipeline.classify.points`); None: their types are decided on the orthoimages alone. With
            `cluster`, every worker must see its folder.

    Returns:
        The detections (world centres, wall frame `u`, `v` in metres, status `proposed`), the walls looked
        at, the walls skipped with the reason, the seconds spent per stage (summed over walls) and, with
        `finishes`, each wall's finish map. The detections are the same with or without a cluster: each wall
        runs `detect_wall` either way.
    """
    params = params or DetectParams()
    chosen = [face.record for face in wall_set.faces if walls is None or face.record.id in walls]
    run = DetectionRun([], chosen, unknowns=unknowns)
    if classifier is None:
        classifier, run.warnings = library_classifier(library, wall_set.pixel_size_m)
    if walls is not None:
        for missing in sorted(set(walls) - {record.id for record in wall_set.records()}):
            run.skipped[missing] = "no such wall"
    if cluster is None:  # each wall's images read as its turn comes (a cached set holds none)
        outcomes = run_tasks(functools.partial(_detect_on, wall_set, library=library, params=params,
                                               classifier=classifier, finishes=finishes, unknowns=unknowns,
                                               tiles=tiles),
                             [record.id for record in chosen], cluster=None, progress=progress, what="detecting")
    else:
        if cache is None:
            raise ValueError("a cluster run reads the walls from their cache folder: give `cache`")
        bundled = library.folder.resolve() == DEFAULT_LIBRARY.resolve()
        tiles_folder = None if tiles is None else tiles.folder
        tasks = [WallTask(cache, record.id, None if bundled else library.folder, library.entries, params,
                          classifier, finishes, unknowns, tiles_folder) for record in chosen]
        reads = [cache] + ([] if bundled else [library.folder]) + ([] if tiles_folder is None else [tiles_folder])
        outcomes = run_tasks(detect_cached_wall, tasks, cluster=cluster, progress=progress, what="detecting",
                             reads=reads)
    for record, outcome in zip(chosen, outcomes):
        if outcome.skipped is not None:
            run.skipped[record.id] = outcome.skipped
        run.detections.extend(outcome.detections)
        if outcome.finish is not None:
            run.finishes[record.id] = outcome.finish
        for stage, seconds in outcome.seconds.items():
            run.stage_seconds[stage] = run.stage_seconds.get(stage, 0.0) + seconds
    if progress is not None:
        progress.update("detection", 1.0)
    return run


@dataclass(frozen=True)
class WallOutcome:
    """What detection found on one wall."""

    detections: list[Detection]
    seconds: dict[str, float]
    """Stage name → seconds on this wall."""
    skipped: str | None = None
    """Why the wall was not looked at, or None."""
    finish: FinishMap | None = None
    """The wall's finish map, when asked for."""


@dataclass(frozen=True)
class WallTask:
    """One wall's detection as a cluster task: paths and small parameters, never images (a worker on another
    machine reads the orthoimage from the project folder itself)."""

    cache: Path
    """The wall cache folder (`pipeline.wallcache`)."""
    wall_id: str
    library_folder: Path | None
    """None for the bundled library: it is installed with asis, not necessarily at the same path."""
    entries: tuple[LibraryEntry, ...]
    """The library as the caller read it, so every worker uses the same objects."""
    params: DetectParams
    classifier: Classifier | None = None
    """The learned type classifier, resolved once by the caller (None: the library's, trained if need be)."""
    finishes: FinishParams | None = None
    unknowns: UnknownParams | None = None
    tiles: Path | None = None
    """The tile store's folder (None: no raw points)."""


def detect_cached_wall(task: WallTask) -> WallOutcome:
    """`detect_wall` on one wall of a wall cache: the task a cluster worker runs."""
    library = Library(task.library_folder or DEFAULT_LIBRARY, task.entries)
    tiles = None if task.tiles is None else TileStore.open(task.tiles)
    return detect_wall(load_wall_image(task.cache, task.wall_id), library=library, params=task.params,
                       classifier=task.classifier, finishes=task.finishes, unknowns=task.unknowns, tiles=tiles)


def _detect_on(wall_set: WallSet, wall_id: str, **options) -> WallOutcome:
    image = wall_set.image(wall_id)
    assert image is not None, wall_id  # one of the set's own walls
    return detect_wall(image, **options)


def detect_wall(image: WallImage, *, library: Library, params: DetectParams,
                classifier: Classifier | None = None, finishes: FinishParams | None = None,
                unknowns: UnknownParams | None = None, tiles: TileStore | None = None) -> WallOutcome:
    """The library's objects on one wall (its finish map with `finishes`, its unknown objects after them with
    `unknowns`), or why the wall was skipped (`classifier`, `tiles`: as `detect`'s)."""
    pixel_size_m = image.pixel_size_m
    templates = [t for t in library.templates(pixel_size_m) if _fits(t, image)]
    if not image.visible.any():
        return WallOutcome([], {}, "no visible wall pixels")
    seconds: dict[str, float] = {}
    finish = None
    if finishes is not None:
        finish = _Clock(seconds)("finishes", lambda: classify_finishes(image, pixel_size_m=pixel_size_m,
                                                                        params=finishes))
    if not templates:
        return WallOutcome([], seconds, "every library template is larger than the wall", finish)
    if classifier is None:
        classifier, _ = library_classifier(library, pixel_size_m)
    found = detect_on_wall(image, templates, params, pixel_size_m, seconds, classifier=classifier, tiles=tiles)
    if unknowns is not None:
        sizes = [t.entry.size_mm for t in templates]
        found += _Clock(seconds)("unknowns", lambda: unknown_detections(image, found, unknowns,
                                                                        library_sizes_mm=sizes))
    return WallOutcome(found, seconds, finish=finish)


def detect_on_wall(
    image: WallImage,
    templates: list[Template],
    params: DetectParams,
    pixel_size_m: float,
    seconds: dict[str, float] | None = None,
    *,
    classifier: Classifier | None = None,
    tiles: TileStore | None = None,
) -> list[Detection]:
    """Depth recognition, colour recognition confirmed by the relief, consensus, then each type decided.

    Args:
        image: one wall's orthoimage.
        templates: the library at `pixel_size_m`, each fitting inside the image.
        params: recognition and consensus thresholds.
        pixel_size_m: the orthoimage's pixel size, metres.
        seconds: stage name → seconds, added to (`depth`, `colour`, `consensus`, `typing`).
        classifier: the learned type classifier of the library (None: types decided on the other cues).
        tiles: the raw points' store (None: look-alikes of one shape are told apart on the orthoimage alone).

    Returns:
        The wall's detections, one per physical object, with calibrated scores and runner-up types.
    """
    sizes = {t.name: t.entry.size_mm for t in templates}
    return [_detection(image, instance, decision, sizes[decision.type], pixel_size_m)
            for instance, decision in typed_instances(image, templates, params, pixel_size_m, seconds,
                                                      classifier=classifier, tiles=tiles)]


def typed_instances(
    image: WallImage,
    templates: list[Template],
    params: DetectParams,
    pixel_size_m: float,
    seconds: dict[str, float] | None = None,
    *,
    classifier: Classifier | None = None,
    tiles: TileStore | None = None,
) -> list[tuple[Instance, TypeDecision]]:
    """The wall's recognised objects (as consensus found them, pixels) and the type decided for each (`tiles`: as
    `detect_on_wall`'s)."""
    clock = _Clock(seconds if seconds is not None else {})
    relief = protrusion(image.depth_mm, image.visible)
    by_name = {t.name: t for t in templates}
    depth_matches = clock("depth", lambda: match_depth(relief, depth_templates(templates), params, pixel_size_m))
    colour_matches = clock("colour", lambda: match_colour(image.rgb, image.visible, templates, params,
                                                          pixel_size_m, [m.box for m in depth_matches]))
    colour_matches = confirm_by_relief(colour_matches, relief, image.valid, by_name, params)
    instances = clock("consensus", lambda: consensus(depth_matches + colour_matches, params.overlap_suppression))
    alike = rivals(templates)
    instances = [settle(instance, image.rgb, by_name, alike) for instance in instances]
    depth = np.where(image.visible, image.depth_mm, np.nan).astype(np.float32)
    model = load_model()
    near = None if tiles is None else WallPoints.of_wall(tiles, image.record, image.rgb.shape[0], pixel_size_m)
    return clock("typing", lambda: [(i, decide_type(i, relief, depth, image.rgb, templates, model, params,
                                                    classifier=classifier, pixel_size_m=pixel_size_m, points=near))
                                    for i in instances])


def _fits(template: Template, image: WallImage) -> bool:
    return template.shape[0] <= image.rgb.shape[0] and template.shape[1] <= image.rgb.shape[1]


def _detection(image: WallImage, instance: Instance, decision: TypeDecision, size_mm: tuple[float, float, float],
               pixel_size_m: float) -> Detection:
    record = image.record
    height_px = image.rgb.shape[0]
    u = instance.centre[0] * pixel_size_m
    v = (height_px - instance.centre[1]) * pixel_size_m
    centre = WallFrame.from_wall(record).to_world(u, v)
    key = f"{record.id}|{decision.type}|{u:.3f}|{v:.3f}"
    return Detection(
        id="d-" + hashlib.sha1(key.encode()).hexdigest()[:10],
        type=decision.type,
        wall=record.id,
        center=(round(float(centre[0]), 6), round(float(centre[1]), 6), round(float(centre[2]), 6)),
        u=round(u, 4),
        v=round(v, 4),
        width=size_mm[0] / 1000,
        height=size_mm[1] / 1000,
        score=round(decision.score, 4),
        rho_depth=None if decision.rho_depth is None else round(decision.rho_depth, 4),
        rho_colour=None if instance.rho_colour is None else round(instance.rho_colour, 4),
        alpha=round(instance.alpha, 4),
        source=instance.source,
        storey=record.storey,
        room=record.room,
        alternatives=[Alternative(type=kind, score=round(p, 4)) for kind, p in decision.alternatives],
    )


class _Clock:
    def __init__(self, totals: dict[str, float]) -> None:
        self.totals = totals

    def __call__(self, stage: str, work):
        started = time.perf_counter()
        result = work()
        self.totals[stage] = self.totals.get(stage, 0.0) + time.perf_counter() - started
        return result
