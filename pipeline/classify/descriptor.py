"""A fixed-length descriptor of one place of a wall image, for the learned type classifier (issue 12).

As in the semantic-mapping systems DESIGN.md §3.9 cites, three parts are concatenated: a *relief* descriptor
in millimetres (levels of the face and a coarse grid of it: a socket and a switch of one outline differ by a
few mm of level and by their recesses or rockers), a *colour* descriptor made independent of the scan's
exposure and white balance (the face against the wall ring around it, a saturation-weighted hue histogram),
and a *local-feature* descriptor of the grey front (gradient-orientation histograms on a grid, the building
block of SIFT and HOG, and a standardised coarse grey grid). The window is the footprint of the type the
recognisers proposed, so the same function describes a template's rendering and a scanned candidate.
"""

from __future__ import annotations

import cv2
import numpy as np

from pipeline.recognition import Box, placed

_RIM_PX = 2
"""The footprint's rim left out of the face: bevels and grazing returns."""
_RING_PX = 5
"""Width of the wall ring around the footprint that the face is compared with."""
_RELIEF_GRID = 6
_GREY_GRID = 6
_CELLS = 3
_ORIENTATIONS = 8
_GREY_PX = 24
"""Side of the resampled grey front the gradient histograms are taken on."""
_QUANTILES = (10, 25, 50, 75, 90)

SIZE = 2 + len(_QUANTILES) + 4 + _RELIEF_GRID**2 + 3 + 2 + 6 + 1 + 4 + _CELLS**2 * _ORIENTATIONS + _GREY_GRID**2
"""Length of a descriptor."""


def describe(rgb: np.ndarray, depth_mm: np.ndarray, centre: tuple[float, float], shape: tuple[int, int], *,
             pixel_size_m: float) -> np.ndarray:
    """The descriptor of the footprint of `shape` centred at `centre`.

    Args:
        rgb: (H, W, 3) uint8 colour (normalised orthoimage, or a rendering).
        depth_mm: (H, W) float32 signed depth from the wall plane, mm, NaN where not seen or not wall.
        centre: (column, row) of the footprint's centre, pixels, fractional.
        shape: (h, w) of the footprint, pixels.
        pixel_size_m: metres per pixel (the size part is in mm, so walls of another pixel size compare).

    Returns a (SIZE,) float32 vector; parts of the window outside the image count as not seen.
    """
    inner = placed(centre, shape)
    outer = (inner[0] - _RING_PX, inner[1] - _RING_PX, inner[2] + _RING_PX, inner[3] + _RING_PX)
    depth = _window(depth_mm.astype(np.float32), outer, np.nan)
    colour = _window(rgb, outer, 0).astype(np.float32)
    seen = np.isfinite(depth)
    ring = seen.copy()
    ring[_RING_PX:-_RING_PX, _RING_PX:-_RING_PX] = False
    face = np.zeros_like(seen)
    face[_RING_PX + _RIM_PX : -_RING_PX - _RIM_PX, _RING_PX + _RIM_PX : -_RING_PX - _RIM_PX] = True
    front = colour[_RING_PX:-_RING_PX, _RING_PX:-_RING_PX]
    size = np.array([shape[1], shape[0]], np.float32) * pixel_size_m * 10  # decimetres: near 1 for a plate
    parts = [size, _relief(depth, seen, face, ring), _colour(colour, face, ring), _gradients(front),
             _grey_grid(front)]
    return np.concatenate(parts).astype(np.float32)


def _window(image: np.ndarray, box: Box, fill: float) -> np.ndarray:
    """`image` inside `box`, padded with `fill` where the box leaves it."""
    height, width = image.shape[:2]
    shape = (box[3] - box[1], box[2] - box[0]) + image.shape[2:]
    out = np.full(shape, fill, image.dtype)
    x0, y0, x1, y1 = max(box[0], 0), max(box[1], 0), min(box[2], width), min(box[3], height)
    if x1 > x0 and y1 > y0:
        out[y0 - box[1] : y1 - box[1], x0 - box[0] : x1 - box[0]] = image[y0:y1, x0:x1]
    return out


