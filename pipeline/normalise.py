"""Colour normalisation of wall orthoimages (DESIGN.md §3.3), so that a white wall is one colour.

Three faults are undone, in the order they arise:
1. Exposure and white balance differ per scan: gray-world gains per scan (the crane paper's eq. 7–13),
   estimated from the scan's points on wall planes, which all scans share, so every scan agrees with the
   others on what the walls look like.
2. Flash highlights: a glossy surface reflects the scanner's light back where the beam meets it head on.
   Where another scan saw the same pixel obliquely, points near normal incidence are down-weighted when
   the pixel's colour is averaged; what remains, bright and desaturated blobs on the wall surface, is found
   against its surroundings and inpainted.
3. Light falls off between lamps: the wall's own colour, found as the dominant chromaticity of the plain wall,
   is smoothed at `illumination_scale_m` into an illumination field that is divided out.
"""

from __future__ import annotations

from collections.abc import Callable

import cv2
import numpy as np

from pipeline.models import OrthoParams
from pipeline.walls import Wall

PLANE_BAND_M = 0.01
"""Points this close to a wall's plane are its colour samples for the per-scan gains."""
_WALL_DEPTH_MM = 4.0
"""Pixels this close to the plane are plain-wall candidates (objects protrude more)."""


def station_gains(xyz: np.ndarray, rgb: np.ndarray, station: np.ndarray, walls: list[Wall], scans: int
                  ) -> np.ndarray:
    """(scans, 3) per-channel gains mapping each scan's median wall colour onto the median of all scans."""
    step = gain_step(len(xyz))
    points, colours, owner = xyz[::step], rgb[::step], station[::step]
    on_wall = on_wall_planes(points, walls)
    return gains_from(colours[on_wall], owner[on_wall], scans)


