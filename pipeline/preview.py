"""Preview sheets of wall orthoimages: what people look at first when something is wrong.

One PNG per wall, four panels stacked: colour as scanned, normalised colour, depth colour-mapped (turbo,
−30 … +60 mm, black where not seen), and the visible-wall mask with openings outlined and flash highlights
marked.
"""

from __future__ import annotations

import cv2
import numpy as np

from pipeline.wallimages import WallImage

DEPTH_RANGE_MM = (-30.0, 60.0)
_OPENING_COLOURS = {"door": (0, 140, 255), "window": (255, 200, 0)}  # BGR


def wall_sheet(image: WallImage, pixel_size_m: float) -> np.ndarray:
    """(H·4 + titles, W, 3) BGR sheet for `cv2.imwrite`."""
    low, high = DEPTH_RANGE_MM
    depth = cv2.cvtColor(depth_rgb(image), cv2.COLOR_RGB2BGR)
    mask = np.zeros_like(depth)
    mask[image.valid] = (90, 90, 90)
    mask[image.visible] = (220, 220, 220)
    mask[image.highlights] = (255, 0, 255)
    height = image.valid.shape[0]
    for opening in image.record.openings:
        corner0 = (int(opening.u0 / pixel_size_m), height - int(opening.v1 / pixel_size_m))
        corner1 = (int(opening.u1 / pixel_size_m), height - 1 - int(opening.v0 / pixel_size_m))
        cv2.rectangle(mask, corner0, corner1, _OPENING_COLOURS[opening.kind], 3)
        cv2.putText(mask, opening.kind, (corner0[0] + 6, corner0[1] + 30), cv2.FONT_HERSHEY_SIMPLEX, 0.9,
                    _OPENING_COLOURS[opening.kind], 2, cv2.LINE_AA)
    record = image.record
    panels = [
        (cv2.cvtColor(image.rgb_raw, cv2.COLOR_RGB2BGR), f"{record.id}: colour as scanned"),
        (cv2.cvtColor(image.rgb, cv2.COLOR_RGB2BGR), "normalised colour (stations balanced, light flattened, "
                                                      "highlights inpainted)"),
        (depth, f"depth from the wall plane, {low:g} (blue) to +{high:g} mm (red)"),
        (mask, f"visible wall (light), openings outlined, highlights magenta; {record.width:.2f} x "
               f"{record.height:.2f} m"),
    ]
    return np.vstack([np.vstack([_title(text, panel.shape[1]), panel]) for panel, text in panels])


def depth_rgb(image: WallImage) -> np.ndarray:
    """(H, W, 3) uint8 RGB: depth from the wall plane in turbo over DEPTH_RANGE_MM, black where not seen."""
    low, high = DEPTH_RANGE_MM
    scaled = np.clip((np.nan_to_num(image.depth_mm, nan=low) - low) / (high - low) * 255, 0, 255).astype(np.uint8)
    depth = cv2.cvtColor(cv2.applyColorMap(scaled, cv2.COLORMAP_TURBO), cv2.COLOR_BGR2RGB)
    depth[~image.valid] = 0
    return depth


def _title(text: str, width: int) -> np.ndarray:
    bar = np.full((34, width, 3), 40, np.uint8)
    cv2.putText(bar, text, (8, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (255, 255, 255), 1, cv2.LINE_AA)
    return bar
