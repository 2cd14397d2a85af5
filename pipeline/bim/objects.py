"""Scan-vs-BIM by size (crane seed's last step, "retrieve from the database by size ± 5 cm"; issue 15).

Unknown mounted objects (`pipeline.unknowns`: a box of measured width, height and depth on its wall) and
free-standing detections (`pipeline.freestanding`: an upright box) are compared with the as-designed elements
of `Design.objects` by their bounding box. A designed element near a detection (its centre within
`OBJECT_REACH_M`, on the same storey) whose box agrees within `SIZE_TOLERANCE_M` on each axis, the footprint
either way round, is its *match*; a near one of another but comparable size (each axis within the tolerance
or a factor of `COMPARABLE_RATIO`) is *size-mismatched* (the differences given); a detection with neither is
*missing from the design*; designed furniture and proxies where the scans looked that no detection matched
are *not found in the scan*. Pairs are taken closest first, those
whose sizes agree before the others. The designed boxes come from `pipeline.bim.design` (IfcOpenShell's
geometry in world metres, least-area rectangle in plan).
"""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass

import numpy as np

from pipeline.bim.design import Design, DesignElement, DesignStorey
from pipeline.models import UNKNOWN, Detection, DetectionsFile

SIZE_TOLERANCE_M = 0.05
"""The crane paper's retrieval tolerance, on each axis."""
OBJECT_REACH_M = 0.5
"""A designed element whose box centre is within this of a detection's is near it. Furniture and mounted
objects are moved by tens of centimetres between design and handover, while neighbours of one kind (desks in a
row, radiators under windows, cabinets side by side) stand 0.6 m or more apart centre to centre: so a detection
is paired with its own element, never its neighbour's, and the size test says whether it is the designed one."""
COMPARABLE_RATIO = 2.0
"""A designed element more than twice or less than half the detection's size on an axis (beyond the
tolerance) is another thing near it, not it at another size: the telephone outlet behind a cabinet."""
DETECTION_OUTCOMES = ("matched", "size_mismatched", "missing_from_design")
"""The `objects` rows that stand for a detection (`not_found_in_scan` rows are designed elements)."""
STOREY_SLACK_M = 0.3
"""A detection's foot this far below a storey's elevation is still on it (a floor finish, a slab's top)."""


@dataclass(frozen=True)
class _Scanned:
    """A detection as a box: centre (3,) world metres, footprint (2,) along its own axes, height (m)."""

    detection: Detection
    center: np.ndarray
    footprint: np.ndarray
    height: float


def check_objects(design: Design, detections: DetectionsFile, *, taken: Collection[str] = ()) -> dict:
    """Unknown and free-standing detections against the designed elements by size (module docstring).

    Args:
        design: the as-designed model (`read_design` / `read_federation`); its `objects` are the candidates.
        detections: the detections file; rejected detections are ignored, unknowns without a measured depth too.
        taken: GlobalIds the device check (`pipeline.bim.check.check`) already paired with a detection.

    Returns the report's `objects` entry: `matched` and `size_mismatched` rows (detection, GlobalId, class,
    name, distance and sizes in mm, `size_difference_mm` detection − design along the detection's width,
    depth and height), `missing_from_design` (detections) and `not_found_in_scan` (designed furniture and
    proxies, other than the typed components the device check reports, within the scanned walls' extent),
    with the tolerances used.
    """
    walls = {w["id"]: w for w in detections.walls}
    scanned = [s for d in detections.detections if (s := _scanned(d, walls)) is not None]
    candidates = [e for e in design.objects if e.global_id not in taken]
    centres = np.array([e.center for e in candidates], float).reshape(-1, 3)
    sizes = np.array([e.size for e in candidates], float).reshape(-1, 3)
    pairs = []
    for j, item in enumerate(scanned):
        storey = _storey_at(float(item.center[2]) - item.height / 2, design.storeys)
        distances = np.linalg.norm(centres - item.center, axis=1)
        for i in np.flatnonzero(distances <= OBJECT_REACH_M).tolist():
            if storey is None or candidates[i].storey is None or candidates[i].storey == storey:
                difference = _difference(item, sizes[i])
                fits = bool(np.abs(difference).max() <= SIZE_TOLERANCE_M + 1e-9)
                if fits or _comparable(item, difference):
                    pairs.append((not fits, float(distances[i]), i, j, difference))
    used_design: set[int] = set()
    used_scanned: set[int] = set()
    rows: dict[str, list[dict]] = {"matched": [], "size_mismatched": []}
    for mismatched, distance, i, j, difference in sorted(pairs, key=lambda p: p[:4]):
        if i in used_design or j in used_scanned:
            continue
        used_design.add(i)
        used_scanned.add(j)
        rows["size_mismatched" if mismatched else "matched"].append(
            _pair_row(scanned[j], candidates[i], distance, difference))
    devices = {e.global_id for e in design.components}
    missing = [_detection_row(s) for j, s in enumerate(scanned) if j not in used_scanned]
    absent = [_design_row(e) for i, e in enumerate(candidates)
              if i not in used_design and e.furnishing and e.global_id not in devices
              and _within_scans(e.center, detections.walls)]
    return {**rows, "missing_from_design": missing, "not_found_in_scan": absent,
            "size_tolerance_mm": SIZE_TOLERANCE_M * 1000, "reach_m": OBJECT_REACH_M}


