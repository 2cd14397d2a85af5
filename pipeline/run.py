"""Orchestration of detection (DESIGN.md §3.5–3.7): per wall, depth and colour recognition, then consensus.

Progress is reported per wall and per stage; a wall that cannot be processed is skipped with a reason and
the others go on.
"""

from __future__ import annotations

import hashlib
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from pipeline.classify.decide import TypeDecision, decide_type
from pipeline.classify.model import load_model
from pipeline.colour import match_colour
from pipeline.consensus import Instance, consensus
from pipeline.depth import confirm_by_relief, depth_templates, match_depth, protrusion
from pipeline.geometry import WallFrame
from pipeline.library import Library, Template
from pipeline.models import Alternative, Detection, DetectionsFile, DetectParams
from pipeline.progress import Progress
from pipeline.rivals import rivals, settle
from pipeline.wallimages import WallImage, WallSet


@dataclass
class DetectionRun:
    detections: list[Detection]
    walls: list[WallImage]
    skipped: dict[str, str] = field(default_factory=dict)
    """Wall id → why it was not processed."""
    stage_seconds: dict[str, float] = field(default_factory=dict)

    def document(self, params: DetectParams, library: Library) -> DetectionsFile:
        return DetectionsFile(
            walls=[w.record.contract() for w in self.walls],
            detections=self.detections,
            parameters=params.model_dump(),
            library=str(library.folder),
            skipped_walls=self.skipped,
            openings={w.record.id: [o.model_dump() for o in w.record.openings] for w in self.walls},
        )


def detect(
    wall_set: WallSet,
    library: Library,
    *,
    params: DetectParams | None = None,
    walls: Sequence[str] | None = None,
    progress: Progress | None = None,
) -> DetectionRun:
    """Recognise the library's objects on the walls' orthoimages (steps 5–7 of DESIGN.md §3).

    Args:
        wall_set: the walls with their orthoimages, from `build_wall_images` or the project's cache.
        library: the object library; its templates are resampled to each wall's pixel size.
        params: recognition and consensus thresholds (default: the paper's).
        walls: ids of the walls to look at (default: all); unknown ids are reported in `skipped`.
        progress: told the wall being processed and the fraction done.

    Returns:
        The detections (world centres, wall frame `u`, `v` in metres, status `proposed`), the walls looked
        at, the walls skipped with the reason, and the seconds spent per stage.
    """
    params = params or DetectParams()
    chosen = [w for w in wall_set.images if walls is None or w.record.id in walls]
    run = DetectionRun([], chosen)
    if walls is not None:
        for missing in sorted(set(walls) - {w.record.id for w in wall_set.images}):
            run.skipped[missing] = "no such wall"
    for k, image in enumerate(chosen):
        if progress is not None:
            progress.update(f"detecting on {image.record.id}", k / max(len(chosen), 1))
        pixel_size_m = _pixel_size(image)
        templates = [t for t in library.templates(pixel_size_m) if _fits(t, image)]
        if not image.visible.any():
            run.skipped[image.record.id] = "no visible wall pixels"
            continue
        if not templates:
            run.skipped[image.record.id] = "every library template is larger than the wall"
            continue
        run.detections.extend(detect_on_wall(image, templates, params, pixel_size_m, run.stage_seconds))
    if progress is not None:
        progress.update("detection", 1.0)
    return run


def detect_on_wall(
    image: WallImage,
    templates: list[Template],
    params: DetectParams,
    pixel_size_m: float,
    seconds: dict[str, float] | None = None,
) -> list[Detection]:
    """Depth recognition, colour recognition confirmed by the relief, consensus, then each type decided.

    Args:
        image: one wall's orthoimage.
        templates: the library at `pixel_size_m`, each fitting inside the image.
        params: recognition and consensus thresholds.
        pixel_size_m: the orthoimage's pixel size, metres.
        seconds: stage name → seconds, added to (`depth`, `colour`, `consensus`, `typing`).

    Returns:
        The wall's detections, one per physical object, with calibrated scores and runner-up types.
    """
    sizes = {t.name: t.entry.size_mm for t in templates}
    return [_detection(image, instance, decision, sizes[decision.type], pixel_size_m)
            for instance, decision in typed_instances(image, templates, params, pixel_size_m, seconds)]


def typed_instances(
    image: WallImage,
    templates: list[Template],
    params: DetectParams,
    pixel_size_m: float,
    seconds: dict[str, float] | None = None,
) -> list[tuple[Instance, TypeDecision]]:
    """The wall's recognised objects (as consensus found them, pixels) and the type decided for each."""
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
    return clock("typing", lambda: [(i, decide_type(i, relief, depth, image.rgb, templates, model, params))
                                    for i in instances])


def _pixel_size(image: WallImage) -> float:
    return image.record.height / image.rgb.shape[0] if image.rgb.shape[0] else 0.005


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
