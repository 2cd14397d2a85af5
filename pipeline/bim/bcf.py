"""BCF issues from a Scan-vs-BIM check (BCF 2.1 or 3.0), written with bcf-client (IfcOpenShell's BCF library).

One topic per missing, displaced or extra element, and per deviation of the check by size (an object of
another size than the design's, one missing from the design, a designed one not found in the scan), with a
viewpoint looking at it and its IfcGuid selected (the design's GlobalId; for a detection the design lacks, the
GlobalId our IFC export gives it), and a snapshot PNG: the wall drawn with the element marked. A detection the
check by size compared is not also an extra device: that check says how it differs, or that it matches.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt

from pipeline import atomic
from pipeline.bim.check import CheckResult
from pipeline.bim.design import Design
from pipeline.bim.ifc import stable_guid
from pipeline.bim.objects import compared_detections
from pipeline.geometry import WallFrame
from pipeline.models import Detection, DetectionsFile

_KINDS = (("missing", "Missing"), ("displaced", "Displaced"), ("extra", "Not in the design"))
_OBJECT_KINDS = (("size_mismatched", "Size differs from the design"), ("missing_from_design", "Not in the design"),
                 ("not_found_in_scan", "Not found in the scan"))
"""The deviations of the check by size (`pipeline.bim.objects`); a matched object is none."""


@dataclass(frozen=True)
class Issue:
    title: str
    description: str
    centre: np.ndarray
    """World metres: where the viewpoint looks."""
    guid: str
    """IfcGuid selected in the viewpoint."""


def check_issues(result: CheckResult, centres: Mapping[str, npt.ArrayLike], project_name: str) -> list[Issue]:
    """One issue per missing, displaced or extra element of a check and per deviation of its check by size.

    Args:
        result: From `pipeline.bim.check.check`.
        centres: GlobalId or detection id → world centre (3,) in metres (`element_centres`), for the rows
            that carry no `center` of their own.
        project_name: Seeds the GlobalId an extra element gets in our IFC export, which its topic selects.

    Returns:
        The issues, missing first, then displaced, extra, of another size, missing from the design and not found
        in the scan.
    """
    compared = compared_detections(result.objects)
    issues = []
    for key, label in _KINDS:
        for row in getattr(result, key):
            if key == "extra" and row["detection"] in compared:
                continue
            guid = row.get("global_id") or stable_guid(project_name, "element", row["detection"])
            centre = np.asarray(row.get("center") or centres[row.get("global_id") or row["detection"]], float)
            issues.append(Issue(f"{label}: {row['type']}", _describe(key, row), centre, guid))
    for key, label in _OBJECT_KINDS:
        for row in result.objects.get(key, []):
            guid = row.get("global_id") or stable_guid(project_name, "element", row["detection"])
            what = row.get("type") or row.get("name") or row["ifc_class"]
            issues.append(Issue(f"{label}: {what}", _describe_object(key, row), np.asarray(row["center"], float),
                                guid))
    return issues


def element_centres(design: Design, detections: DetectionsFile) -> dict[str, np.ndarray]:
    """World centres (3,) in metres of the designed elements by GlobalId and of the detections by id: where
    `check_issues` points each topic's viewpoint."""
    centres = {e.global_id: np.asarray(e.center, float) for e in design.components}
    return centres | {d.id: np.asarray(d.center, float) for d in detections.detections}


def detection_issues(detections: Sequence[Detection], project_name: str) -> list[Issue]:
    """One issue per surveyed element, selecting the GlobalId our IFC export gives it: for review elsewhere."""
    return [Issue(f"Surveyed {d.type} ({d.status})", f"Detection {d.id} {_where(d)}, score {d.score:.2f}, "
                  f"source {d.source}.", np.asarray(d.center, float), stable_guid(project_name, "element", d.id))
            for d in detections]


def _where(detection: Detection) -> str:
    return f"on wall {detection.wall}" if detection.wall is not None else "standing on the floor"


