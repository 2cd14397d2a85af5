"""What the review app draws over a wall's orthoimage (or a storey's floor on the plan): its finish map as a
translucent RGBA image, with the legend (finish → colour, `classes.LEGEND` or `classes.FLOOR_LEGEND`). Pure arrays
in and out; the app decides where to show them.
"""

from __future__ import annotations

import cv2
import numpy as np

from pipeline.finishes.classes import FLOOR_LEGEND, LEGEND
from pipeline.finishes.record import FinishMap


def finish_overlay(
    finish_map: FinishMap,
    *,
    shape: tuple[int, int] | None = None,
    opacity: float = 0.45,
    outline_px: int = 2,
) -> tuple[np.ndarray, dict[str, tuple[int, int, int]]]:
    """An RGBA image of the finish map and the legend of the finishes it shows.

    Args:
        finish_map: one wall's (or floor's) finish map.
        shape: (H, W) of the orthoimage to lay it on (nearest-neighbour upsampling of the cells); default one
            pixel per cell.
        opacity: alpha of a region's fill, 0–1; cells without a finish are fully transparent.
        outline_px: width of the opaque line drawn along region borders (0: none), in output pixels.

    Returns:
        (H, W, 4) uint8 RGBA, and finish → RGB of the finishes present, in the map's palette order.
    """
    if not 0.0 <= opacity <= 1.0:
        raise ValueError(f"opacity must be within 0–1, not {opacity}")
    labels = finish_map.labels
    classes = finish_map.classes()
    if shape is not None:
        labels = _resize(labels, shape)
        classes = _resize(classes, shape)
    colours: dict[str, tuple[int, int, int]] = {str(k): v for k, v in (*LEGEND.items(), *FLOOR_LEGEND.items())}
    palette = np.zeros((len(finish_map.palette) + 1, 4), np.uint8)
    for k, name in enumerate(finish_map.palette, start=1):
        palette[k, :3] = colours[name]
        palette[k, 3] = int(round(opacity * 255))
    rgba = palette[classes]
    if outline_px > 0 and labels.size:
        border = _borders(labels, outline_px)
        rgba[border, 3] = 255
    present = {int(k) for k in np.unique(classes) if k > 0}
    legend = {name: colours[name] for k, name in enumerate(finish_map.palette, start=1) if k in present}
    return rgba, legend


def _resize(cells: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Cells stretched to (H, W), nearest neighbour (each output pixel takes the cell it falls in)."""
    rows = np.minimum((np.arange(shape[0]) * cells.shape[0]) // max(shape[0], 1), cells.shape[0] - 1)
    cols = np.minimum((np.arange(shape[1]) * cells.shape[1]) // max(shape[1], 1), cells.shape[1] - 1)
    return cells[rows[:, None], cols[None, :]]


def _borders(labels: np.ndarray, width_px: int) -> np.ndarray:
    """Pixels of a labelled region within `width_px` of another label."""
    as_float = labels.astype(np.float32)
    kernel = np.ones((2 * width_px + 1, 2 * width_px + 1), np.uint8)
    differs = cv2.dilate(as_float, kernel) != cv2.erode(as_float, kernel)
    return differs & (labels > 0)
