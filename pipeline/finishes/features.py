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
    seen = surface[crop].astype(np.float32)
    hsv = cv2.cvtColor(np.ascontiguousarray(rgb[crop]), cv2.COLOR_RGB2HSV_FULL).astype(np.float32) / 255.0
    hue = hsv[..., 0] * (2 * np.pi)
    value, saturation = hsv[..., 2], hsv[..., 1]
    depth = np.where(surface[crop], np.nan_to_num(depth_mm[crop]), 0.0).astype(np.float32)
    edge_u, edge_u_seen = _edges(value, seen, axis=1)
    edge_v, edge_v_seen = _edges(value, seen, axis=0)

    def block(x: np.ndarray) -> np.ndarray:
        """Mean over each cell: INTER_AREA at a whole factor is exact, and far faster than a reshape-sum."""
        return cv2.resize(x, (w, h), interpolation=cv2.INTER_AREA).reshape(h, w)

    saturation_seen = saturation * seen
    planes = [seen, value * seen, saturation_seen, saturation_seen * np.cos(hue), saturation_seen * np.sin(hue),
              value**2 * seen, saturation * saturation_seen, edge_u, edge_u_seen, edge_v, edge_v_seen, depth,
              depth**2]
    if h == 0 or w == 0:
        cells = np.zeros((h, w, len(planes)), np.float32)
    else:
        cells = np.stack([block(plane) for plane in planes], axis=-1)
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
    dark = _dark_share(value, seen, masked_mean(means[0], weight, 3), cell_px, block)
    darks = [dark, masked_mean(dark, weight, max(CONTEXT_CELLS))]
    patterns = [block_to(energy, h, w) for energy in _pattern_energies(value, seen)] if h and w else []
    patterns += [masked_mean(x, weight, max(CONTEXT_CELLS)) for x in patterns]
    features = np.stack(own + context + _relative(means, count > 0) + darks + patterns, axis=-1).astype(np.float32)
    return features, count.astype(np.int32)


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
        size = 2 * pitch_px + 1
        for theta in (0.0, np.pi / 2):  # stripes across u (varying along u), then across v
            even = cv2.getGaborKernel((size, size), 0.5 * pitch_px, theta, pitch_px, 1.0, 0.0)
            odd = cv2.getGaborKernel((size, size), 0.5 * pitch_px, theta, pitch_px, 1.0, np.pi / 2)
            even -= even.mean()
            responses = [cv2.filter2D(relative, cv2.CV_32F, k.astype(np.float32)) for k in (even, odd)]
            energies.append(np.hypot(*responses) / float(np.abs(even).sum()))
    return energies


def _dark_share(value: np.ndarray, seen: np.ndarray, local: np.ndarray, cell_px: int, block) -> np.ndarray:
    """Share of a cell's seen pixels darker than 0.8 × the value around it: pores and tie holes of concrete,
    grout, board joints; a wallpaper's print and paint's patchiness are milder."""
    around = np.repeat(np.repeat(local, cell_px, axis=0), cell_px, axis=1)
    dark = (value < 0.8 * around).astype(np.float32) * seen
    return block(dark) / np.maximum(block(seen), 1e-6)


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


def colour_means(rgb: np.ndarray, surface: np.ndarray, *, cell_px: int = CELL_PX) -> tuple[np.ndarray, np.ndarray]:
    """Per cell, the `COLOUR_NAMES` means of `cell_features` ((h, w, 3) float32, the same numbers) and its surface
    pixels seen ((h, w) int32): what the medians need, without the texture's cost."""
    h, w = grid_shape(rgb.shape, cell_px)
    crop = (slice(0, h * cell_px), slice(0, w * cell_px))
    seen = surface[crop].astype(np.float32)
    hsv = cv2.cvtColor(np.ascontiguousarray(rgb[crop]), cv2.COLOR_RGB2HSV_FULL).astype(np.float32) / 255.0
    hue = hsv[..., 0] * (2 * np.pi)
    saturation_seen = hsv[..., 1] * seen
    planes = [seen, hsv[..., 2] * seen, saturation_seen * np.cos(hue), saturation_seen * np.sin(hue)]
    if h == 0 or w == 0:
        return np.zeros((h, w, 3), np.float32), np.zeros((h, w), np.int32)
    share, *sums = (block_to(plane, h, w) for plane in planes)
    n = np.maximum(share, 1e-6)
    return np.stack([total / n for total in sums], axis=-1), np.rint(share * cell_px**2).astype(np.int32)


def surface_pixels(valid: np.ndarray, visible: np.ndarray, depth_mm: np.ndarray) -> np.ndarray:
    """(H, W) bool: the visible wall (no opening) seen within `SURFACE_MM` of its plane."""
    return valid & visible & (np.abs(np.nan_to_num(depth_mm, nan=1e3)) < SURFACE_MM)


def _edges(value: np.ndarray, seen: np.ndarray, axis: int) -> tuple[np.ndarray, np.ndarray]:
    """|difference| of value to the next pixel along `axis` where both were seen, and where that is (the last
    pixel along the axis has no next: 0)."""
    difference = np.zeros_like(value)
    both = np.zeros_like(seen)
    if axis == 1:
        both[:, :-1] = np.minimum(seen[:, 1:], seen[:, :-1])
        difference[:, :-1] = np.abs(value[:, 1:] - value[:, :-1]) * both[:, :-1]
    else:
        both[:-1] = np.minimum(seen[1:], seen[:-1])
        difference[:-1] = np.abs(value[1:] - value[:-1]) * both[:-1]
    return difference, both


def masked_mean(x: np.ndarray, weight: np.ndarray, size: int) -> np.ndarray:
    """Mean of `x` over a size × size neighbourhood, counting only cells of weight 1."""
    total = cv2.boxFilter(x * weight, -1, (size, size), normalize=False, borderType=cv2.BORDER_CONSTANT)
    support = cv2.boxFilter(weight, -1, (size, size), normalize=False, borderType=cv2.BORDER_CONSTANT)
    return total / np.maximum(support, 1.0)
