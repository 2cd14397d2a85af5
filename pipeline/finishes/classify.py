"""A wall's finish map: every 4 × 4-pixel window classified, the probabilities fused over neighbouring windows,
then connected regions of one finish (the semantic-mapping seed's classification "then fused", here over the
cells of the orthoimage, which already fuses every station that saw the wall).

Fusion is a normalised box filter of the class probabilities over the cells whose surface was seen; cells hidden
behind a component or seen too sparsely take their neighbours' finish, so a region runs on behind a socket.
Regions smaller than `min_region_m2` join the finish that surrounds them most.
"""

from __future__ import annotations

import cv2
import numpy as np

from pipeline.finishes.features import Describe, block_to, cell_features, grid_shape, surface_pixels
from pipeline.finishes.model import FinishClassifier, load_classifier
from pipeline.finishes.record import FinishMap, FinishRegion
from pipeline.models import FinishParams
from pipeline.openings import opening_mask
from pipeline.wallimages import WallImage

_WIDE = 5
"""Cells out of reach of the fusion window look this many times farther for a finish."""


def classify_finishes(
    image: WallImage,
    *,
    pixel_size_m: float,
    params: FinishParams | None = None,
    classifier: FinishClassifier | None = None,
) -> FinishMap:
    """The finish map of one wall.

    Args:
        image: the wall's orthoimage (`rgb` normalised colour, `depth_mm`, `valid`, `visible`).
        pixel_size_m: the orthoimage's pixel edge, metres.
        params: window size, fusion and region thresholds (default `FinishParams()`).
        classifier: the forest (default: fitted on the stored training cells, `load_classifier`).

    Returns:
        Region labels per cell of `cell_px` × `cell_px` pixels (0 on openings and far from any wall seen), each region
        with its finish, mean probability and area.
    """
    params = params or FinishParams()
    classifier = classifier or load_classifier(params.trees)
    surface = surface_pixels(image.valid, image.visible, image.depth_mm)
    openings = opening_mask(image.record.openings, image.visible.shape, pixel_size_m)
    labels, regions = classify_cells(image.rgb, surface, image.depth_mm, _wall_cells(openings, params.cell_px),
                                     pixel_size_m=pixel_size_m, params=params, classifier=classifier)
    return FinishMap(image.record.id, params.cell_px * pixel_size_m, image.rgb.shape[0] * pixel_size_m, labels,
                     regions, classifier.palette)


def classify_cells(
    rgb: np.ndarray,
    surface: np.ndarray,
    depth_mm: np.ndarray,
    area: np.ndarray,
    *,
    pixel_size_m: float,
    params: FinishParams,
    classifier: FinishClassifier,
    describe: Describe = cell_features,
) -> tuple[np.ndarray, tuple[FinishRegion, ...]]:
    """Regions of one finish over the cells of an orthoimage (a wall's, or a floor's seen from above).

    Args:
        rgb: (H, W, 3) uint8 normalised colour.
        surface: (H, W) bool pixels of the surface itself, seen.
        depth_mm: (H, W) float32 distance from the plane, NaN unseen.
        area: (h, w) bool cells that belong to the surface (seen or not; a wall's cells off its openings).
        pixel_size_m: the orthoimage's pixel edge, metres.
        params: window size, fusion and region thresholds.
        classifier: the forest; its palette names the regions' finishes.
        describe: the cell descriptors the forest was taught on (`cell_features`; a floor's add wider context).

    Returns:
        (h, w) int32 region id per cell (0 off `area` and far from any cell seen) and the regions.
    """
    features, count = describe(rgb, surface, depth_mm, cell_px=params.cell_px)
    probabilities, seen = cell_probabilities(features, count, params=params, classifier=classifier)
    return cell_regions(probabilities, seen, area, cell_m=params.cell_px * pixel_size_m, params=params,
                        palette=classifier.palette)


