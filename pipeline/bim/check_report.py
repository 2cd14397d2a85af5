"""The Scan-vs-BIM summary: Markdown and HTML with one picture per scanned wall.

Picture colours: found green, displaced orange (at the measured place), missing blue (at the designed place),
extra red; the objects compared by size (`pipeline.bim.objects`) likewise: matched green, of another size
orange, missing from the design red, a designed one not found in the scan blue, each drawn on the wall it stands
in front of (a free-standing object's box is moved onto that wall's plane).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from pipeline import atomic
from pipeline.bim.check import CheckResult
from pipeline.bim.design import Design
from pipeline.bim.objects import compared_detections
from pipeline.geometry import WallFrame
from pipeline.models import DetectionsFile
from pipeline.report import (
    BLUE,
    GREEN,
    RED,
    Mark,
    encode_png,
    figures_html,
    figures_markdown,
    html_text,
    markdown_text,
    picture_name,
    wall_picture,
)

ORANGE = (0, 140, 255)
_OUTCOMES = ("found", "displaced", "missing", "extra", "not_seen", "not_checked")
_OBJECT_OUTCOMES = ("matched", "size_mismatched", "missing_from_design", "not_found_in_scan")
"""Unknown and free-standing detections against the design by size (`pipeline.bim.objects`)."""


def write_check_report(folder: Path, result: CheckResult, design: Design, detections: DetectionsFile,
                       backgrounds: dict[str, np.ndarray] | None = None, pixel_size_m: float = 0.005) -> None:
    """Write check.md, check.html and one picture per scanned wall into `folder`, all at once.

    Args:
        folder: The summary folder; built beside it and moved in when complete, so a failure (a full disk)
            leaves it as it was. Other files in it are kept.
        result: From `pipeline.bim.check.check`.
        design: The design checked against.
        detections: The detections file checked; its walls get a picture each.
        backgrounds: Wall id → RGB uint8 orthoimage (H, W, 3) drawn under the marks.
        pixel_size_m: The orthoimages' pixel edge, metres.

    Raises:
        WriteError: The summary could not be written.
    """
    marks = _marks(result, design, detections)
    counts = {k: len(getattr(result, k)) for k in _OUTCOMES}
    files = ", ".join(markdown_text(f) for f in design.files) or markdown_text(design.schema)
    lines = ["# Scan-vs-BIM check", "", f"Design: {files} ({markdown_text(design.schema)}), "
             f"{len(design.components)} components of a library type, {len(design.not_checked)} not checked, "
             f"{len(design.walls)} walls.", "", "| storey | room | " + " | ".join(_OUTCOMES) + " |",
             "|---|---|" + "---|" * len(_OUTCOMES),
             *(f"| {markdown_text(storey)} | {markdown_text(room)} | "
               + " | ".join(str(tally.get(k, 0)) for k in _OUTCOMES) + " |"
               for storey, rooms in sorted(result.summary().items()) for room, tally in sorted(rooms.items())),
             "| all | | " + " | ".join(str(counts[k]) for k in _OUTCOMES) + " |", ""]
    lines += [f"- {item}" for item in _items(result, markdown_text)]
    lines += ["", *figures_markdown(detections.walls)]
    body = "".join(f"<li>{item}</li>" for item in _items(result, html_text))
    with atomic.atomic_folder(folder) as work:
        for index, wall in enumerate(detections.walls):
            picture = wall_picture(wall, marks, (backgrounds or {}).get(wall["id"]), pixel_size_m)
            atomic.write_bytes(work / picture_name(index), encode_png(picture))
        atomic.write_text(work / "check.md", "\n".join(lines) + "\n")
        atomic.write_text(work / "check.html", "<!doctype html><meta charset='utf-8'><title>Scan-vs-BIM</title>"
                          f"<h1>Scan-vs-BIM check</h1><p>{html_text(counts)}</p><ul>{body}</ul>"
                          f"{figures_html(detections.walls)}\n")


def _items(result: CheckResult, text: Callable[[object], str]) -> list[str]:
    """The displaced, missing and extra rows, the objects compared by size and the warnings, one line each, user
    text through `text`."""
    items = [f"{key}: {text(row.get('type', row.get('ifc_class')))} "
             + ", ".join(f"{text(k)} {text(v)}" for k, v in row.items() if k != "type")
             for key in ("displaced", "missing", "extra", "not_seen", "not_checked") for row in getattr(result, key)]
    items += [f"object {key.replace('_', ' ')}: {text(row.get('type', row.get('ifc_class')))} "
              + ", ".join(f"{text(k)} {text(v)}" for k, v in row.items() if k != "type")
              for key in _OBJECT_OUTCOMES for row in result.objects.get(key, [])]
    return items + [f"warning: {text(w)}" for w in result.warnings + result.skipped]


def _marks(result: CheckResult, design: Design, detections: DetectionsFile) -> list[Mark]:
    by_id = {d.id: d for d in detections.detections}
    designed = {e.global_id: e for e in design.components}

    def detected(row: dict, colour: tuple[int, int, int], label: str) -> Mark:
        det = by_id[row["detection"]]
        return Mark(det.center, (det.width, det.height), colour, label)

    marks = [detected(r, GREEN, f"found {r['type']}") for r in result.found]
    marks += [detected(r, ORANGE, f"displaced {r['type']} {r['d1_mm']:+.0f}/{r['d2_mm']:+.0f} mm")
              for r in result.displaced]
    marks += [Mark(r["center"], _size(designed[r["global_id"]]), BLUE, f"missing {r['type']}")
              for r in result.missing]
    compared = compared_detections(result.objects)
    marks += [detected(r, RED, f"extra {r['type']}") for r in result.extra if r["detection"] not in compared]
    return marks + _object_marks(result.objects, detections.walls)


def _object_marks(objects: dict, walls: list[dict]) -> list[Mark]:
    """The check by size's rows as marks on the wall each stands in front of, the box's width and height."""
    def mark(row: dict, colour: tuple[int, int, int], label: str) -> Mark:
        size = row["size_mm"]
        return Mark(_onto_wall(np.asarray(row["center"], float), walls), (size[0] / 1000, size[2] / 1000), colour,
                    label)

    marks = [mark(r, GREEN, f"matched {r['type']}") for r in objects.get("matched", [])]
    marks += [mark(r, ORANGE, f"{r['type']} size " + "/".join(f"{d:+.0f}" for d in r["size_difference_mm"]) + " mm")
              for r in objects.get("size_mismatched", [])]
    marks += [mark(r, RED, f"not designed {r['type']}") for r in objects.get("missing_from_design", [])]
    return marks + [mark(r, BLUE, f"not found {r.get('name') or r['ifc_class']}")
                    for r in objects.get("not_found_in_scan", [])]


def _onto_wall(centre: np.ndarray, walls: list[dict]) -> tuple[float, ...]:
    """`centre` moved onto the plane of the nearest wall it stands in front of (within its ends, below its head), so a
    free-standing object is drawn where one sees it against that wall; unchanged when it is in front of none."""
    best: tuple[float, np.ndarray] | None = None
    for wall in walls:
        u, v, out = WallFrame.from_wall(wall).to_wall(centre)
        in_front = 0.0 <= u <= wall["width"] and 0.0 <= v <= wall["height"] and out >= -0.05
        if in_front and (best is None or out < best[0]):
            best = (float(out), centre - float(out) * np.asarray(wall["normal"], float))
    return tuple(centre if best is None else best[1])


def _size(element) -> tuple[float, float]:
    if element.size is None:
        return 0.1, 0.1
    return float(max(element.size[0], element.size[1])), float(element.size[2])
