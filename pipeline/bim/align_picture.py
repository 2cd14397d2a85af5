"""A plan view of an alignment, to judge it at a glance: the design's wall faces and the moved scanned walls
from above, each scanned wall labelled with its residual, with a scale bar (cv2 drawing, PNG bytes).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import cv2
import numpy as np

from pipeline.bim.align import Alignment
from pipeline.bim.face_match import ScanFaces
from pipeline.bim.surfaces import DesignSurfaces
from pipeline.report import encode_png

DESIGN_BGR = (170, 120, 60)
"""Design faces: steel blue."""
FITTED_BGR = (40, 160, 40)
LOOSE_BGR = (0, 140, 255)
UNMATCHED_BGR = (40, 40, 220)
"""Scanned walls: green within `GOOD_MM`, orange beyond, red where no design face matched."""
GOOD_MM = 10.0
MARGIN_M = 1.5
"""Around the moved scans; design faces beyond it are not drawn (a site's other buildings)."""
FONT = cv2.FONT_HERSHEY_SIMPLEX
FOOTER_PX = 80
"""Below the plan: the scale bar, the legend and the figures."""


def plan_picture(alignment: Alignment, scan_walls: Sequence[Mapping[str, Any] | Any], surfaces: DesignSurfaces,
                 *, max_px: int = 1600, labels: bool = True) -> bytes:
    """PNG bytes: the design's wall faces (blue) and the scanned walls moved by `alignment.matrix` (green,
    orange past 10 mm, red unmatched) seen from above, north (+Y) up, residuals in mm, a scale bar.

    Args:
        alignment: from `align_to_design` or `measure_alignment` for these walls.
        scan_walls: the scanned walls, as given to it (scan frame).
        surfaces: the design.
        max_px: the longer side of the picture, pixels.
        labels: print each wall's residual next to it.
    """
    walls = ScanFaces.of(scan_walls)
    matrix = alignment.matrix
    start = walls.origin @ matrix[:3, :3].T + matrix[:3, 3]
    end = start + walls.width[:, None] * (walls.u @ matrix[:3, :3].T)
    inward = walls.normal @ matrix[:3, :3].T
    faces = surfaces.faces
    face_start = faces.normal[:, :2] * faces.offset[:, None] + faces.u[:, :2] * faces.s_range[:, :1]
    face_end = faces.normal[:, :2] * faces.offset[:, None] + faces.u[:, :2] * faces.s_range[:, 1:]
    ends = np.concatenate([start[:, :2], end[:, :2]]) if len(walls) else face_start
    low, high = ends.min(axis=0) - MARGIN_M, ends.max(axis=0) + MARGIN_M
    near = np.all((np.minimum(face_start, face_end) <= high) & (np.maximum(face_start, face_end) >= low), axis=1)
    span = np.maximum(high - low, 1.0)
    scale = (max_px - 1) / float(span.max())
    width, height = (int(np.ceil(s * scale)) + 1 for s in span)
    footer = FOOTER_PX
    image = np.full((height + footer, width, 3), 255, np.uint8)

    def px(point: np.ndarray) -> tuple[int, int]:
        return int(round((point[0] - low[0]) * scale)), int(round((high[1] - point[1]) * scale))

    for a, b in zip(face_start[near], face_end[near]):
        cv2.line(image, px(a), px(b), DESIGN_BGR, 3, cv2.LINE_AA)
    for k, fit in enumerate(alignment.walls[:len(walls)]):
        if not walls.vertical[k]:
            continue
        colour = UNMATCHED_BGR if fit.residual_mm is None else (
            FITTED_BGR if fit.residual_mm <= GOOD_MM else LOOSE_BGR)
        cv2.line(image, px(start[k]), px(end[k]), colour, 2, cv2.LINE_AA)
        if labels:
            text = f"{fit.id} " + ("no match" if fit.residual_mm is None else f"{fit.residual_mm:.1f} mm")
            middle = (start[k] + end[k]) / 2 + inward[k] * (16 / scale)
            x, y = px(middle)
            cv2.putText(image, text, (x - 7 * len(text) // 2, y + 5), FONT, 0.45, colour, 1, cv2.LINE_AA)
    _scale_bar(image, scale, height)
    rms = "-" if alignment.rms_mm is None else f"{alignment.rms_mm:.1f} mm"
    lines = [f"design blue; scans green (<= {GOOD_MM:.0f} mm), orange, red (no match)",
             f"overlap {100 * alignment.overlap:.0f} %, RMS {rms}, yaw {alignment.yaw_deg:.2f} deg"]
    for k, line in enumerate(lines):
        cv2.putText(image, line, (10, height + 44 + 18 * k), FONT, _fitting(line, width - 20), (0, 0, 0), 1,
                    cv2.LINE_AA)
    return encode_png(image)


def _fitting(text: str, width_px: int, scale: float = 0.45) -> float:
    """The font scale (at most `scale`) at which `text` fits in `width_px`."""
    (text_px, _), _ = cv2.getTextSize(text, FONT, scale, 1)
    return scale * min(1.0, width_px / max(text_px, 1))


def _scale_bar(image: np.ndarray, scale: float, top: int) -> None:
    """A bar of a round length (1, 2 or 5 × 10^k m) about a tenth of the picture's width, bottom left."""
    target = image.shape[1] / 10 / scale
    length = min((m * 10.0**e for e in range(-1, 5) for m in (1, 2, 5) if m * 10.0**e >= target),
                 default=target)
    x0, y = 10, top + 16
    x1 = x0 + int(round(length * scale))
    cv2.line(image, (x0, y), (x1, y), (0, 0, 0), 2)
    for x in (x0, x1):
        cv2.line(image, (x, y - 5), (x, y + 5), (0, 0, 0), 2)
    cv2.putText(image, f"{length:g} m", (x1 + 8, y + 5), FONT, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
