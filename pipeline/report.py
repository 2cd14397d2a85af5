"""Evaluation reports: the paper's Table 1 and per-wall pictures in the style of its Figure 5.

Figure colours: true positives green, false positives red, missed truth objects blue; a detection's outline
is cyan when it came from depth only and magenta when from colour only (both: its green/red alone).
"""

from __future__ import annotations

import html
import json
from pathlib import Path

import cv2
import numpy as np

from pipeline import atomic
from pipeline.evaluate import Evaluation
from pipeline.models import Detection, DetectionsFile

GREEN, RED, BLUE, CYAN, MAGENTA = (40, 170, 40), (40, 40, 220), (220, 90, 30), (220, 220, 0), (220, 0, 220)  # BGR


def write_report(folder: Path, evaluation: Evaluation, detections: DetectionsFile,
                 backgrounds: dict[str, np.ndarray] | None = None, pixel_size_m: float = 0.005) -> list[Path]:
    """report.md, report.html, metrics.json and one PNG per wall into `folder`; returns the files written."""
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for wall in detections.walls:
        image = _figure(wall, evaluation, (backgrounds or {}).get(wall["id"]), pixel_size_m)
        ok, png = cv2.imencode(".png", image)
        path = folder / f"{wall['id']}.png"
        atomic.write_bytes(path, png.tobytes())
        written.append(path)
    rows = _table(evaluation)
    summary = evaluation.summary()
    atomic.write_text(folder / "metrics.json", json.dumps(summary, indent=1))
    atomic.write_text(folder / "report.md", _markdown(summary, rows, detections))
    atomic.write_text(folder / "report.html", _html(summary, rows, detections))
    return [*written, folder / "metrics.json", folder / "report.md", folder / "report.html"]


def _table(evaluation: Evaluation) -> list[list[str]]:
    """Table 1 of the paper: object, ρ_D, ρ_C, α, recognised, Δ1, Δ2."""
    def fmt(value: float | None) -> str:
        return "–" if value is None else f"{value:.2f}"

    rows = []
    for pair in sorted(evaluation.pairs, key=lambda p: (p.truth.type, p.truth.id)):
        d = pair.detection
        rows.append([f"{pair.truth.type} ({pair.truth.id})", fmt(d.rho_depth), fmt(d.rho_colour), fmt(d.alpha),
                     "yes", f"{pair.d1_mm:.1f}", f"{pair.d2_mm:.1f}"])
    for obj in sorted(evaluation.missed, key=lambda t: (t.type, t.id)):
        rows.append([f"{obj.type} ({obj.id})", "–", "–", "–", "no", "–", "–"])
    for d in sorted(evaluation.false, key=lambda x: (x.type, x.id)):
        rows.append([f"{d.type} ({d.id}, false positive)", fmt(d.rho_depth), fmt(d.rho_colour), fmt(d.alpha),
                     "wrong", "–", "–"])
    return rows


_HEADER = ["object", "ρ_D", "ρ_C", "α", "recognised", "Δ1 (mm)", "Δ2 (mm)"]


