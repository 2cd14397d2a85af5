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

import functools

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
    colour, depth = window(rgb, depth_mm, centre, shape)
    return describe_windows(colour[None], depth[None], shape, pixel_size_m=pixel_size_m)[0]


def window(rgb: np.ndarray, depth_mm: np.ndarray, centre: tuple[float, float], shape: tuple[int, int]
           ) -> tuple[np.ndarray, np.ndarray]:
    """The footprint of `shape` at `centre` with its ring: (h + 2R, w + 2R, 3) uint8 colour and float32 depth,
    black and NaN where the window leaves the image (`describe_windows` describes a stack of them)."""
    inner = placed(centre, shape)
    outer = (inner[0] - _RING_PX, inner[1] - _RING_PX, inner[2] + _RING_PX, inner[3] + _RING_PX)
    return _window(rgb, outer, 0), _window(depth_mm, outer, np.nan).astype(np.float32)


def describe_windows(rgb: np.ndarray, depth_mm: np.ndarray, shape: tuple[int, int], *,
                     pixel_size_m: float) -> np.ndarray:
    """(n, SIZE) float32 descriptors of n windows of one footprint (`window`), computed together: training
    describes thousands of renderings, and one place at a time cost more than rendering them.

    Args:
        rgb: (n, h + 2R, w + 2R, 3) uint8 colour windows.
        depth_mm: (n, h + 2R, w + 2R) float32 depth windows, mm, NaN where not seen.
        shape: (h, w) of the footprint, pixels.
        pixel_size_m: metres per pixel.
    """
    if rgb.shape[1:3] != (shape[0] + 2 * _RING_PX, shape[1] + 2 * _RING_PX):
        raise ValueError(f"windows of {rgb.shape[1:3]} px do not hold a {shape} footprint and its ring")
    seen = np.isfinite(depth_mm)
    ring = np.ones(seen.shape[1:], bool)
    ring[_RING_PX:-_RING_PX, _RING_PX:-_RING_PX] = False
    face = np.zeros_like(ring)
    face[_RING_PX + _RIM_PX : -_RING_PX - _RIM_PX, _RING_PX + _RIM_PX : -_RING_PX - _RIM_PX] = True
    colour = rgb.astype(np.float32)
    front = colour[:, _RING_PX:-_RING_PX, _RING_PX:-_RING_PX]
    size = np.array([shape[1], shape[0]], np.float32) * pixel_size_m * 10  # decimetres: near 1 for a plate
    grey = _grey(front)
    parts = [np.broadcast_to(size, (len(rgb), 2)), _relief(depth_mm, seen, face, ring),
             _colour(colour, seen, face, ring), _gradients(grey), _area_resize(grey, _GREY_GRID).reshape(len(rgb), -1)]
    return np.concatenate(parts, axis=1).astype(np.float32)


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
    n = len(depth)
    ring_values = depth[:, ring]
    enough_ring = np.isfinite(ring_values).sum(axis=1) >= 10
    wall = np.where(enough_ring, _percentiles(ring_values, (50,))[:, 0], 0.0)
    spread = _percentiles(np.abs(ring_values - wall[:, None]), (50,))[:, 0]
    noise = np.where(enough_ring, 1.4826 * spread, 1.0)
    values = depth[:, face]
    count = np.isfinite(values).sum(axis=1)
    levels = _percentiles(values, _QUANTILES)
    inner = (slice(None), slice(_RING_PX, -_RING_PX), slice(_RING_PX, -_RING_PX))
    filled = np.where(seen, depth, levels[:, 2, None, None])[inner]
    grid = _area_resize(filled, _RELIEF_GRID).reshape(n, -1)
    share_seen = count / face.sum()
    spread_mm = np.nanstd(np.where(count[:, None] > 0, values, 0.0), axis=1)  # a row never seen: 0, not a warning
    stats = np.stack([spread_mm, share_seen, noise, wall], axis=1)
    out = np.concatenate([levels, stats, grid], axis=1)
    return np.where(count[:, None] >= 10, out, 0.0)


def _percentiles(values: np.ndarray, quantiles: tuple[int, ...]) -> np.ndarray:
    """(n, len(quantiles)) percentiles of each row's finite values, interpolated as `np.percentile` does
    (`np.nanpercentile` over rows loops in Python); NaN for a row without any."""
    ordered = np.sort(values, axis=1)  # NaN last
    count = np.isfinite(ordered).sum(axis=1)
    position = np.asarray(quantiles, np.float64)[None] / 100 * np.maximum(count - 1, 0)[:, None]
    low = np.floor(position).astype(int)
    high = np.minimum(low + 1, np.maximum(count - 1, 0)[:, None])
    below = np.take_along_axis(ordered, low, axis=1)
    above = np.take_along_axis(ordered, high, axis=1)
    result = below + (above - below) * (position - low)
    return np.where(count[:, None] > 0, result, np.nan)


