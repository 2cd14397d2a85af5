"""Texture descriptors of a wall's surface per cell of 4 × 4 orthoimage pixels (2 cm at 5 mm/px).

The semantic-mapping seed classifies wall materials with randomised trees on small HSV windows. A cell here is
such a window: mean and spread of hue (as a chroma vector, hue is circular), saturation and value over the
pixels of the wall's surface that were seen, and the strength of horizontal and vertical edges inside it. Scans
of a wall hold only a fraction of a point per pixel, so every statistic is a masked one (sums over the pixels
seen, divided by their number). We add two things the seed had no use for: the cell's neighbourhood at 6 and
14 cm (tile grout, boards and wallpaper repeat at that scale; one 2 cm window cannot see them) and the range
noise of the surface (glazed tiles and glass scatter the scanner's range more than paint). Everything is block
sums and box filters over the cell grid — no loop over pixels.
"""

from __future__ import annotations

import functools
from collections.abc import Iterator
from typing import Protocol

import cv2
import numpy as np

CELL_PX = 4
"""Orthoimage pixels per cell side: the seed's 4 × 4 window."""
SURFACE_MM = 15.0
"""Pixels this close to the plane show the wall's own surface (tile and glass noise included; objects stand
proud of it, and openings lie behind it)."""
CONTEXT_CELLS = (3, 7)
"""Neighbourhoods (cells per side) whose statistics join each cell's own."""
PATTERN_PITCHES_CM = (5, 10)
"""Wavelengths of the Gabor filters that measure repeating patterns (a wallpaper's print, boards)."""
NAMES: tuple[str, ...] = (
    "seen", "value", "saturation", "chroma_a", "chroma_b", "value_std", "saturation_std", "edge_u", "edge_v",
    "depth_mm", "depth_std_mm",
    *[f"{name}_{k}" for k in CONTEXT_CELLS for name in ("value", "saturation", "chroma_a", "chroma_b",
                                                           "value_std", "value_spread", "edge_u", "edge_v",
                                                           "depth_std_mm")],
    "value_rel", "chroma_a_rel", "chroma_b_rel", "dark_share", "dark_share_7",
    *[f"pattern_{axis}_{pitch}cm{context}" for context in ("", "_7") for pitch in PATTERN_PITCHES_CM
      for axis in ("u", "v")],
)
"""Feature names, in column order (used to check that a stored training set matches this code)."""


class Describe(Protocol):
    """A cell descriptor: `cell_features` or one that adds to it (`pipeline.finishes.floors.floor_cell_features`)."""

    def __call__(self, rgb: np.ndarray, surface: np.ndarray, depth_mm: np.ndarray, *, cell_px: int = CELL_PX
                 ) -> tuple[np.ndarray, np.ndarray]: ...


WIDE_CELLS = (15, 31)
"""Floors only: neighbourhoods (30 and 62 cm) whose statistics join a floor cell's own. Floor tiles repeat every
30–60 cm, beyond the walls' widest context (14 cm): a tile's face alone is as plain as vinyl's."""
_WIDE_OF = ("value", "saturation", "chroma_a", "chroma_b", "value_std", "edge_u", "edge_v", "dark_share",
            "pattern_u_10cm", "pattern_v_10cm")
FLOOR_NAMES: tuple[str, ...] = NAMES + tuple(f"{name}_{size}" for size in WIDE_CELLS
                                             for name in (*_WIDE_OF, "value_spread")) + tuple(
    f"pattern_{kind}_{pitch}cm_{size}" for size in WIDE_CELLS for pitch in PATTERN_PITCHES_CM
    for kind in ("strong", "weak", "oneway"))
