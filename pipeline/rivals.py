"""Telling apart library objects that only differ in detail (a 1-gang and a 3-gang switch on one plate).

Their templates correlate with a scanned front almost equally, since the plate outline dominates both. Between
two such rivals the decision is the sign of the correlation of the scanned front with the *difference* of
the two templates: a linear discriminant that looks only at the detail that differs.
"""

from __future__ import annotations

import cv2
import numpy as np

from pipeline.consensus import Instance
from pipeline.library import Template
from pipeline.recognition import crop, placed

_SIMILAR = 0.6
"""Templates of equal size correlating at least this much (in colour and in depth) are rivals."""


def rivals(templates: list[Template]) -> dict[str, list[Template]]:
    """For each template, the others of the same size that look alike in colour and in depth."""
    found: dict[str, list[Template]] = {t.name: [] for t in templates}
    for a in templates:
        for b in templates:
            if a is b or a.shape != b.shape or a.colour is None or b.colour is None:
                continue
            if _ncc(a.colour, b.colour) >= _SIMILAR and _ncc(a.depth_mm, b.depth_mm) >= _SIMILAR:
                found[a.name].append(b)
    return found


def settle(instance: Instance, rgb: np.ndarray, by_name: dict[str, Template],
           alike: dict[str, list[Template]]) -> Instance:
    """The instance relabelled to the rival whose distinguishing detail the scanned front shows, if any."""
    current = by_name[instance.type]
    if not alike.get(instance.type) or current.colour is None:
        return instance
    front = _aligned_front(rgb, instance.centre, current)
    if front is None:
        return instance
    best = current
    for rival in alike[instance.type]:
        assert rival.colour is not None and best.colour is not None  # `rivals` pairs colour templates only
        difference = _soft(rival.colour) - _soft(best.colour)
        if float(np.sum((front - front.mean()) * (difference - difference.mean()))) > 0:
            best = rival
    if best is current:
        return instance
    return Instance(best.name, instance.centre, instance.box, instance.rho_depth, instance.rho_colour,
                    instance.alpha)


def _soft(image: np.ndarray) -> np.ndarray:
    """Grey, slightly blurred: sub-pixel misalignment of small details must not decide."""
    grey = cv2.cvtColor(image.astype(np.uint8), cv2.COLOR_RGB2GRAY).astype(np.float32)
    return cv2.GaussianBlur(grey, (0, 0), 0.8)


def _aligned_front(rgb: np.ndarray, centre: tuple[float, float], template: Template) -> np.ndarray | None:
    """The scanned front under the template, shifted by up to 2 px to where it correlates best."""
    assert template.colour is not None  # `settle` aligns colour templates only
    height, width = template.shape
    box = placed(centre, template.shape)
    area = (box[0] - 2, box[1] - 2, box[2] + 2, box[3] + 2)
    if area[0] < 0 or area[1] < 0 or area[2] > rgb.shape[1] or area[3] > rgb.shape[0]:
        return None
    patch = _soft(crop(rgb, area))
    scores = cv2.matchTemplate(patch, _soft(template.colour), cv2.TM_CCOEFF_NORMED)
    _, _, _, (x, y) = cv2.minMaxLoc(np.nan_to_num(scores))
    return patch[y : y + height, x : x + width]


def _ncc(a: np.ndarray, b: np.ndarray) -> float:
    score = cv2.matchTemplate(a.astype(np.float32), b.astype(np.float32), cv2.TM_CCOEFF_NORMED)
    return float(np.nan_to_num(score.max(), nan=1.0))
