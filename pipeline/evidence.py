"""The evidence a reviewer judges a proposal on (issue 14): the scan around it in colour and in relief, beside
the library templates of its type and of its runner-up, and the relief profile across it against each
template's. A socket and a switch share one plate outline; the relief level and profile are what tell them
apart (issue 12), so the reviewer sees the same cues the type decision weighed.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from pipeline.library import Template
from pipeline.models import Detection
from pipeline.wallimages import WallImage

_CONTEXT = 2.0
"""The crop is this many times the object's size: its outline and some wall around it."""
_CELL_PX = 168
_RING_PX = 3
"""Width of the wall ring around the object whose median depth is the wall's level there."""
RELIEF_RANGE_MM = (-2.0, 30.0)
"""Relief colour scale (turbo) of the crops and templates: wall blue, plates green to red."""


@dataclass(frozen=True)
class Evidence:
    sheet: np.ndarray
    """(H, W, 3) uint8 RGB: rows of (colour, relief) cells: the scan, then each template."""
    offsets_mm: np.ndarray
    """(N,) position along the horizontal line through the object's centre, mm from the centre."""
    profiles_mm: dict[str, np.ndarray]
    """"scan" and each template's type: relief along that line, mm (NaN where not seen)."""


def _relief(image: WallImage, box: tuple[int, int, int, int], inner: tuple[int, int, int, int]) -> np.ndarray:
    """Relief of the crop `box` (x0, y0, x1, y1 pixels), mm above the wall's level around the object `inner`."""
    x0, y0, x1, y1 = box
    depth = image.depth_mm[y0:y1, x0:x1]
    ix0, iy0, ix1, iy1 = (inner[0] - x0, inner[1] - y0, inner[2] - x0, inner[3] - y0)

    def grown(by: int) -> np.ndarray:
        mask = np.zeros(depth.shape, bool)
        mask[max(iy0 - by, 0) : max(iy1 + by, 0), max(ix0 - by, 0) : max(ix1 + by, 0)] = True
        return mask

    ring = grown(2 * _RING_PX) & ~grown(_RING_PX)
    around = depth[ring & np.isfinite(depth)]
    level = float(np.median(around)) if around.size else 0.0
    return depth - level


def _relief_rgb(relief_mm: np.ndarray) -> np.ndarray:
    low, high = RELIEF_RANGE_MM
    scaled = np.clip((np.nan_to_num(relief_mm, nan=low) - low) / (high - low) * 255, 0, 255).astype(np.uint8)
    rgb = cv2.cvtColor(cv2.applyColorMap(scaled, cv2.COLORMAP_TURBO), cv2.COLOR_BGR2RGB)
    rgb[~np.isfinite(relief_mm)] = 0
    return rgb


def _cell(pixels: np.ndarray | None, title: str, scale: float) -> np.ndarray:
    """A `_CELL_PX` square with the pixels enlarged by `scale` (sharp: nearest), centred, and a title bar."""
    cell = np.full((_CELL_PX, _CELL_PX, 3), 235, np.uint8)
    if pixels is not None and pixels.size:
        height, width = pixels.shape[:2]
        size = (max(1, min(_CELL_PX, round(width * scale))), max(1, min(_CELL_PX - 22, round(height * scale))))
        big = cv2.resize(pixels, size, interpolation=cv2.INTER_NEAREST)
        top, left = 22 + (_CELL_PX - 22 - size[1]) // 2, (_CELL_PX - size[0]) // 2
        cell[top : top + size[1], left : left + size[0]] = big
    else:
        cv2.putText(cell, "no image", (40, 95), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (120, 120, 120), 1, cv2.LINE_AA)
    cell[:20] = 50
    cv2.putText(cell, title[:24], (4, 15), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (255, 255, 255), 1, cv2.LINE_AA)
    return cell


def evidence(detection: Detection, image: WallImage, templates: dict[str, Template], pixel_size_m: float
             ) -> Evidence:
    """The sheet and profiles of `detection` on its wall's orthoimage.

    Args:
        detection: a proposal (or any element) on the wall of `image`.
        image: the wall's orthoimage (depth in mm, + toward the room).
        templates: the library at `pixel_size_m`, by type; the detection's type and its alternatives' are shown
            (a type the library no longer has is left out).
        pixel_size_m: the orthoimage's pixel size.
    """
    height_px, width_px = image.depth_mm.shape
    col, row = detection.u / pixel_size_m, height_px - detection.v / pixel_size_m
    half_w, half_h = detection.width / pixel_size_m / 2, detection.height / pixel_size_m / 2
    inner = (round(col - half_w), round(row - half_h), round(col + half_w), round(row + half_h))
    box = (max(0, round(col - _CONTEXT * half_w)), max(0, round(row - _CONTEXT * half_h)),
           min(width_px, round(col + _CONTEXT * half_w)), min(height_px, round(row + _CONTEXT * half_h)))
    relief = _relief(image, box, inner)
    colour = image.rgb[box[1] : box[3], box[0] : box[2]]
    scale = (_CELL_PX - 24) / max(1, box[2] - box[0], box[3] - box[1])
    rows = [np.hstack([_cell(colour, f"scan: {detection.type}", scale),
                       _cell(_relief_rgb(relief), "scan relief", scale)])]
    centre_row = min(max(round(row) - box[1], 0), relief.shape[0] - 1)
    offsets = (np.arange(box[0], box[2]) + 0.5 - col) * pixel_size_m * 1000
    profiles = {"scan": relief[centre_row].astype(float)}
    shown = [detection.type, *(a.type for a in detection.alternatives[:1])]
    for rank, kind in enumerate(dict.fromkeys(shown)):
        template = templates.get(kind)
        if template is None:
            continue
        label = "its type" if rank == 0 else "runner-up"
        rows.append(np.hstack([_cell(template.colour, f"{label}: {kind}", scale),
                               _cell(_relief_rgb(template.depth_mm), f"{kind} relief", scale)]))
        depth = template.depth_mm
        along = (np.arange(depth.shape[1]) + 0.5 - depth.shape[1] / 2) * pixel_size_m * 1000
        profiles[kind] = np.interp(offsets, along, depth[depth.shape[0] // 2], left=0.0, right=0.0)
    return Evidence(np.vstack(rows), offsets, profiles)