def _relief(depth: np.ndarray, seen: np.ndarray, face: np.ndarray, ring: np.ndarray) -> np.ndarray:
    """Face levels (quantiles, mm from the wall plane, as templates give them: the plane fitted to the whole
    wall is a steadier reference than a ring that may catch the object's own edge), spread, share seen, the
    ring's level and noise, and a coarse relief grid."""
    wall = float(np.median(depth[ring])) if ring.sum() >= 10 else 0.0
    noise = 1.4826 * float(np.median(np.abs(depth[ring] - wall))) if ring.sum() >= 10 else 1.0
    values = depth[face & seen]
    if values.size < 10:
        return np.zeros(len(_QUANTILES) + 4 + _RELIEF_GRID**2, np.float32)
    levels = np.percentile(values, _QUANTILES)
    filled = np.where(seen, depth, float(levels[2]))[_RING_PX:-_RING_PX, _RING_PX:-_RING_PX]
    grid = cv2.resize(filled, (_RELIEF_GRID, _RELIEF_GRID), interpolation=cv2.INTER_AREA)
    share_seen = float((face & seen).sum() / max(face.sum(), 1))
    stats = [float(values.std()), share_seen, noise, wall]
    return np.concatenate([levels, stats, grid.ravel()]).astype(np.float32)


def _colour(colour: np.ndarray, face: np.ndarray, ring: np.ndarray) -> np.ndarray:
    """Face colour over ring colour (exposure and white balance cancel), chromaticity, hue histogram weighted by
    saturation, share of saturated pixels, and value histogram against the ring's value."""
    pixels = colour[face]
    wall = colour[ring].mean(axis=0) if ring.sum() >= 10 else np.full(3, 200.0, np.float32)
    mean = pixels.mean(axis=0)
    ratio = mean / np.maximum(wall, 1.0)
    chroma = mean[:2] / max(float(mean.sum()), 1.0)
    hsv = cv2.cvtColor(np.clip(pixels[None], 0, 255).astype(np.uint8), cv2.COLOR_RGB2HSV)[0].astype(np.float32)
    saturation = hsv[:, 1] / 255.0
    hue_bins = np.minimum((hsv[:, 0] / 180.0 * 6).astype(int), 5)
    hue = np.bincount(hue_bins, weights=saturation, minlength=6) / len(pixels)
    saturated = float(np.mean(saturation > 0.3))
    relative_value = hsv[:, 2] / max(float(cv2.cvtColor(wall[None, None].astype(np.uint8), cv2.COLOR_RGB2HSV)
                                            [0, 0, 2]), 1.0)
    value = np.histogram(np.clip(relative_value, 0, 1.999), bins=4, range=(0, 2))[0] / len(pixels)
    return np.concatenate([ratio, chroma, hue, [saturated], value]).astype(np.float32)


def _grey(front: np.ndarray) -> np.ndarray:
    grey = cv2.cvtColor(np.clip(front, 0, 255).astype(np.uint8), cv2.COLOR_RGB2GRAY).astype(np.float32)
    small = cv2.resize(grey, (_GREY_PX, _GREY_PX), interpolation=cv2.INTER_AREA)
    return (small - small.mean()) / max(float(small.std()), 2.0)


def _gradients(front: np.ndarray) -> np.ndarray:
    """Unsigned gradient-orientation histograms on a 3 × 3 grid of cells, L2-normalised over the window."""
    grey = _grey(front)
    gx = cv2.Sobel(grey, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(grey, cv2.CV_32F, 0, 1, ksize=3)
    magnitude = np.hypot(gx, gy)
    orientation = np.minimum((np.mod(np.arctan2(gy, gx), np.pi) / np.pi * _ORIENTATIONS).astype(int),
                             _ORIENTATIONS - 1)
    cell = (np.arange(_GREY_PX) * _CELLS // _GREY_PX)
    index = (cell[:, None] * _CELLS + cell[None, :]) * _ORIENTATIONS + orientation
    histogram = np.bincount(index.ravel(), weights=magnitude.ravel(), minlength=_CELLS**2 * _ORIENTATIONS)
    return (histogram / max(float(np.linalg.norm(histogram)), 1e-3)).astype(np.float32)


def _grey_grid(front: np.ndarray) -> np.ndarray:
    return cv2.resize(_grey(front), (_GREY_GRID, _GREY_GRID), interpolation=cv2.INTER_AREA).ravel()