def gain_step(points: int) -> int:
    """Every how many points of the merged cloud the gains look at: ~2 M points are plenty for medians."""
    return max(1, points // 2_000_000)


def on_wall_planes(points: np.ndarray, walls: list[Wall]) -> np.ndarray:
    """(N,) bool: points within `PLANE_BAND_M` of any wall's (unbounded) plane."""
    on_wall = np.zeros(len(points), bool)
    for wall in walls:
        on_wall |= np.abs(wall.frame.depth_of(points)) < PLANE_BAND_M
    return on_wall


def gains_from(colours: np.ndarray, owner: np.ndarray, scans: int) -> np.ndarray:
    """(scans, 3) gains from the colours (N, 3) of wall-plane points and the scan (N,) each came from."""
    gains = np.ones((scans, 3), np.float32)
    if not len(colours):
        return gains
    reference = median_levels(colours)
    for s in range(scans):
        mine = owner == s
        if mine.sum() >= 100:
            gains[s] = reference / np.maximum(median_levels(colours[mine]), 1.0)
    return gains


def highlight_weighting(wall: Wall, origins: np.ndarray) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """Weights that fade points seen within ~25° of the wall normal, where flash highlights live.

    `origins` (S, 3) scanner positions, NaN where unknown (those points keep weight 1).
    """
    normal = wall.normal.astype(np.float32)
    eyes = origins.astype(np.float32)  # cast once, not per point after the gather: the same values

    def weigh(points: np.ndarray, station: np.ndarray) -> np.ndarray:
        rays = np.take(eyes, station, axis=0)
        rays -= points
        length = np.sqrt(np.einsum("ij,ij->i", rays, rays))  # np.linalg.norm's temporaries cost twice as much
        # In place from here: the same float32 steps, without a temporary per step over millions of points.
        cosine = np.abs(rays @ normal)
        cosine /= np.maximum(length, np.float32(1e-6), out=length)
        head_on = np.nan_to_num(cosine, copy=False, nan=0.0)
        head_on -= 0.88
        head_on /= 0.1
        np.clip(head_on, 0.0, 1.0, out=head_on)
        np.square(head_on, out=head_on)
        head_on *= 0.999
        return np.subtract(1.0, head_on, out=head_on)

    return weigh


def plain_wall(image: np.ndarray, valid: np.ndarray, depth_mm: np.ndarray) -> np.ndarray:
    """Pixels of the bare wall surface: on the plane, with the wall's dominant chromaticity.

    `image` (H, W, 3) uint8. A pixel's chromaticity (r, g) / (r + g + b) is looked up in tables over a channel's
    256 levels and the 766 sums (`_RATIO`, `_RATIO_BIN`): the same float32 quotients as dividing per pixel, at
    a gather each instead of the float32 image, its sums and the float64 bin arithmetic per wall pixel.
    """
    flat = valid & (np.abs(depth_mm) < _WALL_DEPTH_MM)  # NaN depth compares False: not flat
    where = np.flatnonzero(flat)
    if len(where) < 100:
        return flat
    pixels = np.take(image.reshape(-1, 3), where, axis=0)  # only the candidates: a fraction of a wall image
    total = pixels[:, 0].astype(np.int32) + pixels[:, 1] + pixels[:, 2]
    red, green = pixels[:, 0] * np.int32(_SUMS) + total, pixels[:, 1] * np.int32(_SUMS) + total
    # An 80 × 80 histogram of chromaticity over [0, 1]² (1 itself in the last bin): one bincount, not the
    # sorted search of np.histogram2d.
    histogram = np.bincount(_RATIO_BIN[red] * _CHROMA_BINS + _RATIO_BIN[green], minlength=_CHROMA_BINS**2)
    mode = (np.array(divmod(int(np.argmax(histogram)), _CHROMA_BINS)) + 0.5) / _CHROMA_BINS
    plain = flat.copy()
    plain.ravel()[where] = ((_RATIO_WIDE - mode[0]) ** 2)[red] + ((_RATIO_WIDE - mode[1]) ** 2)[green] < 0.025**2
    return plain


_CHROMA_BINS = 80
_SUMS = 766
"""r + g + b of uint8 colours: 0 to 765."""
_RATIO = (np.arange(256, dtype=np.float32)[:, None] / np.maximum(np.arange(_SUMS, dtype=np.float32), 1.0)).ravel()
"""(256 · 766,) float32 level / max(sum, 1), at level · 766 + sum: a channel's chromaticity."""
_RATIO_WIDE = _RATIO.astype(np.float64)
_RATIO_BIN = np.minimum((_RATIO_WIDE * _CHROMA_BINS).astype(np.int64), _CHROMA_BINS - 1)
"""Its bin of `_CHROMA_BINS`, in float64 as np.histogram2d has it: many ratios of integers fall on a bin edge."""


def flatten_illumination(image: np.ndarray, wall_pixels: np.ndarray, pixel_size_m: float, scale_m: float
                         ) -> np.ndarray:
    """Divide out the low-frequency light field estimated on `wall_pixels`; keeps the wall's median colour."""
    if wall_pixels.sum() < 100:
        return image
    values = image.astype(np.float32)
    target = median_levels(image[wall_pixels])
    factor = max(1, int(round(0.04 / pixel_size_m)))
    height, width = wall_pixels.shape
    small = (max(1, width // factor), max(1, height // factor))
    weight = cv2.resize(wall_pixels.astype(np.float32), small, interpolation=cv2.INTER_AREA)
    sigma = max(1.0, scale_m / (pixel_size_m * factor) / 2)
    blurred_weight = cv2.GaussianBlur(weight, (0, 0), sigma)
    light = np.empty_like(values)
    for k in range(3):
        channel = cv2.resize(values[..., k] * wall_pixels, small, interpolation=cv2.INTER_AREA)
        field = cv2.GaussianBlur(channel, (0, 0), sigma) / np.maximum(blurred_weight, 1e-6)
        field = np.where(blurred_weight > 1e-3, field, target[k])
        light[..., k] = cv2.resize(field, (width, height), interpolation=cv2.INTER_LINEAR)
    gain = np.divide(target, np.maximum(light, 1.0, out=light), out=light)
    gain *= values
    return np.clip(gain, 0, 255, out=gain).astype(np.uint8)


def median_levels(colours: np.ndarray) -> np.ndarray:
    """(3,) float32 `np.median(colours.astype(np.float32), axis=0)` of uint8 colours (N ≥ 1, 3), read off each
    channel's histogram of its 256 levels instead of partitioning the floats (a third of the CPU)."""
    median = np.zeros(3, np.float32)
    for k in range(3):
        running = np.cumsum(np.bincount(colours[:, k], minlength=256))
        middle = np.searchsorted(running, [(running[-1] - 1) // 2, running[-1] // 2], side="right")
        median[k] = (np.float32(middle[0]) + np.float32(middle[1])) / np.float32(2)
    return median


def head_on_map(wall: Wall, station: np.ndarray, origins: np.ndarray, pixel_size_m: float) -> np.ndarray:
    """(H, W) cosine between the wall normal and the ray from each pixel's main scan (0 where unknown)."""
    height, width = station.shape
    u = (np.arange(width) + 0.5) * pixel_size_m
    v = (height - 1 - np.arange(height) + 0.5) * pixel_size_m
    known = station >= 0
    # Per scan, the ray from pixel (s, t) is (eye − origin) − s·u − t·v: its component along the normal is the
    # same for every pixel, and its squared length |e|² − 2s(e·u) − 2t(e·v) + s² + t² is separable in s and t,
    # so no (H, W, 3) array of pixel positions is needed.
    frame = wall.frame
    cosine = np.zeros((height, width), np.float32)
    for scan in np.unique(station[known]):
        eye = origins[scan] - frame.origin
        if not np.isfinite(eye).all():
            continue
        along = (u * (u - 2 * (eye @ frame.u))).astype(np.float32)
        up = (v * (v - 2 * (eye @ frame.v)) + eye @ eye).astype(np.float32)
        length = np.sqrt(np.maximum(up[:, None] + along[None, :], np.float32(0)))
        mine = station == scan
        cosine[mine] = (np.float32(abs(eye @ frame.normal)) / np.maximum(length, np.float32(1e-6)))[mine]
    return cosine


def remove_highlights(image: np.ndarray, valid: np.ndarray, depth_mm: np.ndarray, pixel_size_m: float,
                      head_on: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Inpaint bright, desaturated blobs on the wall surface; returns the image and the mask found.

    With `head_on` (the cosine map of `head_on_map`), only pixels seen within ~25° of the normal qualify:
    a flash highlight cannot appear elsewhere, and bright print on a poster is then left alone.
    """
    red, green, blue = image[..., 0], image[..., 1], image[..., 2]
    # channel by channel: a reduction over the last axis of three costs 5× as much, with the same values
    luma = (red.astype(np.float32) + green + blue) / np.float32(3)
    lowest = np.minimum(np.minimum(red, green), blue).astype(np.float32)
    saturation = 1.0 - lowest / np.maximum(np.maximum(np.maximum(red, green), blue).astype(np.float32), 1.0)
    surface = valid & (np.abs(np.nan_to_num(depth_mm, nan=1e3)) < 2 * _WALL_DEPTH_MM)
    factor = max(1, int(round(0.04 / pixel_size_m)))
    reference_luma = _local_median(luma, surface, factor)
    reference_saturation = _local_median(saturation * 255, surface, factor) / 255
    strong = surface & (luma > reference_luma * 1.1 + 8) & (saturation < reference_saturation * 0.7 + 0.02)
    weak = surface & (luma > reference_luma * 1.02 + 2) & (saturation < reference_saturation * 0.95 + 0.01)
    if head_on is not None:
        strong &= head_on > 0.9
        weak &= head_on > 0.8
    seeds = _soft_edged(_large_blobs(strong, min_area=int((0.02 / pixel_size_m) ** 2)), luma)
    if not seeds.any():
        return image, seeds
    mask = _touching(weak | seeds, seeds)  # hysteresis: the faint rim of a highlight goes with its core
    grown = cv2.dilate(mask.astype(np.uint8), np.ones((7, 7), np.uint8))
    return cv2.inpaint(image, grown, 4, cv2.INPAINT_TELEA), mask.astype(bool)


def _local_median(values: np.ndarray, where: np.ndarray, factor: int) -> np.ndarray:
    """Median over ~1 m around each pixel (wider than a highlight), of `values` where `where` holds."""
    fill = float(np.median(values[where])) if where.any() else 0.0
    filled = np.where(where, values, fill).astype(np.float32)
    height, width = values.shape
    small = cv2.resize(filled, (max(1, width // factor), max(1, height // factor)), interpolation=cv2.INTER_AREA)
    median = cv2.medianBlur(np.clip(small, 0, 255).astype(np.uint8), 25).astype(np.float32)
    return cv2.resize(median, (width, height), interpolation=cv2.INTER_LINEAR)


def _large_blobs(mask: np.ndarray, min_area: int) -> np.ndarray:
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    keep = np.zeros(count, bool)
    keep[1:] = stats[1:, cv2.CC_STAT_AREA] >= min_area
    return keep[labels]


def _soft_edged(blobs: np.ndarray, luma: np.ndarray, max_edge: float = 12.0) -> np.ndarray:
    """Blobs whose rim is a gentle slope, as a flash highlight fades; crisp rims are print or paint."""
    count, labels = cv2.connectedComponents(blobs.astype(np.uint8), connectivity=8)
    if count <= 1:
        return blobs
    slope = cv2.magnitude(cv2.Sobel(luma, cv2.CV_32F, 1, 0, ksize=3), cv2.Sobel(luma, cv2.CV_32F, 0, 1, ksize=3))
    rim = cv2.dilate(labels.astype(np.uint16), np.ones((3, 3), np.uint8)).astype(np.int32)
    rim[blobs] = 0
    keep = np.zeros(count, bool)
    for label in range(1, count):  # median: grout lines or a tile edge crossing the rim do not count
        on_rim = slope[rim == label]
        keep[label] = on_rim.size > 0 and float(np.median(on_rim)) < max_edge
    return keep[labels]


def _touching(candidates: np.ndarray, seeds: np.ndarray) -> np.ndarray:
    """Connected components of `candidates` that contain a seed pixel."""
    count, labels = cv2.connectedComponents(candidates.astype(np.uint8), connectivity=8)
    keep = np.zeros(count, bool)
    keep[np.unique(labels[seeds])] = True
    keep[0] = False
    return keep[labels]


def normalise(balanced: np.ndarray, valid: np.ndarray, depth_mm: np.ndarray, params: OrthoParams,
              head_on: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Flattened, highlight-free colour of a wall; returns it and the highlight mask."""
    flattened = flatten_illumination(balanced, plain_wall(balanced, valid, depth_mm), params.pixel_size_m,
                                     params.illumination_scale_m)
    corrected, highlights = remove_highlights(flattened, valid, depth_mm, params.pixel_size_m, head_on)
    corrected[~valid] = 0
    return corrected, highlights