"""Feature names of a floor cell, in column order: `NAMES`, then the wide context, then per wide neighbourhood the
stronger and the weaker of the two directions' pattern energies (planks run along x or y; a tile grid is the same
both ways) and how one-way the pattern is, (strong − weak) / (strong + weak): a ratio, so a pale wood's faint
planks are as one-way as a dark wood's strong ones. At 62 cm as well as 30: 30 cm of large tiles often hold one
grout line, as one-way as planks (seed 8's 58 cm terracotta tiles were read as parquet, its 14 cm pale planks as
tiles); 62 cm hold the grid both ways."""


def floor_cell_features(rgb: np.ndarray, surface: np.ndarray, depth_mm: np.ndarray, *, cell_px: int = CELL_PX
                        ) -> tuple[np.ndarray, np.ndarray]:
    """`cell_features` and, per cell, the means of some of them over `WIDE_CELLS` neighbourhoods and the spread of
    the value there (columns `FLOOR_NAMES`): a grout grid's dark lines and its tiles' tints show at that scale."""
    features, count = cell_features(rgb, surface, depth_mm, cell_px=cell_px)
    weight = (count > 0).astype(np.float32)
    column = {name: k for k, name in enumerate(NAMES)}
    value = features[..., column["value"]]
    wide = []
    for size in WIDE_CELLS:
        wide += [masked_mean(features[..., column[name]], weight, size) for name in _WIDE_OF]
        local = wide[-len(_WIDE_OF)]
        spread = np.sqrt(np.maximum(masked_mean(value**2, weight, size) - local**2, 0.0))
        wide.append(spread / np.maximum(local, 0.05))
    for size in WIDE_CELLS:
        for pitch in PATTERN_PITCHES_CM:
            across, along = (masked_mean(features[..., column[f"pattern_{axis}_{pitch}cm"]], weight, size)
                             for axis in ("u", "v"))
            strong, weak = np.maximum(across, along), np.minimum(across, along)
            wide += [strong, weak, (strong - weak) / np.maximum(strong + weak, 1e-6)]
    if not wide or features.shape[0] == 0 or features.shape[1] == 0:
        return np.zeros((*features.shape[:2], len(FLOOR_NAMES)), np.float32), count
    return np.concatenate([features, np.stack(wide, axis=-1)], axis=-1).astype(np.float32), count


def grid_shape(image_shape: tuple[int, ...], cell_px: int = CELL_PX) -> tuple[int, int]:
    """(rows, cols) of whole cells in an image; the last < `cell_px` rows and columns are left out."""
    return image_shape[0] // cell_px, image_shape[1] // cell_px


_LEVELS = np.arange(256, dtype=np.float32) / 255.0
"""An 8-bit HSV level as the fraction the descriptors take, looked up rather than converted per pixel."""
_HUE_COS, _HUE_SIN = np.cos(_LEVELS * (2 * np.pi)), np.sin(_LEVELS * (2 * np.pi))
"""The chroma vector's directions per 8-bit hue level (hue is circular)."""