def write_bcf(path: Path, issues: Sequence[Issue], walls: Sequence[dict], *, version: str = "3.0",
              project_name: str = "asis survey") -> int:
    """Write a BCF file with one topic per issue (a viewpoint at it, its element selected, a snapshot).

    Args:
        path: The `.bcf` file, written atomically (nothing is left behind when it fails).
        issues: From `check_issues` or `detection_issues`.
        walls: Wall records (DESIGN.md §4.4) the snapshots draw the nearest of.
        version: "2.1" or "3.0".
        project_name: The BCF project's name.

    Returns:
        The number of topics written.

    Raises:
        WriteError: The file could not be written.
    """
    if version == "2.1":
        from bcf.v2 import bcfxml, visinfo
    else:
        from bcf.v3 import bcfxml, visinfo  # type: ignore[no-redef]  # the same API, one version up
    bcf = bcfxml.BcfXml.create_new(project_name)
    for issue in issues:
        topic = bcf.add_topic(issue.title, issue.description, "asis", "Issue", "Open")
        viewpoint = visinfo.VisualizationInfoHandler.create_from_point_and_guids(issue.centre, issue.guid)
        viewpoint.snapshot = _snapshot(issue.centre, walls, issue.title)
        topic.add_visinfo_handler(viewpoint, snapshot_filename=f"{viewpoint.guid}.png")
    with atomic.atomic_path(path) as temporary:
        bcf.save(temporary)
    return len(issues)


def _describe(key: str, row: dict) -> str:
    if key == "displaced":
        return (f"Designed element {row['global_id']} was found {row['d1_mm']:+.0f} mm along the wall and "
                f"{row['d2_mm']:+.0f} mm vertically from its designed place (detection {row['detection']}).")
    if key == "missing":
        return f"Designed element {row['global_id']} was not found in the scans."
    return f"Detection {row['detection']} matches no element of the design."


def _describe_object(key: str, row: dict) -> str:
    size = _size_text(row["size_mm"])
    if key == "size_mismatched":
        difference = ", ".join(f"{d:+.0f}" for d in row["size_difference_mm"])
        return (f"Detection {row['detection']} ({row['type']}, {size} mm) is near designed {row['ifc_class']} "
                f"{row['global_id']} ({_size_text(row['design_size_mm'])} mm) but differs by {difference} mm "
                "(width, depth, height).")
    if key == "missing_from_design":
        return (f"Detection {row['detection']} ({row['type']}, {size} mm) matches no designed element by size "
                "nearby.")
    return f"Designed {row['ifc_class']} {row['global_id']} ({size} mm) was not found in the scans."


def _size_text(size_mm: Sequence[float]) -> str:
    return " × ".join(f"{s:.0f}" for s in size_mm)


def _snapshot(centre: np.ndarray, walls: Sequence[dict], title: str) -> bytes:
    """The nearest wall as a grey rectangle with the element marked: enough to see where to look."""
    image = np.full((300, 500, 3), 245, np.uint8)
    wall = min(walls, key=lambda w: abs(WallFrame.from_wall(w).depth_of(centre)), default=None)
    if wall is not None:
        scale = min(460 / wall["width"], 220 / wall["height"])
        top = 40 + int(220 - wall["height"] * scale)
        cv2.rectangle(image, (20, top), (20 + int(wall["width"] * scale), 260), (200, 200, 200), -1)
        u, v, _ = WallFrame.from_wall(wall).to_wall(centre)
        point = (20 + int(u * scale), 260 - int(v * scale))
        cv2.circle(image, point, 9, (30, 30, 220), 3)
        cv2.putText(image, wall["id"], (24, top + 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (80, 80, 80), 1, cv2.LINE_AA)
    cv2.putText(image, title, (12, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (40, 40, 40), 1, cv2.LINE_AA)
    ok, png = cv2.imencode(".png", image)
    return png.tobytes()
