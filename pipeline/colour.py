"""Colour recognition (paper §2.3; DESIGN.md §3.6).

The visible wall's own colour is removed (pixels close to the local wall colour, a median over ~0.8 m, so a
band of tiles is background too), the rest binarised, and compact regions kept as candidates. Each region
is matched to each colour template by local features: SIFT rather than the paper's SURF (patented, absent
from opencv-python-headless) because it is the most repeatable free detector on the small, flat, printed
fronts of signs — AKAZE finds too few keypoints on 30 px templates. Both sides are upsampled 4× first, at
the same factor, so the known scale is kept; matches pass Lowe's ratio test and a RANSAC similarity whose
scale must be near 1 and rotation near 0 (objects hang upright at known size). ρ_C is then the normalised
cross-correlation of the template with the region at the pose the features found, in [0, 1]. Templates too
plain for features (fewer than `_MIN_KEYPOINTS`, e.g. a white switch) are scored by that correlation alone,
searched over the region at known scale.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import cv2
import numpy as np
from scipy import ndimage

from pipeline.library import Template
from pipeline.models import DetectParams
from pipeline.recognition import Box, Match, crop, expand, placed

_UPSAMPLE = 4
_MIN_KEYPOINTS = 8
_MIN_INLIERS = 4
_BACKGROUND_WINDOW_M = 0.8
_MATERIAL_AREA_M2 = 0.25
"""A colour covering this much of a wall is one of its materials, not an object."""


def colour_regions(rgb: np.ndarray, visible: np.ndarray, params: DetectParams, pixel_size_m: float) -> list[Box]:
    """Boxes of compact regions whose colour differs from the surrounding wall."""
    if not visible.any():
        return []
    return _regions(visible_wall(rgb, visible), visible, params, pixel_size_m)


def _regions(image: np.ndarray, visible: np.ndarray, params: DetectParams, pixel_size_m: float) -> list[Box]:
    """`colour_regions` of `image` = `visible_wall(rgb, visible)`."""
    factor = 4
    height, width = visible.shape
    small = cv2.resize(image, (max(1, width // factor), max(1, height // factor)), interpolation=cv2.INTER_AREA)
    window = max(3, int(_BACKGROUND_WINDOW_M / (pixel_size_m * factor)) | 1)
    background = cv2.resize(cv2.medianBlur(small, min(window, 255)), (width, height),
                            interpolation=cv2.INTER_LINEAR)
    distance = np.linalg.norm(image.astype(np.float32) - background.astype(np.float32), axis=-1)
    material = _wall_materials(image, visible, int(_MATERIAL_AREA_M2 / pixel_size_m**2))
    foreground = (visible & (distance > params.wall_colour_distance) & ~material).astype(np.uint8)
    foreground = cv2.morphologyEx(foreground, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    # close gaps of ~5 cm: a white plate on a pale wall shows only as its darker parts, which must join up
    foreground = cv2.morphologyEx(foreground, cv2.MORPH_CLOSE, np.ones((11, 11), np.uint8))
    count, _, stats, _ = cv2.connectedComponentsWithStats(foreground, connectivity=8)
    smallest = params.min_region_mm / (pixel_size_m * 1000)
    largest = params.max_region_m / pixel_size_m
    boxes = []
    for x, y, w, h, area in stats[1:count]:
        if min(w, h) >= smallest * 0.5 and max(w, h) <= largest and area >= 0.25 * w * h:
            boxes.append((int(x), int(y), int(x + w), int(y + h)))
    return boxes


def visible_wall(rgb: np.ndarray, visible: np.ndarray) -> np.ndarray:
    """Ĵ_C: `rgb` where the wall is visible, its median colour elsewhere. What was not seen (an opening, the
    shadow behind a protruding object: no points, so black in the raster) is no colour an object shows, and a
    template must not correlate with its edge."""
    if not visible.any():
        return rgb
    fill = np.median(rgb[visible], axis=0).astype(np.uint8)
    return np.where(visible[..., None], rgb, fill).astype(np.uint8)


def _wall_materials(image: np.ndarray, visible: np.ndarray, min_area_px: int) -> np.ndarray:
    """Pixels of a colour that covers a large part of the wall (paint, a band of tiles): background.

    Colours are binned 8 levels a channel; a bin (with its neighbours) covering `min_area_px` is a material.
    """
    bins = (image // 32).astype(np.int32)
    index = (bins[..., 0] * 8 + bins[..., 1]) * 8 + bins[..., 2]
    counts = np.bincount(index[visible], minlength=512).reshape(8, 8, 8)
    common = counts >= min_area_px
    grown = ndimage.binary_dilation(common, np.ones((3, 3, 3), bool)) if common.any() else common
    return grown.reshape(-1)[index]


@functools.lru_cache(maxsize=1)
def _sift() -> cv2.SIFT:
    return cv2.SIFT.create()


Features = tuple[Sequence[cv2.KeyPoint], np.ndarray | None]
"""SIFT keypoints and their (N, 128) float32 descriptors (None when there are none)."""


def _features(image: np.ndarray) -> Features:
    big = cv2.resize(image, None, fx=_UPSAMPLE, fy=_UPSAMPLE, interpolation=cv2.INTER_CUBIC)
    points, descriptors = _sift().detectAndCompute(cv2.cvtColor(big, cv2.COLOR_RGB2GRAY), None)
    return points, None if descriptors is None else np.asarray(descriptors)


def match_colour(rgb: np.ndarray, visible: np.ndarray, templates: list[Template], params: DetectParams,
                 pixel_size_m: float, extra_regions: Sequence[Box] = ()) -> list[Match]:
    """Colour regions matched to every colour template; matches with ρ_C ≥ `min_rho_colour`.

    Args:
        rgb: (H, W, 3) uint8 normalised orthoimage.
        visible: (H, W) bool, the visible wall area.
        templates: at `pixel_size_m`; those without a colour image are skipped.
        params: region and ρ_C thresholds.
        pixel_size_m: of the orthoimage, metres.
        extra_regions: boxes (pixels) where depth recognised something, looked at in colour too: a white
            switch on a white wall barely differs from it, yet its front tells a 1-gang from a 3-gang switch.

    Returns:
        The colour matches, not yet confirmed by the relief (see `depth.confirm_by_relief`).
    """
    seen = visible_wall(rgb, visible)
    regions = _regions(seen, visible, params, pixel_size_m) if visible.any() else []
    regions += [box for box in dict.fromkeys(extra_regions) if box not in regions]
    colours = {t.name: t.colour for t in templates if t.colour is not None}
    usable = [t for t in templates if t.name in colours]
    template_features = {name: _features(colour) for name, colour in colours.items()}
    matcher = cv2.BFMatcher(cv2.NORM_L2)
    matches = []
    for region in regions:
        for template in usable:
            if not _region_fits(region, template.shape, params.footprint_tolerance):
                continue
            height, width = template.shape
            area = expand(region, width // 2 + 6, height // 2 + 6, rgb.shape[:2])
            patch = crop(seen, area)
            if patch.shape[0] < height or patch.shape[1] < width:
                continue
            offset = _pose(template_features[template.name], _features(patch), matcher, params.ratio_test)
            rho, corner = _correlate(patch, colours[template.name], offset)
            if rho < params.min_rho_colour:
                continue
            centre = (area[0] + corner[0] + width / 2, area[1] + corner[1] + height / 2)
            matches.append(Match(template.name, "colour", placed(centre, template.shape), centre, rho))
    return matches


def _pose(template: Features, region: Features,
          matcher: cv2.BFMatcher, ratio: float) -> tuple[float, float] | None:
    """Where the template's top-left corner falls in the region (pixels), if the features agree on it."""
    (t_points, t_desc), (r_points, r_desc) = template, region
    if t_desc is None or r_desc is None or len(t_points) < _MIN_KEYPOINTS or len(r_points) < 2:
        return None
    pairs = matcher.knnMatch(t_desc, r_desc, k=2)
    good = [p[0] for p in pairs if len(p) == 2 and p[0].distance < ratio * p[1].distance]
    if len(good) < _MIN_INLIERS:
        return None
    source = np.array([t_points[m.queryIdx].pt for m in good], np.float32)
    target = np.array([r_points[m.trainIdx].pt for m in good], np.float32)
    transform, inliers = cv2.estimateAffinePartial2D(source, target, method=cv2.RANSAC,
                                                     ransacReprojThreshold=3.0 * _UPSAMPLE)
    if transform is None or int(inliers.sum()) < _MIN_INLIERS:
        return None
    scale = float(np.hypot(transform[0, 0], transform[1, 0]))
    angle = float(np.degrees(np.arctan2(transform[1, 0], transform[0, 0])))
    if not (0.8 <= scale <= 1.25 and abs(angle) <= 15.0):
        return None  # features that agree only at another size or tilt are not this object
    return float(transform[0, 2]) / _UPSAMPLE, float(transform[1, 2]) / _UPSAMPLE