def cell_features(rgb: np.ndarray, surface: np.ndarray, depth_mm: np.ndarray, *, cell_px: int = CELL_PX
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Descriptors of every cell of a wall's orthoimage.

    Args:
        rgb: (H, W, 3) uint8 normalised colour (`WallImage.rgb`).
        surface: (H, W) bool, pixels of the wall's surface seen (see `surface_pixels`).
        depth_mm: (H, W) float32 signed distance from the plane, NaN unseen.
        cell_px: pixels per cell side.

    Returns:
        (h, w, F) float32 features (columns as `NAMES`) and (h, w) int32 surface pixels seen per cell.
    """
    h, w = grid_shape(rgb.shape, cell_px)
    crop = (slice(0, h * cell_px), slice(0, w * cell_px))
    shown = surface[crop]
    seen = shown.astype(np.float32)
    # every statistic below is masked by `seen`, so the colour of a pixel not seen is zeroed once, in 8 bits,
    # instead of multiplying each full-size float image by `seen` (the same numbers, half the passes)
    hsv = cv2.cvtColor(np.ascontiguousarray(rgb[crop]), cv2.COLOR_RGB2HSV_FULL)
    hsv *= shown[..., None]
    hue, saturation, value = cv2.split(hsv)
    saturation, value = cv2.LUT(saturation, _LEVELS), cv2.LUT(value, _LEVELS)
    if h == 0 or w == 0:
        cells = np.zeros((h, w, CELL_PLANES), np.float32)
    else:
        # one full-size plane at a time, averaged per cell as it is made: all of them at once would be allocated
        # afresh on every call, and faulting that memory in cost as much as the arithmetic
        cells = np.stack([block_to(plane, h, w) for plane in _cell_planes(hue, saturation, value, seen, shown,
                                                                          depth_mm[crop])], axis=-1)
    share = cells[..., 0]
    n = np.maximum(share, 1e-6)
    means = [cells[..., k] / n for k in range(1, 5)]
    # texture as a share of the cell's brightness, so that a dim lamp or a dark paint does not read as smoother
    brightness = np.maximum(means[0], 0.05)
    value_std = np.sqrt(np.maximum(cells[..., 5] / n - means[0] ** 2, 0.0)) / brightness
    saturation_std = np.sqrt(np.maximum(cells[..., 6] / n - means[1] ** 2, 0.0))
    edges = [cells[..., 7] / np.maximum(cells[..., 8], 1e-6) / brightness,
             cells[..., 9] / np.maximum(cells[..., 10], 1e-6) / brightness]
    depth_mean = cells[..., 11] / n
    depth_std = np.sqrt(np.maximum(cells[..., 12] / n - depth_mean**2, 0.0))
    count = np.rint(share * cell_px**2)
    own: list[np.ndarray] = [share, *means, value_std, saturation_std, *edges, depth_mean, depth_std]
    weight = (count > 0).astype(np.float32)
    context: list[np.ndarray] = []
    for size in CONTEXT_CELLS:
        local = [masked_mean(x, weight, size) for x in (*means, value_std)]
        spread = np.sqrt(np.maximum(masked_mean(means[0] ** 2, weight, size) - local[0] ** 2, 0.0))
        spread /= np.maximum(local[0], 0.05)
        context += [*local, spread, *[masked_mean(e, weight, size) for e in edges],
                    masked_mean(depth_std, weight, size)]
    dark = _dark_share(value, shown, masked_mean(means[0], weight, 3), share) if h and w else share
    darks = [dark, masked_mean(dark, weight, max(CONTEXT_CELLS))]
    patterns = [block_to(energy, h, w) for energy in _pattern_energies(value, seen)] if h and w else []
    patterns += [masked_mean(x, weight, max(CONTEXT_CELLS)) for x in patterns]
    features = np.stack(own + context + _relative(means, count > 0) + darks + patterns, axis=-1)
    return features.astype(np.float32, copy=False), count.astype(np.int32)


CELL_PLANES = 13
"""How many full-size planes `_cell_planes` yields, each averaged per cell."""


def _cell_planes(hue: np.ndarray, saturation: np.ndarray, value: np.ndarray, seen: np.ndarray, shown: np.ndarray,
                 depth_mm: np.ndarray) -> Iterator[np.ndarray]:
    """The full-size planes whose cell means the descriptors are made of, one by one: seen, value, saturation,
    the chroma vector, the squares of value and saturation, each direction's edge strength and where it was
    measured, depth and its square (colour zeroed off `shown`; `hue` as 8-bit levels)."""
    yield seen
    yield value
    yield saturation
    yield saturation * cv2.LUT(hue, _HUE_COS)
    yield saturation * cv2.LUT(hue, _HUE_SIN)
    yield np.square(value)
    yield np.square(saturation)
    for axis in (1, 0):
        yield from _edges(value, seen, axis=axis)
    depth = np.nan_to_num(np.where(shown, depth_mm, 0.0), copy=False).astype(np.float32, copy=False)
    yield depth
    yield np.square(depth)


def block_to(x: np.ndarray, h: int, w: int) -> np.ndarray:
    """Mean of `x` over each of h × w cells (INTER_AREA)."""
    return cv2.resize(x, (w, h), interpolation=cv2.INTER_AREA).reshape(h, w)


def _pattern_energies(value: np.ndarray, seen: np.ndarray) -> list[np.ndarray]:
    """Quadrature Gabor energy of the value, relative to the local brightness, across and along the wall at
    each of `PATTERN_PITCHES_CM`, on a 1 cm grid.

    A wallpaper's print repeats every few centimetres, boards every ten, while concrete's pores and a sparse
    scan's speckle do not repeat; at 1 cm the scanner's own line pattern (a few millimetres) is averaged away.
    Unseen pixels take the brightness around them, so holes in a sparse scan ring no filter.
    """
    half = (max(1, value.shape[1] // 2), max(1, value.shape[0] // 2))
    total = cv2.resize(value * seen, half, interpolation=cv2.INTER_AREA)
    support = cv2.resize(seen, half, interpolation=cv2.INTER_AREA)
    local = cv2.blur(total, (15, 15)) / np.maximum(cv2.blur(support, (15, 15)), 1e-6)
    fine = np.where(support > 0.2, total / np.maximum(support, 1e-6), local)
    relative = (fine / np.maximum(local, 0.05)).astype(np.float32)
    energies = []
    for pitch_px in PATTERN_PITCHES_CM:
        for theta in (0.0, np.pi / 2):  # stripes across u (varying along u), then across v
            even, odd, mean, norm = _gabor(pitch_px, theta)
            size = 2 * pitch_px + 1
            # the kernel less its mean filters as the Gaussian-windowed wave less the mean over its window
            flat = cv2.boxFilter(relative, -1, (size, size), normalize=False)
            responses = (cv2.sepFilter2D(relative, cv2.CV_32F, *even) - np.float32(mean) * flat,
                         cv2.sepFilter2D(relative, cv2.CV_32F, *odd))
            energies.append(cv2.magnitude(*responses) / norm)
    return energies


@functools.cache
def _gabor(pitch_px: int, theta: float) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray],
                                                float, float]:
    """OpenCV's even and odd Gabor kernels of one pitch across (theta 0) or along (pi / 2) the wall, each as its
    row and column factors for `cv2.sepFilter2D` (a Gaussian across the stripes times a windowed wave along them:
    two 1-D passes instead of a 2-D filter, ~6× fewer CPU seconds), the even one's mean (taken off its
    response, so a flat patch rings nothing) and the sum of its |weights| less that mean (the energies' scale)."""
    size = 2 * pitch_px + 1
    even, odd = (cv2.getGaborKernel((size, size), 0.5 * pitch_px, theta, pitch_px, 1.0, psi) for psi in (0, np.pi / 2))
    mean = float(even.mean())
    return _factors(even), _factors(odd), mean, float(np.abs(even - mean).sum())


def _factors(kernel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(row, column) float32 vectors whose outer product is `kernel` (separable: checked)."""
    rows, strength, columns = np.linalg.svd(kernel)
    assert strength[1] < 1e-9 * strength[0], "a Gabor kernel at 0 or pi / 2 is separable"
    scale = np.sqrt(strength[0])
    return (columns[0] * scale).astype(np.float32), (rows[:, 0] * scale).astype(np.float32)


def _dark_share(value: np.ndarray, shown: np.ndarray, local: np.ndarray, share: np.ndarray) -> np.ndarray:
    """Share of a cell's seen pixels (`shown`; `share` of each cell's) darker than 0.8 × the value around it
    (`local`, per cell): pores and tie holes of concrete, grout, board joints; a wallpaper's print and paint's
    patchiness are milder."""
    h, w = local.shape
    around = cv2.resize(0.8 * local, value.shape[::-1], interpolation=cv2.INTER_NEAREST)
    dark = ((value < around) & shown).astype(np.float32)
    return block_to(dark, h, w) / np.maximum(share, 1e-6)


def _relative(means: list[np.ndarray], seen: np.ndarray) -> list[np.ndarray]:
    """Value as a ratio to the wall's median, chroma as a difference from it: light and a room's paint change
    the absolute colour, not how a finish differs from the rest of its wall."""
    if not seen.any():
        return [np.ones_like(means[0]), np.zeros_like(means[0]), np.zeros_like(means[0])]
    value, _, chroma_a, chroma_b = means
    return _relative_to(value, chroma_a, chroma_b, colour_medians(value[seen], chroma_a[seen], chroma_b[seen]))


def _relative_to(value: np.ndarray, chroma_a: np.ndarray, chroma_b: np.ndarray, medians: tuple[float, float, float]
                 ) -> list[np.ndarray]:
    return [value / max(medians[0], 1e-3), chroma_a - medians[1], chroma_b - medians[2]]


COLOUR_NAMES = ("value", "chroma_a", "chroma_b")
"""The cell means whose medians over the image the relative descriptors (`RELATIVE_NAMES`) are taken against."""
RELATIVE_NAMES = ("value_rel", "chroma_a_rel", "chroma_b_rel")


def colour_medians(value: np.ndarray, chroma_a: np.ndarray, chroma_b: np.ndarray) -> tuple[float, float, float]:
    """The medians of the seen cells' value and chroma the relative descriptors take: of any order of the cells
    (a median does not depend on it), so of an image's pieces' cells put together as of the image's."""
    return float(np.median(value)), float(np.median(chroma_a)), float(np.median(chroma_b))


def with_medians(features: np.ndarray, medians: tuple[float, float, float]) -> np.ndarray:
    """`features` (columns `NAMES` first) with their relative columns taken against `medians` instead: a piece of
    a large image described as the whole image is (`colour_medians` of the whole image's seen cells)."""
    column = {name: k for k, name in enumerate(NAMES)}
    out = features.copy()
    value, chroma_a, chroma_b = (features[..., column[name]] for name in COLOUR_NAMES)
    relative = _relative_to(value, chroma_a, chroma_b, medians)
    for name, values in zip(RELATIVE_NAMES, relative, strict=True):
        out[..., column[name]] = values
    return out


def surface_pixels(valid: np.ndarray, visible: np.ndarray, depth_mm: np.ndarray) -> np.ndarray:
    """(H, W) bool: the visible wall (no opening) seen within `SURFACE_MM` of its plane."""
    return valid & visible & (np.abs(depth_mm) < SURFACE_MM)  # NaN compares False


def _edges(value: np.ndarray, seen: np.ndarray, axis: int) -> tuple[np.ndarray, np.ndarray]:
    """|difference| of value to the next pixel along `axis` where both were seen, and where that is (the last
    pixel along the axis has no next: 0)."""
    difference = np.zeros_like(value)
    both = np.zeros_like(seen)
    here = (slice(None), slice(None, -1)) if axis == 1 else (slice(None, -1),)
    ahead = (slice(None), slice(1, None)) if axis == 1 else (slice(1, None),)
    # written in place: each temporary image is memory faulted in afresh
    np.minimum(seen[ahead], seen[here], out=both[here])
    np.subtract(value[ahead], value[here], out=difference[here])
    np.abs(difference[here], out=difference[here])
    difference[here] *= both[here]
    return difference, both


def masked_mean(x: np.ndarray, weight: np.ndarray, size: int) -> np.ndarray:
    """Mean of `x` over a size × size neighbourhood, counting only cells of weight 1."""
    total = cv2.boxFilter(x * weight, -1, (size, size), normalize=False, borderType=cv2.BORDER_CONSTANT)
    support = cv2.boxFilter(weight, -1, (size, size), normalize=False, borderType=cv2.BORDER_CONSTANT)
    return total / np.maximum(support, 1.0)
