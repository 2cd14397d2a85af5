"""A library entry made from one scanned object (issue 15 part 2): its colour and depth templates cropped from
its wall's orthoimages, its size from its measured box, so the next run finds the others like it.

The crop is the detection's box at the orthoimage's scale (`mm_per_px` = the pixel size), colour as
normalised for recognition, depth as the relief recognition correlates (`pipeline.depth.protrusion`).
"""

from __future__ import annotations

import numpy as np

from pipeline.depth import protrusion
from pipeline.library import LibraryError, check_object_name
from pipeline.models import Detection, LibraryEntry
from pipeline.wallimages import WallImage

MIN_SEEN = 0.5
"""A crop with less of its box scanned than this has no template worth matching."""


def entry_from_crop(image: WallImage, detection: Detection, name: str, *,
                    ifc_class: str = "IfcBuildingElementProxy", predefined_type: str = "USERDEFINED"
                    ) -> tuple[LibraryEntry, np.ndarray, np.ndarray]:
    """The library entry of the object `detection` shows on `image`, with its templates.

    Args:
        image: the orthoimage of the detection's wall.
        detection: the object (an `unknown` one, typically): its centre and box in the wall frame, metres.
        name: the new object's name (`check_object_name`).
        ifc_class, predefined_type: how exports write it.

    Returns (entry, colour (h, w, 3) uint8, depth (h, w) float32 mm) for `pipeline.library.add_template`.
    Raises `LibraryError` for a bad name, a detection of another wall, a box outside the image or smaller
    than 2 × 2 pixels, or a box mostly unscanned.
    """
    check_object_name(name)
    if detection.wall != image.record.id:
        raise LibraryError(f"{name}: the element is on wall {detection.wall!r}, not on {image.record.id!r}")
    pixel = image.pixel_size_m
    rows, columns = image.rgb.shape[:2]
    width, height = round(detection.width / pixel), round(detection.height / pixel)
    left = round(detection.u / pixel - width / 2)
    top = round(rows - detection.v / pixel - height / 2)
    if min(width, height) < 2:
        raise LibraryError(f"{name}: a {detection.width * 1000:.0f} × {detection.height * 1000:.0f} mm box is "
                           "smaller than 2 × 2 pixels of the scan; resize it first")
    if left < 0 or top < 0 or left + width > columns or top + height > rows:
        raise LibraryError(f"{name}: the element's box reaches past its wall's scan; move or resize it first")
    window = (slice(top, top + height), slice(left, left + width))
    seen = image.valid[window] & image.visible[window]
    if seen.mean() < MIN_SEEN:
        raise LibraryError(f"{name}: only {seen.mean():.0%} of the element's box was scanned; a template needs "
                           f"{MIN_SEEN:.0%}")
    depth = protrusion(image.depth_mm, image.visible)[window].astype(np.float32)
    depth_mm = detection.depth * 1000 if detection.depth is not None else float(np.percentile(depth, 95))
    mm_per_px = pixel * 1000
    entry = LibraryEntry(name=name, ifc_class=ifc_class, predefined_type=predefined_type,
                         size_mm=(round(detection.width * 1000, 1), round(detection.height * 1000, 1),
                                  round(depth_mm, 1)), mm_per_px=mm_per_px,
                         colour=f"{name}_colour.png", depth=f"{name}_depth.npy")
    return entry, np.ascontiguousarray(image.rgb[window]), depth
