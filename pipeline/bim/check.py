"""Scan-vs-BIM (DESIGN.md §4.1 `asis check`): designed components found, displaced or missing; extra ones.

A designed element is *found* when a detection of the same type lies within the tolerance of it (distance
along the face of the detection's wall), *displaced*
when the nearest one of its type lies beyond the tolerance but within `displaced_factor` times it (it was
mounted elsewhere on the wall), else *missing*; detections matched to no designed element are *extra*.
Pairs are taken closest first. Δ1 is the horizontal offset along the wall (along the detection's wall u when
known), Δ2 the vertical one, both in mm. Rejected detections are ignored.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pipeline.bim.design import Design
from pipeline.geometry import WallFrame, in_plane, in_plane_distance
from pipeline.models import Detection, DetectionsFile

DISPLACED_FACTOR = 10.0
SIZE_TOLERANCE_M = 0.05
_SKEW_ALLOWANCE_M = 0.2
COLOUR_TOLERANCE = 20


@dataclass
class CheckResult:
    found: list[dict]
    displaced: list[dict]
    missing: list[dict]
    extra: list[dict]
    skipped: list[str]
    walls: dict[str, dict] = field(default_factory=dict)
    """Scanned wall id → the designed wall it lies on (GlobalId) and the components the design puts on it."""
    warnings: list[str] = field(default_factory=list)

    def report(self) -> dict:
        return {"found": self.found, "displaced": self.displaced, "missing": self.missing, "extra": self.extra,
                "skipped": self.skipped, "walls": self.walls, "warnings": self.warnings}


def check(design: Design, detections: DetectionsFile, tolerance_mm: float = 50.0,
          colours: dict[str, tuple[int, int, int]] | None = None) -> CheckResult:
    """Compare the designed components with the detections (module docstring: found, displaced, missing, extra).

    Args:
        design: the as-designed model (`read_design`), world metres.
        detections: a detections file (DESIGN.md §4.4), validated on reading; its walls give each detection's
            wall frame (u for Δ1). Rejected detections are ignored.
        tolerance_mm: in-plane distance within which a detection of the same type is *found*; up to
            `DISPLACED_FACTOR` times it, *displaced*.
        colours: detection id → mean RGB 0–255 from the orthoimages (when a project is checked); with it the
            retrieval of the crane paper also requires colours within ±20 per channel of the design's style.

    Returns a `CheckResult` whose `report()` is the contract report (Δ1, Δ2 in mm), with each scanned wall
    matched to the designed wall it lies on.
    """
    walls = {w["id"]: w for w in detections.walls}
    kept = [d for d in detections.detections if d.status != "rejected"]
    reach = tolerance_mm / 1000 * DISPLACED_FACTOR
    pairs = []
    for i, element in enumerate(design.components):
        for j, det in enumerate(kept):
            if det.type != element.type or not _same_size(element, det) or not _same_colour(
                    element, (colours or {}).get(det.id)):
                continue
            distance = in_plane_distance(np.asarray(det.center), element.center, walls.get(det.wall))
            if distance <= reach:
                pairs.append((distance, i, j))
    used_design, used_detection = set(), set()
    found: list[dict] = []
    displaced: list[dict] = []
    for distance, i, j in sorted(pairs):
        if i in used_design or j in used_detection:
            continue
        used_design.add(i)
        used_detection.add(j)
        element, det = design.components[i], kept[j]
        d1, d2 = _offsets(element.center, det, walls)
        row = {"global_id": element.global_id, "type": element.type, "detection": det.id, "d1_mm": round(d1, 1),
               "d2_mm": round(d2, 1), **_where(det, walls)}
        (found if distance * 1000 <= tolerance_mm else displaced).append(row)
    missing = [{"global_id": e.global_id, "type": e.type, "center": [round(float(c), 4) for c in e.center],
                **({"storey": e.storey} if e.storey is not None else {})}
               for i, e in enumerate(design.components) if i not in used_design]
    extra = [{"detection": d.id, "type": d.type, "center": list(d.center), **_where(d, walls)}
             for j, d in enumerate(kept) if j not in used_detection]
    result = CheckResult(found, displaced, missing, extra, list(design.skipped))
    _match_walls(result, design, detections.walls)
    return result


def _where(det: Detection, walls: dict[str, dict]) -> dict[str, str]:
    """The scanned storey and room of a detection (its wall's, else its own), for the rows that have them."""
    wall = walls.get(det.wall, {})
    found = {"storey": wall.get("storey", det.storey), "room": wall.get("room", det.room)}
    return {key: value for key, value in found.items() if value is not None}


def _match_walls(result: CheckResult, design: Design, walls: list[dict]) -> None:
    """Each scanned wall to the designed wall whose box holds its centre line, and what the design puts on it."""
    for wall in walls:
        origin, u, normal = (np.asarray(wall[k], float) for k in ("origin", "u", "normal"))
        middle = origin + u * wall["width"] / 2 + np.array([0.0, 0.0, wall["height"] / 2])
        best, best_distance = None, np.inf
        for designed in design.walls:
            if designed.size is None:
                continue
            low, high = designed.center - designed.size / 2, designed.center + designed.size / 2
            gap = float(np.linalg.norm(np.maximum(0.0, np.maximum(low - middle, middle - high))))
            if gap < 0.3 and gap < best_distance:
                best, best_distance = designed, gap
        expected = [e for e in design.components if abs((e.center - origin) @ normal) < 0.35
                    and -0.1 <= (e.center - origin) @ u <= wall["width"] + 0.1]
        result.walls[wall["id"]] = {"design_wall": None if best is None else best.global_id,
                                    "designed_components": sorted(e.type for e in expected)}
        if best is None:
            result.warnings.append(f"scanned wall {wall['id']} matches no designed wall")


def _same_size(element, det: Detection) -> bool:
    """Retrieval by size (crane paper): height within ±50 mm; width within ±50 mm of the designed box's
    horizontal extent, which an axis-aligned box of an element on a skew wall may exceed by its depth."""
    if element.size is None:
        return True
    horizontal = float(max(element.size[0], element.size[1]))
    return (abs(float(element.size[2]) - det.height) <= SIZE_TOLERANCE_M
            and det.width - SIZE_TOLERANCE_M <= horizontal <= det.width + SIZE_TOLERANCE_M + _SKEW_ALLOWANCE_M)


def _same_colour(element, colour: tuple[int, int, int] | None) -> bool:
    if element.colour is None or colour is None:
        return True
    return all(abs(a - b) <= COLOUR_TOLERANCE for a, b in zip(element.colour, colour))


def _offsets(design_center: np.ndarray, det: Detection, walls: dict[str, dict]) -> tuple[float, float]:
    offset = np.asarray(det.center) - design_center
    wall = walls.get(det.wall)
    if wall is not None:
        horizontal = float(WallFrame.from_wall(wall).to_wall_offset(offset)[0])
    else:
        horizontal = float(np.linalg.norm(offset[:2]))
    return horizontal * 1000, float(offset[2]) * 1000


def as_is_moves(result: CheckResult, design: Design, detections: DetectionsFile
                ) -> tuple[list[tuple[str, np.ndarray]], list[Detection]]:
    """What turns the design into the as-is model (`pipeline.bim.ifc.as_is_copy`).

    Returns:
        (GlobalId, offset) for every found or displaced element: the world offset (3,) in metres from its
        designed centre to its detection, along the face of the detection's wall (a body's centre stands off
        the face, a detection's lies on it); and the extra detections, to add as new elements.
    """
    by_id = {d.id: d for d in detections.detections}
    designed = {e.global_id: e.center for e in design.components}
    walls = {w["id"]: w for w in detections.walls}
    moves = []
    for row in result.found + result.displaced:
        detection = by_id[row["detection"]]
        offset = np.asarray(detection.center, float) - designed[row["global_id"]]
        moves.append((row["global_id"], in_plane(offset, walls.get(detection.wall))))
    return moves, [by_id[row["detection"]] for row in result.extra]


def detection_colours(detections: DetectionsFile, backgrounds: dict[str, np.ndarray], pixel_size_m: float
                      ) -> dict[str, tuple[int, int, int]]:
    """The mean colour under each detection's box, for the colour retrieval of `check`.

    Args:
        detections: Detections with their wall frame position (`u`, `v`, `width`, `height` in metres).
        backgrounds: Wall id → normalised orthoimage, RGB uint8 (H, W, 3), row 0 at the wall's top.
        pixel_size_m: The orthoimages' pixel edge, metres.

    Returns:
        Detection id → mean (R, G, B) 0–255, for the detections whose box covers pixels of their wall.
    """
    colours = {}
    for det in detections.detections:
        image = backgrounds.get(det.wall)
        if image is None:
            continue
        height = image.shape[0]
        c0, c1 = int((det.u - det.width / 2) / pixel_size_m), int((det.u + det.width / 2) / pixel_size_m)
        r0 = int(height - (det.v + det.height / 2) / pixel_size_m)
        r1 = int(height - (det.v - det.height / 2) / pixel_size_m)
        patch = image[max(r0, 0) : max(r1, 0), max(c0, 0) : max(c1, 0)]
        if patch.size:
            mean = patch.reshape(-1, 3).mean(axis=0)
            colours[det.id] = (int(mean[0]), int(mean[1]), int(mean[2]))
    return colours