def _markdown(summary: dict, rows: list[list[str]], detections: DetectionsFile) -> str:
    overall = summary["overall"]
    lines = ["# asis evaluation", "",
             f"Recall {overall['recall']:.3f}, precision {overall['precision']:.3f}, F1 {overall['f1']:.3f} "
             f"(TP {overall['tp']}, FP {overall['fp']}, FN {overall['fn']}); median in-plane error "
             f"{overall['median_error_mm']} mm.", "",
             "| type | TP | FP | FN | recall | precision | F1 |", "|---|---|---|---|---|---|---|"]
    for kind, c in summary["per_type"].items():
        lines.append(f"| {kind} | {c['tp']} | {c['fp']} | {c['fn']} | {c['recall']:.2f} | {c['precision']:.2f} | "
                     f"{c['f1']:.2f} |")
    lines += ["", "| " + " | ".join(_HEADER) + " |", "|" + "---|" * len(_HEADER)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    lines += ["", "Walls (green: true positive, red: false positive, blue: missed; cyan outline: depth only, "
              "magenta outline: colour only):", ""]
    lines += [f"![{w['id']}]({w['id']}.png)" for w in detections.walls]
    lines += [f"- warning: {w}" for w in summary["warnings"]]
    return "\n".join(lines) + "\n"


def _html(summary: dict, rows: list[list[str]], detections: DetectionsFile) -> str:
    overall = summary["overall"]
    cells = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>" for row in rows)
    header = "".join(f"<th>{html.escape(h)}</th>" for h in _HEADER)
    figures = "".join(f'<figure><img src="{w["id"]}.png" style="max-width:100%"><figcaption>{w["id"]}'
                      "</figcaption></figure>" for w in detections.walls)
    return (f"<!doctype html><meta charset='utf-8'><title>asis evaluation</title><h1>asis evaluation</h1>"
            f"<p>Recall {overall['recall']:.3f}, precision {overall['precision']:.3f}, F1 {overall['f1']:.3f}; "
            f"median in-plane error {overall['median_error_mm']} mm.</p>"
            f"<table border='1' cellpadding='4'><tr>{header}</tr>{cells}</table>{figures}\n")


def _figure(wall: dict, evaluation: Evaluation, background: np.ndarray | None, pixel_size_m: float) -> np.ndarray:
    height = max(1, int(round(wall["height"] / pixel_size_m)))
    width = max(1, int(round(wall["width"] / pixel_size_m)))
    if background is not None:
        canvas = cv2.cvtColor(background, cv2.COLOR_RGB2BGR).copy()
        height, width = canvas.shape[:2]
    else:
        canvas = np.full((height, width, 3), 235, np.uint8)
    origin, u_axis = np.asarray(wall["origin"]), np.asarray(wall["u"])

    def pixel(center, size) -> tuple[tuple[int, int], tuple[int, int]]:
        offset = np.asarray(center) - origin
        u, v = offset @ u_axis, offset[2]
        w, h = size
        return ((int((u - w / 2) / pixel_size_m), int(height - (v + h / 2) / pixel_size_m)),
                (int((u + w / 2) / pixel_size_m), int(height - (v - h / 2) / pixel_size_m)))

    def draw(det: Detection, colour: tuple[int, int, int]) -> None:
        top_left, bottom_right = pixel(det.center, (det.width, det.height))
        cv2.rectangle(canvas, top_left, bottom_right, colour, 3)
        if det.source != "both":
            cv2.rectangle(canvas, (top_left[0] - 4, top_left[1] - 4), (bottom_right[0] + 4, bottom_right[1] + 4),
                          CYAN if det.source == "depth" else MAGENTA, 2)
        cv2.putText(canvas, f"{det.type} {det.score:.2f}", (top_left[0], max(12, top_left[1] - 8)),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.45, colour, 1, cv2.LINE_AA)

    for pair in evaluation.pairs:
        if pair.detection.wall == wall["id"]:
            draw(pair.detection, GREEN)
    for det in evaluation.false:
        if det.wall == wall["id"]:
            draw(det, RED)
    normal = np.asarray(wall["normal"])
    for obj in evaluation.missed:
        offset = np.asarray(obj.center) - origin
        inside = abs(offset @ normal) < 0.1 and -0.05 <= offset @ u_axis <= wall["width"] + 0.05
        if inside:  # by position: truth files name walls their own way
            size = (obj.size[0], obj.size[1]) if obj.size else (0.08, 0.08)
            top_left, bottom_right = pixel(obj.center, size)
            cv2.rectangle(canvas, top_left, bottom_right, BLUE, 3)
            cv2.putText(canvas, f"missed {obj.type}", (top_left[0], max(12, top_left[1] - 8)),
                        cv2.FONT_HERSHEY_SIMPLEX, 0.45, BLUE, 1, cv2.LINE_AA)
    return canvas
