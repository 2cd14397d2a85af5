"""RGB-D orthoimages J_CD of walls (DESIGN.md §3.2): colour, depth from the wall plane and point count.

Pixel (row r, col c) covers u ∈ [c·res, (c+1)·res), v ∈ [(H−1−r)·res, (H−r)·res): the wall as a person in
the room sees it. Each pixel shows its front-most surface: the points within `front_layer_m` of the pixel's
front-most point, averaged (colour and depth). Everything is flat-index arithmetic with `np.bincount` and
`np.maximum.at` — no loop over points. Depth is + toward the room, in millimetres; isolated one-pixel spikes
(range outliers) are replaced by their 3×3 median, and pinholes up to `pinhole_px` are filled from their
neighbours and marked valid.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np

from pipeline.models import OrthoParams
from pipeline.walls import Wall

_NO_SCANNER_REACH_M = 1.0
"""Without scanner positions, things this close in front of a wall shadow it straight behind them."""


@dataclass
class Raster:
    """The orthoimage of one wall, before colour normalisation."""

    rgb: np.ndarray
    """(H, W, 3) uint8, mean colour of the front layer as scanned (0 where invalid; `balanced` itself when not
    asked for, `rasterise`'s `as_scanned`)."""
    balanced: np.ndarray
    """(H, W, 3) uint8, the same with each scan's colour gains and point weights applied."""
    depth_mm: np.ndarray
    """(H, W) float32, + toward the room; NaN where invalid."""
    count: np.ndarray
    """(H, W) uint16, points in the front layer."""
    valid: np.ndarray
    """(H, W) bool: observed, or a filled pinhole."""
    station: np.ndarray | None = None
    """(H, W) int16, the scan contributing most points to the pixel (−1 where none); None if not asked for."""


def image_shape(wall: Wall, pixel_size_m: float) -> tuple[int, int]:
    return max(1, int(np.ceil(wall.height / pixel_size_m - 1e-9))), max(1, int(np.ceil(wall.width / pixel_size_m
                                                                                       - 1e-9)))


Window = tuple[int, int, int, int]
"""(row, col, rows, cols): a rectangle of a wall's image, in its pixels."""


def pixel_index(xyz: np.ndarray, wall: Wall, params: OrthoParams, window: Window | None = None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Indices of the points inside the wall's band and rectangle (or `window` of its image), their flat pixel
    index (in the window) and depth (m)."""
    height, width = image_shape(wall, params.pixel_size_m)
    row0, col0, rows, cols = window or (0, 0, height, width)
    frame = wall.frame
    depth = frame.depth_of(xyz)
    inside = np.flatnonzero((depth > -params.band_behind_m) & (depth < params.band_front_m))
    s, t = frame.to_plane(np.take(xyz, inside, axis=0))  # np.take: ~2× faster than xyz[inside] on (N, 3)
    col = np.floor(s / np.float32(params.pixel_size_m)).astype(np.int64) - col0
    row = height - 1 - row0 - np.floor(t / np.float32(params.pixel_size_m)).astype(np.int64)
    keep = np.flatnonzero((col >= 0) & (col < cols) & (row >= 0) & (row < rows))
    return inside[keep], row[keep] * cols + col[keep], depth[inside[keep]]


def rasterise(xyz: np.ndarray, colours: np.ndarray, wall: Wall, params: OrthoParams | None = None,
              station: np.ndarray | None = None, gains: np.ndarray | None = None,
              weigh: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None, window: Window | None = None,
              majority: bool = True, as_scanned: bool = True) -> Raster:
    """Orthoimage of `wall` from points (N, 3) and colours (N, 3), any dtype.

    With `station` (N,) scan indices, the balanced image applies `gains[station]` (S, 3) to each point's colour
    and `weigh(points, station)` → (n,) weights to its share of the pixel colour (flash highlights weigh
    less); depth and count are unweighted. With `window`, only that rectangle of the image, in the memory of
    its pixels (a large floor is imaged piece by piece): its pixels are the whole image's, but for the
    despiking and pinhole filling within `2 · pinhole_px + 1` of its edges, which see only the window. Without
    `majority` no `Raster.station` (it costs a count per pixel and scan; the floors have no use for it). Without
    `as_scanned` the colours as scanned are not imaged when they differ from the balanced ones (a mean and a
    pinhole filling of three channels, unused by the floors): `Raster.rgb` is then the balanced image itself.
    """
    params = params or OrthoParams()
    height, width = image_shape(wall, params.pixel_size_m) if window is None else window[2:]
    pixels = height * width
    inside, pixel, depth = pixel_index(xyz, wall, params, window)
    front = np.full(pixels, -np.inf, np.float32)
    np.maximum.at(front, pixel, depth)
    layer = depth >= front[pixel] - np.float32(params.front_layer_m)
    pixel, depth, inside = pixel[layer], depth[layer], inside[layer]
    count = np.bincount(pixel, minlength=pixels)
    observed = count > 0
    depth_image = np.full(pixels, np.nan, np.float32)
    depth_image[observed] = np.bincount(pixel, depth, minlength=pixels)[observed] / count[observed] * 1000.0
    point_colours = np.take(colours, inside, axis=0)
    raw = _mean_colour(pixel, point_colours, count, None) if station is None or as_scanned else None
    balanced, scan_image = raw, None
    if station is not None:
        scans = station[inside]
        if gains is not None:
            point_colours = point_colours * np.take(gains.astype(np.float32, copy=False), scans, axis=0)
        weight = None if weigh is None else weigh(np.take(xyz, inside, axis=0), scans)
        balanced = _mean_colour(pixel, point_colours, count, weight)
        if majority:
            scan_image = _majority(pixel, scans, pixels).reshape(height, width)
    shape = (height, width)
    depth_image = _despike(depth_image.reshape(shape), params.spike_mm)
    assert balanced is not None  # imaged as scanned, or with the scans' gains
    colour = [balanced] if raw is None else [raw, balanced]
    images, depth_image, valid = fill_pinholes([image.reshape(*shape, 3) for image in colour], depth_image,
                                                observed.reshape(shape), params.pinhole_px)
    filled = [np.clip(np.rint(image), 0, 255).astype(np.uint8) for image in images]
    rgb, balanced = filled[0], filled[-1]
    return Raster(rgb, balanced, depth_image, np.minimum(count, 65535).astype(np.uint16).reshape(shape), valid,
                  scan_image)


def _mean_colour(pixel: np.ndarray, colours: np.ndarray, count: np.ndarray, weight: np.ndarray | None
                 ) -> np.ndarray:
    """(pixels, 3) mean colour per pixel, weighted when `weight` is given (else `count` is the total)."""
    pixels = len(count)
    total = count if weight is None else np.bincount(pixel, weight, minlength=pixels)
    seen = total > 0
    rgb = np.zeros((pixels, 3), np.float32)
    for k in range(3):
        channel = colours[:, k] if weight is None else weight * colours[:, k]
        rgb[seen, k] = np.bincount(pixel, channel, minlength=pixels)[seen] / total[seen]
    return rgb


def _majority(pixel: np.ndarray, station: np.ndarray, pixels: int) -> np.ndarray:
    """The scan with most front-layer points in each pixel (ties: lowest index), -1 where none is.

    Counted per (pixel, scan) pair that occurs, not in a pixels × scans table: a wall of a project of hundreds
    of scans would need gigabytes for the few scans that see it.
    """
    chosen = np.full(pixels, -1, np.int16)
    if not len(pixel):
        return chosen
    scans = int(station.max()) + 1
    pairs, votes = np.unique(pixel.astype(np.int64) * scans + station, return_counts=True)
    owner, scan = np.divmod(pairs, scans)
    order = np.lexsort((scan, -votes, owner))  # per pixel: most votes first, then the lowest scan
    first = np.ones(len(order), bool)
    first[1:] = owner[order[1:]] != owner[order[:-1]]
    best = order[first]
    chosen[owner[best]] = scan[best]
    return chosen


def _despike(depth: np.ndarray, spike_mm: float) -> np.ndarray:
    """Replace one-pixel outliers (glossy tiles throw them) by the median of their observed 3×3 neighbours."""
    known = np.isfinite(depth)
    filled = np.where(known, depth, 0.0).astype(np.float32)
    rough = cv2.medianBlur(filled, 3)  # unobserved neighbours count as 0 here; candidates are checked exactly
    rows, cols = np.nonzero(known & (np.abs(filled - rough) > spike_mm))
    if len(rows) == 0:
        return depth
    padded = np.pad(depth, 1, constant_values=np.nan)
    offsets = [(dr, dc) for dr in range(3) for dc in range(3) if (dr, dc) != (1, 1)]
    neighbours = np.stack([padded[rows + dr, cols + dc] for dr, dc in offsets], axis=1)
    enough = np.isfinite(neighbours).sum(axis=1) >= 3
    median = np.full(len(rows), np.nan, np.float32)
    if enough.any():
        median[enough] = np.nanmedian(neighbours[enough], axis=1)
    spikes = enough & (np.abs(depth[rows, cols] - median) > spike_mm)
    out = depth.copy()
    out[rows[spikes], cols[spikes]] = median[spikes]
    return out


def fill_pinholes(images: list[np.ndarray], depth: np.ndarray, observed: np.ndarray, radius: int
                   ) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """Holes that a closing of radius `radius` removes get the mean of their observed neighbours."""
    if radius <= 0:
        return images, depth, observed
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
    closed = cv2.morphologyEx(observed.astype(np.uint8), cv2.MORPH_CLOSE, kernel).astype(bool)
    holes = closed & ~observed
    if not holes.any():
        return images, depth, observed
    size = (2 * radius + 1, 2 * radius + 1)
    weight = cv2.boxFilter(observed.astype(np.float32), -1, size, normalize=False)
    safe = np.maximum(weight, 1e-6)[holes]

    def neighbours_mean(values: np.ndarray) -> np.ndarray:
        """Mean of the observed neighbours of each hole (in float32, divided at the holes only)."""
        summed = cv2.boxFilter(np.where(observed, values, np.float32(0)).astype(np.float32), -1, size,
                               normalize=False)
        return summed[holes] / safe

    depth = depth.copy()
    depth[holes] = neighbours_mean(depth)
    filled = []
    for image in images:
        patched = image.copy()
        for k in range(3):
            patched[..., k][holes] = neighbours_mean(image[..., k])
        filled.append(patched)
    return filled, depth, observed | holes


def shadows(clutter: np.ndarray, wall: Wall, origins: np.ndarray, params: OrthoParams) -> np.ndarray:
    """(H, W) bool: pixels that every scanner in front of the wall sees only through something in front of it.

    `clutter` are the points on no structural plane (furniture, not the opposite wall). Each is projected from
    each scanner onto the wall plane: what it hides from that scanner. Without scanner positions, things
    within a metre in front of the wall shadow it straight behind them.
    """
    height, width = image_shape(wall, params.pixel_size_m)
    frame = wall.frame
    s, t, depth = frame.to_wall(clutter)
    known = _scanners_in_front(wall, origins, params)
    if not known:
        ahead = (depth >= params.band_front_m) & (depth < _NO_SCANNER_REACH_M)
        return _mark(s[ahead], t[ahead], height, width, params.pixel_size_m)
    covered = np.ones((height, width), bool)
    for origin in known:
        eye_s, eye_t, eye_depth = frame.to_wall(np.asarray(origin, np.float32))
        between = (depth >= params.band_front_m) & (depth < eye_depth)
        scale = eye_depth / (eye_depth - depth[between])
        # where the ray from the scanner through the point meets the wall, in wall coordinates
        hit_s, hit_t = eye_s + (s[between] - eye_s) * scale, eye_t + (t[between] - eye_t) * scale
        covered &= _mark(hit_s, hit_t, height, width, params.pixel_size_m)
    return covered


def shadow_region(wall: Wall, origins: np.ndarray, params: OrthoParams) -> list[tuple[np.ndarray, np.ndarray]]:
    """Boxes (lo, hi), (3,) each, that hold every point `shadows` can find casting a shadow on the wall.

    A point shadows a pixel only between the wall's image and a scanner in front of it, so it lies in the
    pyramid from that scanner to the image: one box around each. For a store that reads what a wall needs.
    """
    height, width = image_shape(wall, params.pixel_size_m)
    frame = wall.frame
    s, t = np.meshgrid([0.0, width * params.pixel_size_m], [0.0, height * params.pixel_size_m])
    image = frame.to_world(s.ravel(), t.ravel())
    known = _scanners_in_front(wall, origins, params)
    if not known:
        return [(image.min(axis=0), (image + _NO_SCANNER_REACH_M * frame.normal).max(axis=0))]
    boxes = []
    for origin in known:
        corners = np.vstack([image, origin])
        boxes.append((corners.min(axis=0), corners.max(axis=0)))
    return boxes


def _scanners_in_front(wall: Wall, origins: np.ndarray, params: OrthoParams) -> list[np.ndarray]:
    return [o for o in origins if np.isfinite(o).all() and wall.frame.depth_of(o) > params.band_front_m]


def _mark(u: np.ndarray, v: np.ndarray, height: int, width: int, pixel_size_m: float) -> np.ndarray:
    col = np.floor(u / pixel_size_m).astype(np.int64)
    row = height - 1 - np.floor(v / pixel_size_m).astype(np.int64)
    keep = (col >= 0) & (col < width) & (row >= 0) & (row < height)
    hits = np.bincount(row[keep] * width + col[keep], minlength=height * width).reshape(height, width) > 0
    return cv2.dilate(hits.astype(np.uint8), np.ones((15, 15), np.uint8)).astype(bool)
