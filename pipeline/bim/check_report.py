"""The Scan-vs-BIM summary: Markdown and HTML with one picture per scanned wall.

Picture colours: found green, displaced orange (at the measured place), missing blue (at the designed place),
extra red.
"""

from __future__ import annotations

import html
from pathlib import Path

import cv2
import numpy as np

from pipeline import atomic
from pipeline.bim.check import CheckResult
from pipeline.bim.design import Design
from pipeline.models import DetectionsFile
from pipeline.report import BLUE, GREEN, RED, Mark, wall_picture

ORANGE = (0, 140, 255)


def write_check_report(folder: Path, result: CheckResult, design: Design, detections: DetectionsFile,
                       backgrounds: dict[str, np.ndarray] | None = None, pixel_size_m: float = 0.005) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    by_id = {d.id: d for d in detections.detections}
    designed = {e.global_id: e for e in design.components}
    marks = [Mark(by_id[r["detection"]].center, (by_id[r["detection"]].width, by_id[r["detection"]].height), GREEN,
                  f"found {r['type']}") for r in result.found]
    marks += [Mark(by_id[r["detection"]].center, (by_id[r["detection"]].width, by_id[r["detection"]].height),
                   ORANGE, f"displaced {r['type']} {r['d1_mm']:+.0f}/{r['d2_mm']:+.0f} mm") for r in result.displaced]
    marks += [Mark(r["center"], _size(designed[r["global_id"]]), BLUE, f"missing {r['type']}")
              for r in result.missing]
    marks += [Mark(r["center"], (by_id[r["detection"]].width, by_id[r["detection"]].height), RED,
                   f"extra {r['type']}") for r in result.extra]
    for wall in detections.walls:
        picture = wall_picture(wall, marks, (backgrounds or {}).get(wall["id"]), pixel_size_m)
        ok, png = cv2.imencode(".png", picture)
        atomic.write_bytes(folder / f"{wall['id']}.png", png.tobytes())
    counts = {k: len(getattr(result, k)) for k in ("found", "displaced", "missing", "extra")}
    lines = ["# Scan-vs-BIM check", "", f"Design: {design.schema}, {len(design.components)} components, "
             f"{len(design.walls)} walls.", "", "| found | displaced | missing | extra |", "|---|---|---|---|",
             f"| {counts['found']} | {counts['displaced']} | {counts['missing']} | {counts['extra']} |", ""]
    for key in ("displaced", "missing", "extra"):
        for row in getattr(result, key):
            lines.append(f"- {key}: {row['type']} " + ", ".join(f"{k} {v}" for k, v in row.items() if k != "type"))
    lines += ["", *[f"- warning: {w}" for w in result.warnings + result.skipped], ""]
    lines += [f"![{w['id']}]({w['id']}.png)" for w in detections.walls]
    atomic.write_text(folder / "check.md", "\n".join(lines) + "\n")
    body = "".join(f"<li>{html.escape(line[2:])}</li>" for line in lines if line.startswith("- "))
    figures = "".join(f'<figure><img src="{w["id"]}.png" style="max-width:100%"><figcaption>{w["id"]}'
                      "</figcaption></figure>" for w in detections.walls)
    atomic.write_text(folder / "check.html", "<!doctype html><meta charset='utf-8'><title>Scan-vs-BIM</title>"
                      f"<h1>Scan-vs-BIM check</h1><p>{counts}</p><ul>{body}</ul>{figures}\n")


def _size(element) -> tuple[float, float]:
    if element.size is None:
        return 0.1, 0.1
    return float(max(element.size[0], element.size[1])), float(element.size[2])
