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

from pipeline.bim.design import Design, DesignElement
from pipeline.bim.objects import DETECTION_OUTCOMES, check_objects
from pipeline.errors import AsisError
from pipeline.geometry import WallFrame, in_plane, in_plane_distance
from pipeline.models import Detection, DetectionsFile

DISPLACED_FACTOR = 10.0
DISPLACED_REACH_M = 1.0
"""At least this far along the face a detection of its type makes a designed element *displaced* rather than
missing: devices are moved by a socket's width or a door's (0.3–0.8 m on surveyed buildings)."""
SIZE_TOLERANCE_M = 0.05
COLOUR_TOLERANCE = 20
_FACE_REACH_M = 0.35
"""A designed body's centre stands off the face by up to half its depth; beyond this it is on another face."""
_SEEN_MARGIN_M = 0.05
_SEEN_DEPTH_M = 0.1
"""A designed position within this of a scanned face (and inside its extent) was seen by the scans."""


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
    not_checked: list[dict] = field(default_factory=list)
    """Design elements of no library type (what each is, and why it fits none)."""
    not_seen: list[dict] = field(default_factory=list)
    """Designed components on walls (or parts of walls) the scans did not see: neither found nor missing."""
    coverage: list[dict] = field(default_factory=list)
    """Each designed wall: its file, storey and the share of its length a scanned face lies on."""
    objects: dict = field(default_factory=dict)
    """Unknown and free-standing detections retrieved from the design by size (`pipeline.bim.objects`)."""

    def report(self) -> dict:
        return {"found": self.found, "displaced": self.displaced, "missing": self.missing, "extra": self.extra,
                "not_checked": self.not_checked, "not_seen": self.not_seen, "skipped": self.skipped,
                "walls": self.walls, "coverage": self.coverage, "summary": self.summary(),
                "warnings": self.warnings, "objects": self.objects}

    def summary(self) -> dict[str, dict[str, dict[str, int]]]:
        """Counts of each outcome per storey and room (rows without one under '?')."""
        counts: dict[str, dict[str, dict[str, int]]] = {}
        for outcome in ("found", "displaced", "missing", "extra", "not_seen", "not_checked"):
            for row in getattr(self, outcome):
                storey = row.get("storey") or row.get("design_storey") or "?"
                room = counts.setdefault(storey, {}).setdefault(row.get("room") or "?", {})
                room[outcome] = room.get(outcome, 0) + 1
        return counts


def check(design: Design, detections: DetectionsFile, tolerance_mm: float = 50.0,
          colours: dict[str, tuple[int, int, int]] | None = None) -> CheckResult:
    """Compare the designed components with the detections (module docstring: found, displaced, missing, extra).

    Args:
        design: the as-designed model (`read_design`), world metres.
        detections: a detections file (DESIGN.md §4.4), validated on reading; its walls give each detection's
            wall frame (u for Δ1). Rejected detections are ignored.
        tolerance_mm: in-plane distance within which a detection of the same type is *found*; up to
            `DISPLACED_FACTOR` times it (at least `DISPLACED_REACH_M`), *displaced*.
        colours: detection id → mean RGB 0–255 from the orthoimages (when a project is checked); with it the
            retrieval of the crane paper also requires colours within ±20 per channel of the design's style.

    Returns a `CheckResult` whose `report()` is the contract report (Δ1, Δ2 in mm), with each scanned wall
    matched to the designed wall it lies on.
    """
    walls = {w["id"]: w for w in detections.walls}
    # free-standing objects are no wall devices: they are retrieved by size with the unknowns (`check_objects`)
    kept = [d for d in detections.detections if d.status != "rejected" and d.wall is not None]
    reach = max(tolerance_mm / 1000 * DISPLACED_FACTOR, DISPLACED_REACH_M)
    pairs = []
    centres = np.array([d.center for d in kept], float).reshape(-1, 3)
    by_type: dict[str, list[int]] = {}
    for j, det in enumerate(kept):
        by_type.setdefault(det.type, []).append(j)
    of_type = {kind: np.asarray(indices) for kind, indices in by_type.items()}
    for i, element in enumerate(design.components):
        candidates = [of_type[kind] for kind in element.types if kind in of_type]
        if not candidates:
            continue
        near = np.concatenate(candidates)
        # a cheap bound first: the in-plane distance is never more than the straight one
        near = near[np.linalg.norm(centres[near] - element.center, axis=1) <= reach + _FACE_REACH_M]
        for j in near.tolist():
            det = kept[j]
            if not _same_size(element, det) or not _same_colour(element, (colours or {}).get(det.id)) \
                    or not _same_face(element, det, walls.get(det.wall)):
                continue
            distance = in_plane_distance(centres[j], element.center, walls.get(det.wall))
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
        row = {"global_id": element.global_id, "type": det.type, "detection": det.id, "d1_mm": round(d1, 1),
               "d2_mm": round(d2, 1), **_where(det, walls), **_design_side(element)}
        (found if distance * 1000 <= tolerance_mm else displaced).append(row)
    missing: list[dict] = []
    not_seen: list[dict] = []
    for i, element in enumerate(design.components):
        if i in used_design:
            continue
        seen_on = _seen_on(element, detections.walls)
        row = {"global_id": element.global_id, "type": element.type,
               "center": [round(float(c), 4) for c in element.center], **_design_side(element)}
        if seen_on is None:
            not_seen.append(row)
        else:
            missing.append({**row, **{k: v for k in ("storey", "room") if (v := seen_on.get(k)) is not None}})
    extra = [{"detection": d.id, "type": d.type, "center": list(d.center), **_where(d, walls)}
             for j, d in enumerate(kept) if j not in used_detection]
    result = CheckResult(found, displaced, missing, extra, list(design.skipped),
                         not_checked=[_not_checked_row(e) for e in design.not_checked], not_seen=not_seen,
                         coverage=wall_coverage(design, detections.walls))
    result.objects = check_objects(design, detections, taken={row["global_id"] for row in found + displaced})
    by_id = {d.id: d for d in detections.detections}
    for outcome in DETECTION_OUTCOMES:
        for row in result.objects[outcome]:
            row.update(_where(by_id[row["detection"]], walls))
    _match_walls(result, design, detections.walls)
    placed = any(w.size is not None for w in design.walls)
    if placed and result.walls and not any(w["design_wall"] for w in result.walls.values()):
        raise AsisError(f"none of the {len(result.walls)} scanned walls lies on a designed wall: the scans are not "
                        "in the design's coordinates (align them first: asis align PROJECT --design …)")
    return result


