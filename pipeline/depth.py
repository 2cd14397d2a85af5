"""Depth recognition (paper §2.2; DESIGN.md §3.5).

Candidates: Canny is run on the protrusion image of the visible wall with a threshold that decreases from
`canny_start` to `canny_stop` of the strongest gradient; at each step the boxes of candidates already found
are blanked, and regions closed by the new edges become candidates. Boxes lying inside others are clustered
into the enclosing one. Each candidate is cross-correlated with every depth template at its known scale on
*gradient* images (so a plate's outline and relief count, not its absolute height) → ρ_D and position. We
add a check that the candidate's protrusion and footprint agree with the template's, so that a 25 mm deep
thermostat is not taken for a 9 mm socket.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import cv2
import numpy as np
from scipy import ndimage

from pipeline.library import Template
from pipeline.models import DetectParams
from pipeline.recognition import Box, Match, cluster_nested, crop, expand, placed

_TEMPLATE_PAD_PX = 5
"""Wall around a template, so its outline (the step from wall to object) is part of its gradient image."""
_MIN_PROTRUSION_MM = 3.0
"""A closed region whose highest point is below this is wall texture or noise, not an object."""
_MIN_BOX_PROTRUSION_MM = 5.0
"""A template that is only the box of its `size_mm` is searched in depth when it stands at least this proud:
a flatter box (a sign) is lost in the wall's noise and would only match noise."""
_MEDIAN_PX = 5
"""Median smoothing of the relief that candidates are cut from (kills single-pixel range noise)."""
_OUTLINE_PX = 6
"""What cutting candidates can add to a region's box beyond the object: mixed edge pixels and a plate's grazing
returns pulled in by the smoothing (`_MEDIAN_PX`): a 17 px plate's candidate is measured 2–6 px taller than its
template (seeds 101–105 and 59), whatever the plate's size."""


def protrusion(depth_mm: np.ndarray, visible: np.ndarray) -> np.ndarray:
    """Ĵ_D: protrusion of the visible wall in mm; 0 where not visible or behind the plane."""
    return np.where(visible & np.isfinite(depth_mm), np.clip(np.nan_to_num(depth_mm), 0, None), 0).astype(
        np.float32)


def depth_candidates(relief_mm: np.ndarray, params: DetectParams, pixel_size_m: float) -> list[Box]:
    """Candidate boxes from iteratively decreasing Canny thresholds."""
    scaled = np.clip(relief_mm / params.depth_scale_mm * 255.0, 0, 255).astype(np.uint8)
    smooth = cv2.medianBlur(scaled, _MEDIAN_PX)
    gx = cv2.Sobel(smooth, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(smooth, cv2.CV_32F, 0, 1, ksize=3)
    strongest = float(np.sqrt(gx**2 + gy**2).max())
    if strongest <= 0:
        return []
    smallest = params.min_region_mm / (pixel_size_m * 1000)
    largest = params.max_region_m / pixel_size_m
    blocked = np.zeros(relief_mm.shape, bool)
    found: list[Box] = []
    for threshold in np.geomspace(params.canny_start, params.canny_stop, params.canny_steps):
        high = threshold * strongest
        edges = cv2.Canny(smooth, 0.5 * high, high, L2gradient=True) > 0
        edges &= ~blocked
        closed = cv2.morphologyEx(edges.astype(np.uint8), cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8)) > 0
        regions = ndimage.binary_fill_holes(closed)
        labels, count = ndimage.label(regions)
        for index, slices in enumerate(ndimage.find_objects(labels), start=1):
            if slices is None:
                continue
            rows, cols = slices
            height, width = rows.stop - rows.start, cols.stop - cols.start
            if min(height, width) < smallest or max(height, width) > largest:
                continue
            inside = labels[slices] == index
            if inside.mean() < 0.3 or np.percentile(relief_mm[slices][inside], 95) < _MIN_PROTRUSION_MM:
                continue
            box = (cols.start, rows.start, cols.stop, rows.stop)
            found.append(box)
            blocked[rows, cols] = True
    return cluster_nested(found + _raised_regions(relief_mm, smallest, largest))


def _raised_regions(relief_mm: np.ndarray, smallest: float, largest: float) -> list[Box]:
    """We add: regions standing clearly proud of the wall, for where noise leaves Canny's outline open.

    The threshold is three times the wall's own depth noise (robustly estimated), and at least 3 mm.
    """
    smooth = cv2.medianBlur(relief_mm.astype(np.float32), _MEDIAN_PX)
    flat = smooth[(smooth > 0) & (smooth < 10)]
    noise = 1.4826 * float(np.median(flat)) if flat.size else 1.0  # relief is ≥ 0: its median is ~0.67 σ
    raised = cv2.morphologyEx((smooth > max(_MIN_PROTRUSION_MM, 3 * noise)).astype(np.uint8), cv2.MORPH_OPEN,
                              np.ones((3, 3), np.uint8))
    count, _, stats, _ = cv2.connectedComponentsWithStats(raised, connectivity=8)
    return [(int(x), int(y), int(x + w), int(y + h)) for x, y, w, h, _ in stats[1:count]
            if min(w, h) >= smallest and max(w, h) <= largest]