def _correlate(patch: np.ndarray, template: np.ndarray, offset: tuple[float, float] | None
               ) -> tuple[float, tuple[int, int]]:
    """NCC of the template over the patch (near `offset` when the features gave one): best score, corner."""
    scores = cv2.matchTemplate(patch.astype(np.float32), template.astype(np.float32), cv2.TM_CCOEFF_NORMED)
    scores = np.nan_to_num(scores, nan=0.0)
    if offset is not None:
        x, y = int(round(offset[0])), int(round(offset[1]))
        window = np.full_like(scores, -1.0)
        y0, x0 = max(0, y - 3), max(0, x - 3)
        window[y0 : y + 4, x0 : x + 4] = scores[y0 : y + 4, x0 : x + 4]
        if window.max() > -1.0:
            scores = window
    _, best, _, (x, y) = cv2.minMaxLoc(scores)
    return float(np.clip(best, 0.0, 1.0)), (x, y)


def _region_fits(region: Box, shape: tuple[int, int], tolerance: float) -> bool:
    """The region may hold the object (and some of what touches it), or show a part of it."""
    width, height = region[2] - region[0], region[3] - region[1]
    return all(0.4 * size <= found <= 1.6 * size + max(3, tolerance * size)
               for found, size in ((width, shape[1]), (height, shape[0])))
