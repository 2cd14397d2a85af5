"""Drawing in millimetres: the object models are described once in mm and rendered at any scale.

Colour and depth images share one convention: origin at the top-left of the object's front as seen from the
room, x to the right, y down, so a render is directly an orthoimage template (DESIGN.md §3).
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

_SHIFT = 4  # cv2 fixed-point bits: sub-pixel accurate shapes at coarse scales


class Canvas:
    """An image of `size_mm` at `mm_per_px`, drawn with shapes given in millimetres."""

    def __init__(self, size_mm: tuple[float, float], mm_per_px: float, channels: int, fill: Sequence[float]):
        self.mm_per_px = mm_per_px
        width = max(1, round(size_mm[0] / mm_per_px))
        height = max(1, round(size_mm[1] / mm_per_px))
        shape = (height, width, channels) if channels > 1 else (height, width)
        self.image = np.empty(shape, np.float32)
        self.image[...] = fill if channels > 1 else fill[0]

    def _px(self, points_mm: np.ndarray) -> np.ndarray:
        # A pixel c covers [c, c + 1) × mm_per_px; cv2 puts integer coordinates at pixel centres.
        pixels = np.asarray(points_mm, np.float64) / self.mm_per_px - 0.5
        return np.rint(pixels * (1 << _SHIFT)).astype(np.int32)

    def _value(self, value: Sequence[float] | float) -> tuple[float, ...]:
        return tuple(value) if isinstance(value, Sequence) else (float(value),)

    def rect(self, x0: float, y0: float, x1: float, y1: float, value: Sequence[float] | float) -> None:
        self.poly([(x0, y0), (x1, y0), (x1, y1), (x0, y1)], value)

    def poly(self, points_mm: Sequence[tuple[float, float]], value: Sequence[float] | float) -> None:
        cv2.fillPoly(self.image, [self._px(np.array(points_mm))], self._value(value), cv2.LINE_AA, _SHIFT)

    def circle(self, cx: float, cy: float, r: float, value: Sequence[float] | float) -> None:
        centre = tuple(int(c) for c in self._px(np.array([cx, cy])))
        radius = int(round(r / self.mm_per_px * (1 << _SHIFT)))
        cv2.circle(self.image, centre, radius, self._value(value), -1, cv2.LINE_AA, _SHIFT)

    def line(self, points_mm: Sequence[tuple[float, float]], width_mm: float, value: Sequence[float] | float) -> None:
        thickness = max(1, round(width_mm / self.mm_per_px))
        cv2.polylines(self.image, [self._px(np.array(points_mm))], False, self._value(value), thickness,
                      cv2.LINE_AA, _SHIFT)


def bevel(size_mm: tuple[float, float], mm_per_px: float, depth_mm: float, edge_mm: float,
          bevel_mm: float) -> np.ndarray:
    """Depth of a plate whose front is `depth_mm` proud, sloping to `edge_mm` over `bevel_mm` at its rim."""
    canvas = Canvas(size_mm, mm_per_px, 1, [1.0])
    inner = np.pad(canvas.image, 1, constant_values=0).astype(np.uint8)
    distance = cv2.distanceTransform(inner, cv2.DIST_L2, 5)[1:-1, 1:-1] * mm_per_px
    ramp = np.clip(distance / max(bevel_mm, 1e-6), 0.0, 1.0)
    return (edge_mm + (depth_mm - edge_mm) * ramp).astype(np.float32)