def gradient_image(depth_mm: np.ndarray, sigma_px: float) -> np.ndarray:
    """(H, W, 2) smoothed depth gradient (x, y): its direction tells a step up from a step down.

    Correlating the vector field, not its magnitude, and smoothing by a pixel or two makes the score
    tolerant to the ragged silhouettes that grazing rays and shadows give real objects.
    """
    smooth = cv2.GaussianBlur(depth_mm, (0, 0), sigma_px)
    return np.dstack([cv2.Sobel(smooth, cv2.CV_32F, 1, 0, ksize=3), cv2.Sobel(smooth, cv2.CV_32F, 0, 1, ksize=3)])


def match_depth(relief_mm: np.ndarray, templates: list[Template], params: DetectParams,
                pixel_size_m: float) -> list[Match]:
    """Depth candidates matched to every depth template; matches with ρ_D ≥ `min_rho_depth` that fit.

    Args:
        relief_mm: (H, W) float32 protrusion of the visible wall, mm (see `protrusion`).
        templates: depth templates at `pixel_size_m` (see `depth_templates`).
        params: Canny schedule, ρ_D threshold, footprint and protrusion tolerances.
        pixel_size_m: of the orthoimage, metres.

    Returns:
        Every (candidate, template) pair that correlates and protrudes as the template does; several
        templates may match one candidate (consensus decides).
    """
    candidates = depth_candidates(relief_mm, params, pixel_size_m)
    gradient = gradient_image(relief_mm, params.gradient_sigma_px)
    matches = []
    for template in templates:
        padded = np.pad(template.depth_mm, _TEMPLATE_PAD_PX)
        template_gradient = gradient_image(padded, params.gradient_sigma_px)
        height, width = template.shape
        target = float(np.percentile(template.depth_mm, 95))
        for candidate in candidates:
            if not _footprint_fits(candidate, template.shape, params.footprint_tolerance):
                continue
            region_box = expand(candidate, width // 2 + 6, height // 2 + 6, relief_mm.shape)
            region = crop(gradient, region_box)
            if region.shape[0] < padded.shape[0] or region.shape[1] < padded.shape[1]:
                continue
            scores = cv2.matchTemplate(region, template_gradient, cv2.TM_CCOEFF_NORMED)
            _, rho, _, (x, y) = cv2.minMaxLoc(scores)
            if not np.isfinite(rho) or rho < params.min_rho_depth:
                continue
            centre = (region_box[0] + x + _TEMPLATE_PAD_PX + width / 2,
                      region_box[1] + y + _TEMPLATE_PAD_PX + height / 2)
            box = placed(centre, template.shape)
            measured = float(np.percentile(crop(relief_mm, box), 95)) if crop(relief_mm, box).size else 0.0
            tolerance = max(params.protrusion_tolerance_mm, params.protrusion_tolerance * target)
            if abs(measured - target) > tolerance:
                continue
            matches.append(Match(template.name, "depth", box, centre, float(rho)))
    return matches


def depth_templates(templates: Sequence[Template]) -> list[Template]:
    """The templates worth searching in depth: drawn reliefs, and boxes standing clearly proud of the wall."""
    return [t for t in templates if not t.depth_is_box or t.protrusion_mm >= _MIN_BOX_PROTRUSION_MM]


def confirm_by_relief(matches: Sequence[Match], relief_mm: np.ndarray, valid: np.ndarray,
                      templates: Mapping[str, Template], params: DetectParams) -> list[Match]:
    """The `matches` (typically colour ones) where the wall protrudes as their template does.

    A poster with a picture of a socket is not a socket, and a 25 mm thermostat is not a 14 mm switch. Where
    depth was seen on less than half of a match's box there is not enough to judge and the match is kept.

    Args:
        matches: recognised places, each naming its template by `type`.
        relief_mm: (H, W) float32 protrusion of the visible wall, mm (see `protrusion`).
        valid: (H, W) bool, where depth was observed.
        templates: by name; must hold every match's `type`.
        params: `protrusion_tolerance_mm` and `protrusion_tolerance` bound the disagreement.

    Returns:
        The matches that agree, in their order.
    """
    return [m for m in matches if _relief_agrees(relief_mm, valid, m, templates[m.type], params)]


def _relief_agrees(relief_mm: np.ndarray, valid: np.ndarray, match: Match, template: Template,
                   params: DetectParams) -> bool:
    seen = crop(valid, match.box)
    if seen.size == 0 or seen.mean() < 0.5:
        return True
    measured = float(np.percentile(crop(relief_mm, match.box)[seen], 90))
    target = template.protrusion_mm
    return abs(measured - target) <= max(params.protrusion_tolerance_mm, params.protrusion_tolerance * target)


def _footprint_fits(candidate: Box, shape: tuple[int, int], tolerance: float) -> bool:
    """Not larger than the template by more than `tolerance` of it or the outline candidates are cut with
    (`_OUTLINE_PX`), whichever is more, and at least 40 % of it (part may be hidden).

    The larger of the two, not their sum: on a plate of 17 px the sum allowed 9 px (53 %), and a 120 mm box
    was taken for an 85 mm call point; on large templates the relative tolerance holds the outline already."""
    width, height = candidate[2] - candidate[0], candidate[3] - candidate[1]
    return all(0.4 * size <= found <= size + max(tolerance * size, _OUTLINE_PX)
               for found, size in ((width, shape[1]), (height, shape[0])))
