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

import cv2
import numpy as np

CELL_PX = 4
"""Orthoimage pixels per cell side: the seed's 4 × 4 window."""
SURFACE_MM = 15.0
"""Pixels this close to the plane show the wall's own surface (tile and glass noise included; objects stand
proud of it, and openings lie behind it)."""
CONTEXT_CELLS = (3, 7)
"""Neighbourhoods (cells per side) whose statistics join each cell's own."""
NAMES: tuple[str, ...] = (
    "seen", "value", "saturation", "chroma_a", "chroma_b", "value_std", "saturation_std", "edge_u", "edge_v",
    "depth_mm", "depth_std_mm",
    *[f"{name}_{k}" for k in CONTEXT_CELLS for name in ("value", "saturation", "chroma_a", "chroma_b",
                                                           "value_std", "value_spread", "edge_u", "edge_v",
                                                           "depth_std_mm")],
)
"""Feature names, in column order (used to check that a stored training set matches this code)."""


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
    chroma_a, chroma_b = saturation * np.cos(hue), saturation * np.sin(hue)
    depth = np.where(surface[crop], np.nan_to_num(depth_mm[crop]), 0.0).astype(np.float32)
    edge_u, edge_u_seen = _edges(value, seen, axis=1)
    edge_v, edge_v_seen = _edges(value, seen, axis=0)

    def block(x: np.ndarray) -> np.ndarray:
        return x.reshape(h, cell_px, w, cell_px).sum(axis=(1, 3))

    count = block(seen)
    n = np.maximum(count, 1.0)
    means = [block(x * seen) / n for x in (value, saturation, chroma_a, chroma_b)]
    value_std = np.sqrt(np.maximum(block(value**2 * seen) / n - means[0] ** 2, 0.0))
    saturation_std = np.sqrt(np.maximum(block(saturation**2 * seen) / n - means[1] ** 2, 0.0))
    edges = [block(edge_u) / np.maximum(block(edge_u_seen), 1.0), block(edge_v) / np.maximum(block(edge_v_seen), 1.0)]
    depth_mean = block(depth) / n
    depth_std = np.sqrt(np.maximum(block(depth**2) / n - depth_mean**2, 0.0))
    own = [count / cell_px**2, *means, value_std, saturation_std, *edges, depth_mean, depth_std]
    weight = (count > 0).astype(np.float32)
    context = []
    for size in CONTEXT_CELLS:
        local = [_masked_mean(x, weight, size) for x in (*means, value_std)]
        spread = np.sqrt(np.maximum(_masked_mean(means[0] ** 2, weight, size) - local[0] ** 2, 0.0))
        context += [*local, spread, *[_masked_mean(e, weight, size) for e in edges],
                    _masked_mean(depth_std, weight, size)]
    features = np.stack(own + context, axis=-1).astype(np.float32)
    return features, count.astype(np.int32)


def surface_pixels(valid: np.ndarray, visible: np.ndarray, depth_mm: np.ndarray) -> np.ndarray:
    """(H, W) bool: the visible wall (no opening) seen within `SURFACE_MM` of its plane."""
    return valid & visible & (np.abs(np.nan_to_num(depth_mm, nan=1e3)) < SURFACE_MM)


def _edges(value: np.ndarray, seen: np.ndarray, axis: int) -> tuple[np.ndarray, np.ndarray]:
    """|difference| of value between neighbours along `axis` where both were seen, and where that is."""
    difference = np.abs(np.diff(value, axis=axis))
    both = np.minimum(np.take(seen, range(1, seen.shape[axis]), axis=axis),
                      np.take(seen, range(seen.shape[axis] - 1), axis=axis))
    pad = [(0, 0), (0, 0)]
    pad[axis] = (0, 1)
    return np.pad(difference * both, pad), np.pad(both, pad)


def _masked_mean(x: np.ndarray, weight: np.ndarray, size: int) -> np.ndarray:
    """Mean of `x` over a size × size neighbourhood, counting only cells of weight 1."""
    total = cv2.boxFilter(x * weight, -1, (size, size), normalize=False, borderType=cv2.BORDER_CONSTANT)
    support = cv2.boxFilter(weight, -1, (size, size), normalize=False, borderType=cv2.BORDER_CONSTANT)
    return total / np.maximum(support, 1.0)