def cell_probabilities(features: np.ndarray, count: np.ndarray, *, params: FinishParams,
                       classifier: FinishClassifier, first: tuple[int, int] = (0, 0)
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Cells → class probabilities: the forest on every `predict_stride`-th cell seen well enough.

    Args:
        features: (h, w, F) the cells' descriptors; count: (h, w) their surface pixels seen.
        params: the stride and the pixels a cell needs seen.
        classifier: the forest.
        first: (row, col) of cell (0, 0) in the whole image's grid, when these cells are a piece of it: the stride
            counts from the whole image's first cell, so that the pieces classify the cells the whole would.

    Returns (h, w, K) float32 probabilities (0 on cells not classified) and (h, w) bool the cells classified.
    """
    seen = classified_cells(count, params=params, first=first)
    probabilities = np.zeros((*seen.shape, len(classifier.palette)), np.float32)
    probabilities[seen] = classifier.probabilities(features[seen])
    return probabilities, seen


def classified_cells(count: np.ndarray, *, params: FinishParams, first: tuple[int, int] = (0, 0)) -> np.ndarray:
    """(h, w) bool the cells `cell_probabilities` classifies: seen well enough, on the stride counted from the
    whole image's first cell (`first`, as there); a floor's piece keeps only their descriptors between passes."""
    stride = params.predict_stride
    rows = (np.arange(count.shape[0]) + first[0]) % stride == 0
    cols = (np.arange(count.shape[1]) + first[1]) % stride == 0
    return (count >= params.min_seen_px) & rows[:, None] & cols[None, :]


def cell_regions(probabilities: np.ndarray, seen: np.ndarray, area: np.ndarray, *, cell_m: float,
                 params: FinishParams, palette: tuple[str, ...]) -> tuple[np.ndarray, tuple[FinishRegion, ...]]:
    """Probabilities → regions: fused over neighbouring cells classified (`seen`), each cell of `area` given its
    best finish, small regions absorbed, then connected regions. Works on the whole image's cells at once (a
    storey's floor classified piece by piece is fused here whole), cheap beside the descriptors.

    Returns (h, w) int32 region id per cell (0 off `area` and far from any cell seen) and the regions.
    """
    fused, support = _fuse(probabilities, seen, params.smoothing_cells)
    classes = np.where(area & (support > 0), fused.argmax(axis=-1) + 1, 0).astype(np.uint8)
    classes = _absorb_small(classes, max(1, int(round(params.min_region_m2 / cell_m**2))), len(palette))
    return _regions(classes, fused, cell_m, palette)


def _wall_cells(openings: np.ndarray, cell_px: int) -> np.ndarray:
    """(h, w) cells at most half of whose pixels lie in an opening (door, window): the wall's own area, seen
    or not (a sparse scan leaves most pixels of a wall empty; its cells still have a finish)."""
    h, w = grid_shape(openings.shape, cell_px)
    if h == 0 or w == 0:
        return np.zeros((h, w), bool)
    # INTER_AREA's mean of 0s and 1s is exact in float32 (a count over a power of two), ~10× a numpy reshape-mean
    return block_to(openings[: h * cell_px, : w * cell_px].astype(np.float32), h, w) <= 0.5


def _fuse(probabilities: np.ndarray, seen: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
    """Probabilities averaged over the seen cells of a size × size window (a window `_WIDE` times larger where
    none is seen), and the support (seen cells) behind each."""
    weight = seen.astype(np.float32)

    def box(x: np.ndarray, k: int) -> np.ndarray:
        return cv2.boxFilter(x, -1, (k, k), normalize=False, borderType=cv2.BORDER_CONSTANT)

    near, wide = size, size * _WIDE
    support = box(weight, near)
    far_support = box(weight, wide)
    fused = np.empty_like(probabilities)
    for k in range(probabilities.shape[-1]):
        channel = probabilities[..., k] * weight
        close = box(channel, near) / np.maximum(support, 1e-6)
        far = box(channel, wide) / np.maximum(far_support, 1e-6)
        fused[..., k] = np.where(support > 0, close, far)
    return fused, np.maximum(support, far_support)


def _absorb_small(classes: np.ndarray, min_cells: int, kinds: int) -> np.ndarray:
    """Each connected region smaller than `min_cells` takes the finish most common on its rim."""
    out = classes.copy()
    kernel = np.ones((3, 3), np.uint8)
    for finish in range(1, kinds + 1):
        mask = classes == finish
        if not mask.any():  # most walls show two or three finishes; labelling an empty grid costs as much
            continue
        count, components, stats, _ = cv2.connectedComponentsWithStats(mask.view(np.uint8), connectivity=4)
        for label in np.flatnonzero(stats[:, cv2.CC_STAT_AREA] < min_cells):
            if label == 0:
                continue
            x, y, w, h = stats[label, :4]
            y0, x0 = max(y - 1, 0), max(x - 1, 0)
            window = (slice(y0, y + h + 1), slice(x0, x + w + 1))
            mine = components[window] == label
            rim = cv2.dilate(mine.astype(np.uint8), kernel).astype(bool) & ~mine
            around = out[window][rim]
            around = around[(around != 0) & (around != finish)]
            if around.size:
                out[window][mine] = np.bincount(around).argmax()
    return out


def _regions(classes: np.ndarray, fused: np.ndarray, cell_m: float, palette: tuple[str, ...]
             ) -> tuple[np.ndarray, tuple[FinishRegion, ...]]:
    """Connected regions of one finish, numbered from 1 in finish order then scan order."""
    labels = np.zeros(classes.shape, np.int32)
    regions: list[FinishRegion] = []
    for finish in range(1, len(palette) + 1):
        mask = classes == finish
        if not mask.any():
            continue
        count, components, stats, _ = cv2.connectedComponentsWithStats(mask.view(np.uint8), connectivity=4)
        base = len(regions)
        inside = components > 0
        labels[inside] = components[inside] + base
        confidence = np.bincount(components[inside], weights=fused[..., finish - 1][inside], minlength=count)
        for label in range(1, count):
            area = int(stats[label, cv2.CC_STAT_AREA])
            regions.append(FinishRegion(id=base + label, finish=palette[finish - 1],
                                        confidence=round(float(np.clip(confidence[label] / area, 0, 1)), 4),
                                        area_m2=round(area * cell_m**2, 4)))
    return labels, tuple(regions)