def _design_side(element: DesignElement) -> dict:
    """What the design says of an element, for its report row: its file, storey and how it was typed."""
    row = {"file": element.file, "typed_by": element.typing.rule, "type_confidence": element.typing.confidence,
           "type_reason": element.typing.reason}
    if len(element.types) > 1:
        row["types"] = list(element.types)
    if element.storey is not None:
        row["design_storey"] = element.storey
    if element.axis_offset_m is not None:
        row["axis_offset_mm"] = round(element.axis_offset_m * 1000, 1)
    return {key: value for key, value in row.items() if value not in ("", None)}


def _not_checked_row(element: DesignElement) -> dict:
    return {"global_id": element.global_id, "ifc_class": element.ifc_class, "name": element.name,
            "reason": element.typing.reason, "center": [round(float(c), 4) for c in element.center],
            **({"file": element.file} if element.file else {}),
            **({"design_storey": element.storey} if element.storey is not None else {})}


def _seen_on(element: DesignElement, walls: list[dict]) -> dict | None:
    """The scanned wall whose face holds the element's position (on the face it is seen from, when the design
    says which), else None: the scans did not see where it is."""
    best, best_gap = None, np.inf
    for wall in walls:
        frame = WallFrame.from_wall(wall)
        if element.face_normal is not None and float(np.asarray(wall["normal"]) @ element.face_normal) < 0.9:
            continue
        u, v, depth = (float(x) for x in frame.to_wall(element.center))
        inside = -_SEEN_MARGIN_M <= u <= wall["width"] + _SEEN_MARGIN_M and \
            -_SEEN_MARGIN_M <= v <= wall["height"] + _SEEN_MARGIN_M
        reach = _SEEN_DEPTH_M if element.face_normal is not None else _SEEN_DEPTH_M + 0.2
        if inside and abs(depth) <= reach and abs(depth) < best_gap:
            best, best_gap = wall, abs(depth)
    return best


