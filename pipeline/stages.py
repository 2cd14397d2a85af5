"""A project's stages after its walls (issue 11): the faces' detection, the free-standing objects and the floor
finishes. In this process they run one after the other; on a cluster, side by side on its workers
(`side_by_side`), so no stage waits for another's last task. `asis detect PROJECT` and the review app's runs
both take them from here."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from pipeline.classify.learned import Classifier
from pipeline.distributed import Connection, side_by_side
from pipeline.finishes import floors as floor_finishes
from pipeline.finishes.floors import FloorRun
from pipeline.freestanding import FreeStandingRun, project_free_standing
from pipeline.library import Library
from pipeline.models import DetectParams, FinishParams, UnknownParams
from pipeline.progress import Progress
from pipeline.project import Project
from pipeline.run import DetectionRun, detect
from pipeline.tiles import project_store
from pipeline.wallimages import WallSet


def project_stages(project: Project, wall_set: WallSet, library: Library, *, params: DetectParams,
                   walls: Sequence[str] | None, cache: Path, classifier: Classifier | None,
                   finishes: FinishParams | None, unknowns: UnknownParams | None, floors: bool,
                   cluster: Connection | None, progress: Progress) -> tuple[DetectionRun, FloorRun | None]:
    """The detections of the project's walls (all, or `walls`), with its free-standing objects when every wall is
    run and the library has free-standing entries, and its floors' finish maps when every wall is run with
    `finishes` and `floors` (else None). The stages' seconds go into the run's `stage_seconds`, the floors'
    warnings into its `warnings`. Arguments as `detect`'s; `cluster` an open connection or None."""
    every_wall = walls is None

    def detected() -> DetectionRun:
        return detect(wall_set, library, params=params, walls=walls, progress=progress, cluster=cluster,
                      cache=cache, classifier=classifier, finishes=finishes, unknowns=unknowns,
                      tiles=project_store(project))  # the raw points near look-alikes

    def standing() -> FreeStandingRun | None:  # each piece of a storey a task where the workers are
        if not every_wall or not library.free_standing:
            return None
        return project_free_standing(project, wall_set, library, cluster=cluster, progress=progress)

    def floored() -> FloorRun | None:
        if not every_wall or finishes is None or not floors:
            return None
        return floor_finishes.project_floors(project, wall_set, cache, finishes, progress=progress, cluster=cluster)

    run, found, floor_run = side_by_side([detected, standing, floored], together=cluster is not None,
                                         progress=progress)
    if found is not None:
        run.detections.extend(found.detections)
        run.stage_seconds["free-standing"] = found.seconds
    if floor_run is not None:
        run.stage_seconds["floors"] = floor_run.seconds
        run.warnings.extend(floor_run.warnings)
    return run, floor_run