def compared_detections(objects: dict) -> set[str]:
    """Ids of the detections an `objects` entry (`check_objects`) pairs or reports: for these it, not the device
    check's `extra`, says how the scan and the design differ (an unknown is always extra to the devices)."""
    return {row["detection"] for key in DETECTION_OUTCOMES for row in objects.get(key, [])}


def _scanned(det: Detection, walls: dict[str, dict]) -> _Scanned | None:
    """A free-standing detection's box; an unknown's box stands out of its wall by its depth (its `center` is on
    the wall plane, a designed body's in its middle)."""
    if det.status == "rejected":
        return None
    if det.box is not None:
        box = det.box
        return _Scanned(det, np.asarray(box.center, float), np.array(box.size[:2], float), float(box.size[2]))
    if det.type != UNKNOWN or det.depth is None:
        return None
    wall = walls.get(det.wall) if det.wall is not None else None
    normal = np.zeros(3) if wall is None else np.asarray(wall["normal"], float)
    center = np.asarray(det.center, float) + normal * det.depth / 2
    return _Scanned(det, center, np.array([det.width, det.depth]), float(det.height))


def _difference(item: _Scanned, size: np.ndarray) -> np.ndarray:
    """Detection − design (3,) metres along the detection's footprint axes and height, the designed footprint
    (longer, shorter side) taken the way round that fits best."""
    options = [np.array([*(item.footprint - footprint), item.height - size[2]])
               for footprint in (size[:2], size[1::-1])]
    return min(options, key=lambda option: float(np.abs(option).max()))


def _comparable(item: _Scanned, difference: np.ndarray) -> bool:
    """Each axis within the tolerance or within `COMPARABLE_RATIO` of the detection's size."""
    scanned = np.array([*item.footprint, item.height])
    designed = scanned - difference
    close = np.abs(difference) <= SIZE_TOLERANCE_M
    ratio = np.maximum(scanned, 1e-6) / np.maximum(designed, 1e-6)
    return bool(np.all(close | ((ratio <= COMPARABLE_RATIO) & (ratio >= 1 / COMPARABLE_RATIO))))


def _storey_at(z: float, storeys: list[DesignStorey]) -> str | None:
    """The designed storey a foot at height `z` stands on: the highest whose elevation is below it; None when the
    design gives no elevations (then distance alone decides)."""
    below = [s for s in storeys if s.elevation is not None and s.elevation <= z + STOREY_SLACK_M]
    return max(below, key=lambda s: s.elevation or 0.0).name if below else None


def _within_scans(center: np.ndarray, walls: list[dict]) -> bool:
    """Inside the box the scanned walls span (plan and height): elsewhere the scans cannot say it is absent."""
    if not walls:
        return False
    corners = []
    for wall in walls:
        origin, u = np.asarray(wall["origin"], float), np.asarray(wall["u"], float)
        corners += [origin, origin + u * wall["width"] + np.array([0.0, 0.0, wall["height"]])]
    low, high = np.min(corners, axis=0), np.max(corners, axis=0)
    return bool(np.all(center >= low - 0.05) and np.all(center <= high + 0.05))


def _mm(values: np.ndarray) -> list[float]:
    return [round(float(v) * 1000, 1) + 0.0 for v in values]  # + 0.0: no "-0.0" in the report


def _detection_row(item: _Scanned) -> dict:
    det = item.detection
    return {"detection": det.id, "type": det.type, "center": [round(float(c), 4) for c in item.center],
            "size_mm": _mm(np.array([*item.footprint, item.height]))}


def _design_row(element: DesignElement) -> dict:
    assert element.size is not None  # Design.objects all have geometry
    row = {"global_id": element.global_id, "ifc_class": element.ifc_class, "name": element.name,
           "center": [round(float(c), 4) for c in element.center], "size_mm": _mm(element.size),
           "file": element.file, "design_storey": element.storey}
    return {key: value for key, value in row.items() if value not in ("", None)}


def _pair_row(item: _Scanned, element: DesignElement, distance: float, difference: np.ndarray) -> dict:
    assert element.size is not None
    scanned = np.array([*item.footprint, item.height])
    design_row = _design_row(element)
    return {**_detection_row(item), "global_id": element.global_id, "ifc_class": element.ifc_class,
            "name": element.name, "distance_mm": round(distance * 1000, 1),
            "design_size_mm": _mm(scanned - difference), "size_difference_mm": _mm(difference),
            **{k: design_row[k] for k in ("file", "design_storey") if k in design_row}}