def _colour(colour: np.ndarray, seen: np.ndarray, face: np.ndarray, ring: np.ndarray) -> np.ndarray:
    """Face colour over ring colour (exposure and white balance cancel), chromaticity, hue histogram weighted by
    saturation, share of saturated pixels, and value histogram against the ring's value."""
    n = len(colour)
    pixels = colour[:, face]
    ring_seen = seen & ring
    ring_count = ring_seen.sum(axis=(1, 2))
    ring_sum = (colour * ring_seen[..., None]).sum(axis=(1, 2))
    wall = np.where(ring_count[:, None] >= 10, ring_sum / np.maximum(ring_count, 1)[:, None], 200.0)
    mean = pixels.mean(axis=1)
    ratio = mean / np.maximum(wall, 1.0)
    chroma = mean[:, :2] / np.maximum(mean.sum(axis=1, keepdims=True), 1.0)
    hsv = cv2.cvtColor(np.clip(pixels, 0, 255).astype(np.uint8), cv2.COLOR_RGB2HSV).astype(np.float32)
    saturation = hsv[..., 1] / 255.0
    rows = np.arange(n)[:, None]
    hue_bins = np.minimum((hsv[..., 0] / 180.0 * 6).astype(int), 5)
    hue = _row_histogram(rows * 6 + hue_bins, saturation, n, 6) / pixels.shape[1]
    saturated = np.mean(saturation > 0.3, axis=1, keepdims=True)
    wall_value = cv2.cvtColor(wall[:, None].astype(np.uint8), cv2.COLOR_RGB2HSV)[:, 0, 2].astype(np.float32)
    relative_value = np.clip(hsv[..., 2] / np.maximum(wall_value, 1.0)[:, None], 0, 1.999)
    value_bins = np.minimum((relative_value / 0.5).astype(int), 3)
    value = _row_histogram(rows * 4 + value_bins, np.ones_like(relative_value), n, 4) / pixels.shape[1]
    return np.concatenate([ratio, chroma, hue, saturated, value], axis=1)


def _row_histogram(index: np.ndarray, weights: np.ndarray, n: int, bins: int) -> np.ndarray:
    """(n, bins) weighted counts of flat indices `row * bins + bin`."""
    return np.bincount(index.ravel(), weights=weights.ravel(), minlength=n * bins).reshape(n, bins)


def _grey(front: np.ndarray) -> np.ndarray:
    """(n, 24, 24) grey fronts resampled and standardised (exposure and contrast do not count)."""
    n, height, width = front.shape[:3]
    stacked = np.clip(front, 0, 255).astype(np.uint8).reshape(n * height, width, 3)
    grey = cv2.cvtColor(stacked, cv2.COLOR_RGB2GRAY).astype(np.float32).reshape(n, height, width)
    small = _area_resize(grey, _GREY_PX)
    mean = small.mean(axis=(1, 2), keepdims=True)
    spread = np.maximum(small.std(axis=(1, 2), keepdims=True), 2.0)
    return (small - mean) / spread


def _area_resize(images: np.ndarray, side: int) -> np.ndarray:
    """(n, side, side) `cv2.resize(..., INTER_AREA)` of each of (n, h, w) images: it is separable, so one
    pair of weight matrices resamples the whole stack."""
    rows, columns = _area_weights(images.shape[1], images.shape[2], side)
    return rows @ images.astype(np.float32) @ columns.T


@functools.lru_cache(maxsize=64)
def _area_weights(height: int, width: int, side: int) -> tuple[np.ndarray, np.ndarray]:
    """(side, height) and (side, width) weights of resizing (height, width) to (side, side) with INTER_AREA,
    read off resizing one row (column) of ones at a time: OpenCV switches to linear weights in both directions
    when either one is enlarged, so the weights depend on the whole shape."""
    rows = np.stack([cv2.resize(_line(height, width, k, axis=0), (side, side), interpolation=cv2.INTER_AREA)[:, 0]
                     for k in range(height)], axis=1)
    columns = np.stack([cv2.resize(_line(height, width, k, axis=1), (side, side), interpolation=cv2.INTER_AREA)[0]
                        for k in range(width)], axis=1)
    return rows, columns


def _line(height: int, width: int, k: int, *, axis: int) -> np.ndarray:
    """A (height, width) image of zeros with row (axis 0) or column (axis 1) `k` of ones."""
    image = np.zeros((height, width), np.float32)
    if axis == 0:
        image[k] = 1.0
    else:
        image[:, k] = 1.0
    return image


def _gradients(grey: np.ndarray) -> np.ndarray:
    """Unsigned gradient-orientation histograms on a 3 × 3 grid of cells, L2-normalised over the window."""
    n = len(grey)
    padded = np.pad(grey, ((0, 0), (1, 1), (1, 1)), mode="reflect")  # Sobel's default border
    smooth_x = padded[:, :, :-2] + 2 * padded[:, :, 1:-1] + padded[:, :, 2:]
    smooth_y = padded[:, :-2] + 2 * padded[:, 1:-1] + padded[:, 2:]
    gx = smooth_y[:, :, 2:] - smooth_y[:, :, :-2]
    gy = smooth_x[:, 2:] - smooth_x[:, :-2]
    magnitude = np.hypot(gx, gy)
    orientation = np.minimum((np.mod(np.arctan2(gy, gx), np.pi) / np.pi * _ORIENTATIONS).astype(int),
                             _ORIENTATIONS - 1)
    cell = (np.arange(_GREY_PX) * _CELLS // _GREY_PX)
    bins = _CELLS**2 * _ORIENTATIONS
    index = np.arange(n)[:, None, None] * bins + (cell[:, None] * _CELLS + cell[None, :]) * _ORIENTATIONS + orientation
    histogram = _row_histogram(index, magnitude, n, bins)
    norm = np.maximum(np.linalg.norm(histogram, axis=1, keepdims=True), 1e-3)
    return (histogram / norm).astype(np.float32)