def wall_coverage(design: Design, walls: list[dict]) -> list[dict]:
    """Each straight designed wall with the share of its length that a scanned face lies on (either side)."""
    if walls:
        normals, origins, us = (np.array([w[k] for w in walls], float) for k in ("normal", "origin", "u"))
        widths = np.array([w["width"] for w in walls], float)
    rows = []
    for designed in design.walls:
        axis = designed.axis
        if axis is None or axis.length <= 0:
            continue
        spans: list[tuple[float, float]] = []
        if walls:
            parallel = np.abs(normals @ axis.normal) >= 0.95
            on_face = np.abs(np.abs((origins - axis.middle) @ axis.normal) - axis.thickness / 2) <= _SEEN_DEPTH_M
            start = (origins - axis.middle) @ axis.along
            end = start + widths * (us @ axis.along)
            low = np.maximum(np.minimum(start, end), -axis.length / 2)
            high = np.minimum(np.maximum(start, end), axis.length / 2)
            chosen = parallel & on_face & (high > low)
            spans = list(zip(low[chosen].tolist(), high[chosen].tolist()))
        rows.append({"global_id": designed.global_id, "file": designed.file, "storey": designed.storey,
                     "length_m": round(axis.length, 3), "seen_share": round(_union_length(spans) / axis.length, 3)})
    return rows


def _union_length(spans: list[tuple[float, float]]) -> float:
    total, reach = 0.0, -np.inf
    for low, high in sorted(spans):
        if high > reach:
            total += high - max(low, reach)
            reach = high
    return total


def _where(det: Detection, walls: dict[str, dict]) -> dict[str, str]:
    """The scanned storey and room of a detection (its wall's, else its own), for the rows that have them."""
    wall = walls.get(det.wall, {}) if det.wall is not None else {}
    found = {"storey": wall.get("storey", det.storey), "room": wall.get("room", det.room)}
    return {key: value for key, value in found.items() if value is not None}


def _match_walls(result: CheckResult, design: Design, walls: list[dict]) -> None:
    """Each scanned wall to the designed wall whose box holds its centre line, and what the design puts on it
    (vectorised over designed walls and components: a building has thousands of each)."""
    boxed = [w for w in design.walls if w.size is not None]
    lows = np.array([w.center - w.size / 2 for w in boxed]).reshape(-1, 3)  # type: ignore[operator]
    highs = np.array([w.center + w.size / 2 for w in boxed]).reshape(-1, 3)  # type: ignore[operator]
    centres = np.array([e.center for e in design.components], float).reshape(-1, 3)
    for wall in walls:
        origin, u, normal = (np.asarray(wall[k], float) for k in ("origin", "u", "normal"))
        middle = origin + u * wall["width"] / 2 + np.array([0.0, 0.0, wall["height"] / 2])
        gaps = np.linalg.norm(np.maximum(0.0, np.maximum(lows - middle, middle - highs)), axis=1)
        best = int(np.argmin(gaps)) if len(gaps) and gaps.min() < 0.3 else None
        along = (centres - origin) @ u
        on_it = (np.abs((centres - origin) @ normal) < 0.35) & (along >= -0.1) & (along <= wall["width"] + 0.1)
        result.walls[wall["id"]] = {"design_wall": None if best is None else boxed[best].global_id,
                                    "designed_components": sorted(design.components[k].type
                                                                  for k in np.flatnonzero(on_it))}
        if best is None:
            result.warnings.append(f"scanned wall {wall['id']} matches no designed wall")


def _same_face(element: DesignElement, det: Detection, wall: dict | None) -> bool:
    """The detection's wall face is the one the element is seen from: facing the same way when the design says
    which, and its plane within reach of the element (a switch back to back with another on the far side of a
    partition is a few cm away in plan but on another face)."""
    if wall is None:
        return True
    normal = np.asarray(wall["normal"], float)
    if element.face_normal is not None and float(normal @ element.face_normal) < 0.7:
        return False
    depth = abs(float((element.center - np.asarray(det.center, float)) @ normal))
    return depth <= (_SEEN_DEPTH_M if element.face_normal is not None else _FACE_REACH_M)


def _same_size(element, det: Detection) -> bool:
    """Retrieval by size (crane paper): height within ±50 mm; width within ±50 mm of the designed box's longer
    side in plan (its oriented box: a plate standing off its wall by less than its width)."""
    if element.size is None:
        return True
    return (abs(float(element.size[2]) - det.height) <= SIZE_TOLERANCE_M
            and abs(float(element.size[0]) - det.width) <= SIZE_TOLERANCE_M)


def _same_colour(element, colour: tuple[int, int, int] | None) -> bool:
    if element.colour is None or colour is None:
        return True
    return all(abs(a - b) <= COLOUR_TOLERANCE for a, b in zip(element.colour, colour))


def _offsets(design_center: np.ndarray, det: Detection, walls: dict[str, dict]) -> tuple[float, float]:
    offset = np.asarray(det.center) - design_center
    wall = walls.get(det.wall) if det.wall is not None else None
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
        image = backgrounds.get(det.wall) if det.wall is not None else None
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
