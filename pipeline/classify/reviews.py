"""Learning from the reviewers (issue 12): reviewed detections become training places of the classifier.

A confirmed detection is an example of its (final) type, a relabelled one of the type it was given, a
rejected one of "not an object"; each is described where it stands on its wall's orthoimage, at a few
one-pixel shifts (the recognisers place an object to a pixel or so), and the library-trained network is
refitted on its renderings plus these places (`learned.fit`). The reviews also say how far this project's
products stand above their catalogue drawing, per type (`level_offsets`): the relief cues then compare with
the products as installed. The records are plain, so the pipeline does not
depend on how the app keeps its journal.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from pipeline.classify.augment import NOT_AN_OBJECT
from pipeline.classify.descriptor import SIZE, describe_windows, window
from pipeline.classify.features import type_cues
from pipeline.classify.learned import Classifier, fit
from pipeline.depth import protrusion
from pipeline.errors import AsisError
from pipeline.library import Template
from pipeline.models import DetectParams
from pipeline.wallimages import WallImage

MIN_REVIEWED = 5
"""Fewer reviewed places than this teach nothing reliable: the library-trained classifier is kept."""
_SHIFTS_PX = ((0, 0), (-1, 0), (1, 0), (0, -1), (0, 1))
_MIN_LEVELS = 2
"""Reviewed examples of a type needed before its level offset is trusted."""


@dataclass(frozen=True)
class ReviewedPlace:
    """One reviewed detection, as the journal left it."""

    wall: str
    u_m: float
    v_m: float
    """Its centre in the wall frame, metres (after any move)."""
    label: str
    """The library type it is, or `NOT_AN_OBJECT` (rejected)."""
    footprint_type: str
    """The library type whose footprint is described there (its type, or the type it was proposed as)."""


class TooFewReviews(AsisError):
    """Not enough reviewed detections to learn from; the message says how many there are and are needed."""


def reviewed_descriptors(places: list[ReviewedPlace], walls: dict[str, WallImage], templates: list[Template],
                         classes: tuple[str, ...], *, pixel_size_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(n, SIZE) descriptors of the places that lie on `walls` and name known classes, at each shift, and
    their (n,) class indices."""
    shapes = {t.name: t.shape for t in templates}
    windows: dict[tuple[int, int], list[tuple[np.ndarray, np.ndarray]]] = {}
    labels: dict[tuple[int, int], list[int]] = {}
    depths = _visible_depths(walls, places)
    for place in places:
        image = walls.get(place.wall)
        if image is None or place.label not in classes or place.footprint_type not in shapes:
            continue
        shape = shapes[place.footprint_type]
        column = place.u_m / pixel_size_m
        row = image.rgb.shape[0] - place.v_m / pixel_size_m
        for dx, dy in _SHIFTS_PX:
            windows.setdefault(shape, []).append(window(image.rgb, depths[place.wall], (column + dx, row + dy), shape))
            labels.setdefault(shape, []).append(classes.index(place.label))
    if not windows:
        return np.zeros((0, SIZE), np.float32), np.zeros(0, np.int16)
    rows = [describe_windows(np.stack([rgb for rgb, _ in stack]), np.stack([depth for _, depth in stack]), shape,
                             pixel_size_m=pixel_size_m) for shape, stack in windows.items()]
    return np.concatenate(rows), np.array([k for shape in windows for k in labels[shape]], np.int16)


def learn_from_reviews(library_trained: Classifier, places: list[ReviewedPlace], walls: dict[str, WallImage],
                       templates: list[Template], *, pixel_size_m: float) -> Classifier:
    """The classifier refitted on its library renderings plus the reviewed places.

    Args:
        library_trained: the classifier trained from the library alone (its training set is reused).
        places: the reviewed detections.
        walls: wall id → orthoimage, for the places' walls.
        templates: the library at `pixel_size_m`.
        pixel_size_m: metres per pixel of the orthoimages.

    Raises `TooFewReviews` when fewer than `MIN_REVIEWED` places can be used.
    """
    usable = [p for p in places if p.wall in walls and p.label in library_trained.classes]
    if len(usable) < MIN_REVIEWED:
        raise TooFewReviews(f"only {len(usable)} reviewed detection{'s' * (len(usable) != 1)} to learn from "
                            f"(at least {MIN_REVIEWED} are needed): kept the library-trained classifier")
    x, y = reviewed_descriptors(usable, walls, templates, library_trained.classes, pixel_size_m=pixel_size_m)
    learned = fit(library_trained.train_x, library_trained.train_y, library_trained.classes,
                  library_trained.library_key, reviewed_x=x, reviewed_y=y, reviewed=len(usable))
    return dataclasses.replace(learned, level_offsets_mm=level_offsets(usable, walls, templates,
                                                                       pixel_size_m=pixel_size_m))


def level_offsets(places: list[ReviewedPlace], walls: dict[str, WallImage], templates: list[Template], *,
                  pixel_size_m: float) -> tuple[tuple[str, float], ...]:
    """Per type with a drawn relief and at least `_MIN_LEVELS` reviewed examples: the median of how far they
    stand above the drawing (the relief cues' `level_mm`, measured where the template fits best)."""
    by_name = {t.name: t for t in templates if not t.depth_is_box}
    levels: dict[str, list[float]] = {}
    depths = _visible_depths(walls, places)
    reliefs = {wall: protrusion(walls[wall].depth_mm, walls[wall].visible) for wall in depths}
    for place in places:
        image, template = walls.get(place.wall), by_name.get(place.label)
        if image is None or template is None:
            continue
        centre = (place.u_m / pixel_size_m, image.rgb.shape[0] - place.v_m / pixel_size_m)
        cues = type_cues(reliefs[place.wall], depths[place.wall], centre, template,
                         sigma_px=DetectParams().gradient_sigma_px)
        if cues is not None and cues.level_z != 0.0:
            levels.setdefault(place.label, []).append(cues.level_mm)
    return tuple((kind, round(float(np.median(values)), 3)) for kind, values in sorted(levels.items())
                 if len(values) >= _MIN_LEVELS)


def _visible_depths(walls: dict[str, WallImage], places: list[ReviewedPlace]) -> dict[str, np.ndarray]:
    """Per wall with a reviewed place: its depth where the wall is visible, NaN elsewhere (as recognition)."""
    return {wall: np.where(walls[wall].visible, walls[wall].depth_mm, np.nan).astype(np.float32)
            for wall in {p.wall for p in places} if wall in walls}


def reviewed_label(status: str, final_type: str, proposed_type: str) -> str | None:
    """What a reviewed element teaches: its type when confirmed or relabelled, "not an object" when rejected,
    nothing when it is still an untouched proposal."""
    if status == "rejected":
        return NOT_AN_OBJECT
    if status == "confirmed" or final_type != proposed_type:
        return final_type
    return None
