"""Evaluation reports: the paper's Table 1 and per-wall pictures in the style of its Figure 5.

Figure colours: true positives green, false positives red, missed truth objects blue; a detection's outline
is cyan when it came from depth only and magenta when from colour only (both: its green/red alone).

With a building truth, the wall finishes and the floor finishes scored per pixel (`pipeline.evaluate_finishes`)
get a section each: accuracy, recall and precision per finish and the confusion matrix; each storey's floor a
picture of the truth, the detected finishes and where they are right (green) or wrong (red).
"""

from __future__ import annotations

import html
import json
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np

from pipeline import atomic
from pipeline.evaluate import NONE, Evaluation, TruthFile, confusion, reliability
from pipeline.models import Detection, DetectionsFile

if TYPE_CHECKING:
    from pipeline.evaluate_finishes import FloorEvaluation, FloorScore

GREEN, RED, BLUE, CYAN, MAGENTA = (40, 170, 40), (40, 40, 220), (220, 90, 30), (220, 220, 0), (220, 0, 220)  # BGR


def write_report(folder: Path, evaluation: Evaluation, detections: DetectionsFile,
                 backgrounds: dict[str, np.ndarray] | None = None, pixel_size_m: float = 0.005, *,
                 finishes: dict | None = None, floors: FloorEvaluation | dict | None = None) -> list[Path]:
    """Write report.md, report.html, metrics.json and one PNG per wall into `folder`, all at once.

    Args:
        folder: The report folder; built beside it and moved in when complete, so a failure (a full disk)
            leaves it as it was. Other files in it are kept.
        evaluation: From `pipeline.evaluate.evaluate`.
        detections: The detections file evaluated; its walls get a picture each.
        backgrounds: Wall id → RGB uint8 orthoimage (H, W, 3) drawn under the marks (see `report_backgrounds`).
        pixel_size_m: The orthoimages' pixel edge, metres.
        finishes: The wall finishes scored (`FinishEvaluation.summary`), when they were.
        floors: The floor finishes scored (`evaluate_finishes.evaluate_floors`), when they were: a section and
            one picture per storey (`floor_picture_name`); or a summary alone (`{"evaluated": False, ...}`).

    Returns:
        The files written, in `folder`.

    Raises:
        WriteError: The report could not be written.
    """
    names = [picture_name(index) for index in range(len(detections.walls))]
    scores = [] if floors is None or isinstance(floors, dict) else floors.storeys
    floor_names = [floor_picture_name(k) for k in range(len(scores))]
    with atomic.atomic_folder(folder) as work:
        for wall, name in zip(detections.walls, names, strict=True):
            image = _figure(wall, evaluation, (backgrounds or {}).get(wall["id"]), pixel_size_m)
            atomic.write_bytes(work / name, encode_png(image))
        for score, name in zip(scores, floor_names, strict=True):
            atomic.write_bytes(work / name, encode_png(floor_picture(score)))
        truth = TruthFile(objects=[p.truth for p in evaluation.pairs] + evaluation.missed)
        summary = evaluation.summary() | {"confusion": confusion(detections, truth),
                                          "reliability": reliability(evaluation)}
        if finishes is not None:
            summary["finishes"] = finishes
        if floors is not None:
            summary["floors"] = floors if isinstance(floors, dict) else floors.summary()
        atomic.write_bytes(work / "reliability.png", encode_png(reliability_diagram(summary["reliability"])))
        atomic.write_text(work / "metrics.json", json.dumps(summary, indent=1))
        atomic.write_text(work / "report.md", _markdown(summary, _table(evaluation, markdown_text), detections))
        atomic.write_text(work / "report.html", _html(summary, _table(evaluation, html_text), detections))
    return [folder / name for name in [*names, *floor_names, "reliability.png", "metrics.json", "report.md",
                                       "report.html"]]


def reliability_diagram(table: dict, size_px: int = 360) -> np.ndarray:
    """Share of right detections against mean score per bin (bars), with the diagonal a calibrated score
    follows; BGR uint8 (size_px, size_px, 3). `table` is `pipeline.evaluate.reliability`'s."""
    margin = 40
    plot = size_px - 2 * margin
    canvas = np.full((size_px, size_px, 3), 255, np.uint8)

    def point(x: float, y: float) -> tuple[int, int]:
        return (int(margin + x * plot), int(size_px - margin - y * plot))

    cv2.rectangle(canvas, point(0, 0), point(1, 1), (0, 0, 0), 1)
    for entry in table["bins"]:
        cv2.rectangle(canvas, point(entry["low"], 0), point(entry["high"], entry["share_right"]), (200, 140, 60), -1)
        cv2.rectangle(canvas, point(entry["low"], 0), point(entry["high"], entry["share_right"]), (0, 0, 0), 1)
        cv2.circle(canvas, point(entry["mean_score"], entry["share_right"]), 3, (0, 0, 200), -1)
    cv2.line(canvas, point(0, 0), point(1, 1), (120, 120, 120), 1, cv2.LINE_AA)
    cv2.putText(canvas, "score", (size_px // 2 - 20, size_px - 12), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
    cv2.putText(canvas, "share right", (4, margin - 12), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
    cv2.putText(canvas, f"ECE {table['expected_calibration_error']:.3f}", (size_px - 130, margin - 12),
                cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
    return canvas


def report_backgrounds(folder: Path) -> tuple[dict[str, np.ndarray], float]:
    """The normalised orthoimages (wall id → RGB uint8 (H, W, 3)) of a project's walls and their pixel edge in
    metres, when `folder` is a project whose walls are cached; else none, at the default pixel size."""
    from pipeline.project import is_project, open_project
    from pipeline.wallcache import cached_wall_set

    if not is_project(folder):
        return {}, 0.005
    project = open_project(folder)
    wall_set = cached_wall_set(project)
    if wall_set is None:
        return {}, project.record.ortho.pixel_size_m
    return {image.record.id: image.rgb for image in wall_set.images}, project.record.ortho.pixel_size_m


def encode_png(image: np.ndarray) -> bytes:
    """A BGR (or grey) uint8 image as PNG bytes."""
    ok, png = cv2.imencode(".png", image)
    if not ok:
        raise ValueError(f"PNG encoding failed for an image of shape {image.shape}")
    return png.tobytes()


def picture_name(index: int) -> str:
    """The file name of the `index`-th wall's picture: by position, never by the (free-text) wall id."""
    return f"wall-{index + 1:03d}.png"


def html_text(text: object) -> str:
    """User text (ids, types, names) made inert in HTML, attribute values included."""
    return html.escape(str(text), quote=True)


_MARKDOWN_SIGNIFICANT = re.compile(r"([\\`*{}\[\]()<>#!|&~]|(?<![0-9A-Za-z])_|_(?![0-9A-Za-z]))")
"""Markup characters; an underscore inside a word (`socket_1gang`) is literal in CommonMark and stays bare."""
_LINE_BREAKS = re.compile(r"[\x00-\x1f\x7f]+")


def markdown_text(text: object) -> str:
    """User text made literal in Markdown: one line, its markup characters (and raw HTML) backslash-escaped."""
    return _MARKDOWN_SIGNIFICANT.sub(r"\\\1", _LINE_BREAKS.sub(" ", str(text)))


def figures_html(walls: Sequence[dict]) -> str:
    """One captioned picture per wall, the pictures named by `picture_name`."""
    return "".join(f'<figure><img src="{picture_name(k)}" style="max-width:100%">'
                   f"<figcaption>{html_text(w['id'])}</figcaption></figure>" for k, w in enumerate(walls))


def figures_markdown(walls: Sequence[dict]) -> list[str]:
    """One Markdown picture line per wall, the pictures named by `picture_name`."""
    return [f"![{markdown_text(w['id'])}]({picture_name(k)})" for k, w in enumerate(walls)]


def _table(evaluation: Evaluation, text: Callable[[object], str]) -> list[list[str]]:
    """Table 1 of the paper: object, ρ_D, ρ_C, α, recognised, Δ1, Δ2; user text passed through `text`."""
    def cues(d: Detection) -> list[str]:
        return [_fraction(d.rho_depth, 2), _fraction(d.rho_colour, 2), _fraction(d.alpha, 2)]

    rows = []
    for pair in sorted(evaluation.pairs, key=lambda p: (p.truth.type, p.truth.id)):
        rows.append([f"{text(pair.truth.type)} ({text(pair.truth.id)})", *cues(pair.detection), "yes",
                     f"{pair.d1_mm:.1f}", f"{pair.d2_mm:.1f}"])
    for obj in sorted(evaluation.missed, key=lambda t: (t.type, t.id)):
        rows.append([f"{text(obj.type)} ({text(obj.id)})", "–", "–", "–", "no", "–", "–"])
    for d in sorted(evaluation.false, key=lambda x: (x.type, x.id)):
        rows.append([f"{text(d.type)} ({text(d.id)}, false positive)", *cues(d), "wrong", "–", "–"])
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
        lines.append(f"| {markdown_text(kind)} | {c['tp']} | {c['fp']} | {c['fn']} | {c['recall']:.2f} | "
                     f"{c['precision']:.2f} | {c['f1']:.2f} |")
    lines += ["", "Type confusion (rows: truth, `none`: false detections; columns: detected, `none`: missed):", ""]
    lines += _confusion_markdown(summary["confusion"])
    lines += ["", f"Expected calibration error {summary['reliability']['expected_calibration_error']:.3f}:", "",
              "![reliability](reliability.png)"]
    lines += ["", "| " + " | ".join(_HEADER) + " |", "|" + "---|" * len(_HEADER)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    lines += _finishes_markdown(summary)
    lines += ["", "Walls (green: true positive, red: false positive, blue: missed; cyan outline: depth only, "
              "magenta outline: colour only):", ""]
    lines += figures_markdown(detections.walls)
    lines += [f"- warning: {markdown_text(w)}" for w in summary["warnings"]]
    return "\n".join(lines) + "\n"


def _confusion_markdown(matrix: dict[str, dict[str, int]]) -> list[str]:
    types = sorted(({*matrix} | {c for row in matrix.values() for c in row}) - {NONE}) + [NONE]
    lines = ["| truth \\ detected | " + " | ".join(markdown_text(t) for t in types) + " |",
             "|" + "---|" * (len(types) + 1)]
    for row in types:
        if row in matrix:
            lines.append(f"| {markdown_text(row)} | " + " | ".join(str(matrix[row].get(c, 0)) for c in types) + " |")
    return lines


def _html(summary: dict, rows: list[list[str]], detections: DetectionsFile) -> str:
    """The report as HTML; `rows` already escaped (`_table(..., html_text)`)."""
    overall = summary["overall"]
    cells = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in row) + "</tr>" for row in rows)
    header = "".join(f"<th>{html_text(h)}</th>" for h in _HEADER)
    figures = figures_html(detections.walls)
    return (f"<!doctype html><meta charset='utf-8'><title>asis evaluation</title><h1>asis evaluation</h1>"
            f"<p>Recall {overall['recall']:.3f}, precision {overall['precision']:.3f}, F1 {overall['f1']:.3f}; "
            f"median in-plane error {overall['median_error_mm']} mm.</p>"
            f"<table border='1' cellpadding='4'><tr>{header}</tr>{cells}</table>{_finishes_html(summary)}"
            f"{figures}\n")


@dataclass(frozen=True)
class Mark:
    """Something to outline on a wall picture."""

    center: Sequence[float]
    """World metres."""
    size: tuple[float, float]
    """Width and height, metres."""
    colour: tuple[int, int, int]
    """BGR."""
    label: str
    outline: tuple[int, int, int] | None = None
    """A second, outer outline (depth-only cyan, colour-only magenta)."""


def wall_picture(wall: dict, marks: Sequence[Mark], background: np.ndarray | None, pixel_size_m: float
                 ) -> np.ndarray:
    """The wall (its orthoimage, or grey) with each mark near its plane outlined and labelled.

    Args:
        wall: A wall record (DESIGN.md §4.4): `origin` (3,), `u` (3,), `normal` (3,), `width`, `height`, metres.
        marks: What to outline; marks more than 0.35 m off the plane or beyond its ends are on other walls.
        background: RGB uint8 (H, W, 3) orthoimage spanning the wall, row 0 at its top; None draws grey.
        pixel_size_m: The picture's pixel edge, metres (the orthoimage's, when one is given).

    Returns:
        The picture, BGR uint8 (H, W, 3), for `cv2.imencode`.
    """
    if background is not None:
        canvas = cv2.cvtColor(background, cv2.COLOR_RGB2BGR).copy()
    else:
        canvas = np.full((max(1, int(round(wall["height"] / pixel_size_m))),
                          max(1, int(round(wall["width"] / pixel_size_m))), 3), 235, np.uint8)
    height = canvas.shape[0]
    origin, u_axis, normal = (np.asarray(wall[k], float) for k in ("origin", "u", "normal"))
    for mark in marks:
        offset = np.asarray(mark.center, float) - origin
        u, v = offset @ u_axis, offset[2]
        if abs(offset @ normal) > 0.35 or not -0.05 <= u <= wall["width"] + 0.05:
            continue  # on another wall
        w, h = mark.size
        top_left = (int((u - w / 2) / pixel_size_m), int(height - (v + h / 2) / pixel_size_m))
        bottom_right = (int((u + w / 2) / pixel_size_m), int(height - (v - h / 2) / pixel_size_m))
        cv2.rectangle(canvas, top_left, bottom_right, mark.colour, 3)
        if mark.outline is not None:
            cv2.rectangle(canvas, (top_left[0] - 4, top_left[1] - 4), (bottom_right[0] + 4, bottom_right[1] + 4),
                          mark.outline, 2)
        cv2.putText(canvas, mark.label, (top_left[0], max(12, top_left[1] - 8)), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                    mark.colour, 1, cv2.LINE_AA)
    return canvas


def _figure(wall: dict, evaluation: Evaluation, background: np.ndarray | None, pixel_size_m: float) -> np.ndarray:
    def detection_mark(det: Detection, colour: tuple[int, int, int]) -> Mark:
        outline = None if det.source == "both" else CYAN if det.source == "depth" else MAGENTA
        return Mark(det.center, (det.width, det.height), colour, f"{det.type} {det.score:.2f}", outline)

    marks = [detection_mark(p.detection, GREEN) for p in evaluation.pairs if p.detection.wall == wall["id"]]
    marks += [detection_mark(d, RED) for d in evaluation.false if d.wall == wall["id"]]
    marks += [Mark(t.center, (t.size[0], t.size[1]) if t.size else (0.08, 0.08), BLUE, f"missed {t.type}")
              for t in evaluation.missed]  # by position: truth files name walls their own way
    return wall_picture(wall, marks, background, pixel_size_m)


def floor_picture_name(index: int) -> str:
    """The file name of the `index`-th storey's floor picture, by position (a storey id is free text)."""
    return f"floor-{index + 1:03d}.png"


_FLOOR_PICTURE_PX = 900
"""A floor picture's panels are at most this wide (a building's floor image is thousands of pixels)."""
_UNKNOWN, _RIGHT, _WRONG = (235, 235, 235), (40, 170, 40), (40, 40, 220)  # BGR


def floor_picture(score: FloorScore) -> np.ndarray:
    """Three panels of a storey's floor, plan up: the true finishes, the detected ones, and the pixels counted
    right (green) or wrong (red), light grey where nothing is known or counted; a legend below. BGR uint8."""
    from pipeline.finishes.classes import FLOOR_FINISHES, FLOOR_LEGEND

    palette = np.array([_UNKNOWN] + [FLOOR_LEGEND[name][::-1] for name in FLOOR_FINISHES], np.uint8)
    known = score.counted & (score.truth > 0)
    verdict = np.full((*score.truth.shape, 3), _UNKNOWN, np.uint8)
    verdict[known & (score.given == score.truth)] = _RIGHT
    verdict[known & (score.given != score.truth)] = _WRONG
    height, width = score.truth.shape
    step = max(1, int(np.ceil(width / _FLOOR_PICTURE_PX)), int(np.ceil(height / _FLOOR_PICTURE_PX)))
    panels = [palette[score.truth][::step, ::step], palette[score.given][::step, ::step], verdict[::step, ::step]]
    gap = np.full((panels[0].shape[0], 8, 3), 255, np.uint8)
    row = np.concatenate([panels[0], gap, panels[1], gap, panels[2]], axis=1)
    titles = ["truth", "detected", "right / wrong"]
    legend = np.full((64, max(row.shape[1], 640), 3), 255, np.uint8)
    x = 8
    for k, title in enumerate(titles):
        cv2.putText(legend, title, (k * (panels[0].shape[1] + 8) + 4, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                    (0, 0, 0), 1, cv2.LINE_AA)
    for name in FLOOR_FINISHES:
        colour = tuple(int(c) for c in FLOOR_LEGEND[name][::-1])
        cv2.rectangle(legend, (x, 36), (x + 14, 50), colour, -1)
        cv2.putText(legend, name, (x + 18, 48), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
        x += 24 + 8 * len(name)
    canvas = np.full((row.shape[0] + legend.shape[0], legend.shape[1], 3), 255, np.uint8)
    canvas[: row.shape[0], : row.shape[1]] = row
    canvas[row.shape[0]:] = legend
    return canvas


def _fraction(value: float | None, digits: int = 3) -> str:
    """A figure for the report, "–" where there is none."""
    return "–" if value is None else f"{value:.{digits}f}"


def _finish_rows(figures: dict) -> list[tuple[str, str, str, str]]:
    """(finish, pixels, recall, precision) per finish of a `FinishEvaluation.summary`."""
    return [(name, f"{c['pixels']:,}", _fraction(c["recall"]), _fraction(c["precision"]))
            for name, c in figures["per_finish"].items()]


def _finish_headline(figures: dict, what: tuple[str, str]) -> str:
    """"Per-pixel accuracy 0.961 over 1,234 pixels of 60 walls.", `what` the counted thing, one and several."""
    accuracy = _fraction(figures["accuracy"])
    count = figures["walls"]
    return f"Per-pixel accuracy {accuracy} over {figures['pixels']:,} pixels of {count} {what[count != 1]}."


def _finish_sections(summary: dict) -> list[tuple[str, dict | None, tuple[str, str]]]:
    return [("Wall finishes", summary.get("finishes"), ("wall", "walls")),
            ("Floor finishes", summary.get("floors"), ("storey's floor", "storeys' floors"))]


def _finishes_markdown(summary: dict) -> list[str]:
    lines: list[str] = []
    sections = _finish_sections(summary)
    for title, figures, what in sections:
        if figures is None:
            continue
        lines += ["", f"## {title}", ""]
        if figures.get("evaluated") is False:
            lines.append(f"Not evaluated: {markdown_text(figures['reason'])}")
            continue
        lines += [_finish_headline(figures, what), "", "| finish | pixels | recall | precision |", "|---|---|---|---|"]
        lines += [f"| {a} | {b} | {c} | {d} |" for a, b, c, d in _finish_rows(figures)]
        classes = figures["classes"]
        lines += ["", "Confusion in pixels (rows: truth, columns: detected; none: no finish detected):", "",
                  "| truth \\ detected | " + " | ".join(classes) + " |", "|" + "---|" * (len(classes) + 1)]
        lines += [f"| {name} | " + " | ".join(f"{n:,}" for n in row) + " |"
                  for name, row in zip(classes, figures["confusion"])]
        for k, storey in enumerate(figures.get("storeys", [])):
            accuracy = _fraction(storey["accuracy"])
            counted = "the pixels the scans saw" if storey["counted"] == "seen" else "every pixel: no seen pixels kept"
            lines += ["", f"Floor of {markdown_text(storey['storey'])}: accuracy {accuracy} over "
                      f"{storey['pixels']:,} pixels ({counted}).", "",
                      f"![floor of {markdown_text(storey['storey'])}]({floor_picture_name(k)})"]
        if figures.get("missing_storeys"):
            lines += ["", "Truth storeys with floor finishes but no floor detected: "
                      + ", ".join(markdown_text(s) for s in figures["missing_storeys"])]
    return lines


def _finishes_html(summary: dict) -> str:
    parts = []
    sections = _finish_sections(summary)
    for title, figures, what in sections:
        if figures is None:
            continue
        parts.append(f"<h2>{title}</h2>")
        if figures.get("evaluated") is False:
            parts.append(f"<p>Not evaluated: {html_text(figures['reason'])}</p>")
            continue
        rows = "".join(f"<tr><td>{a}</td><td>{b}</td><td>{c}</td><td>{d}</td></tr>" for a, b, c, d in
                       _finish_rows(figures))
        classes = figures["classes"]
        matrix = "".join(f"<tr><th>{name}</th>" + "".join(f"<td>{n:,}</td>" for n in row) + "</tr>"
                         for name, row in zip(classes, figures["confusion"]))
        parts.append(f"<p>{html_text(_finish_headline(figures, what))}</p><table border='1' cellpadding='4'>"
                     f"<tr><th>finish</th><th>pixels</th><th>recall</th><th>precision</th></tr>{rows}</table>"
                     f"<p>Confusion in pixels (rows: truth, columns: detected; none: no finish detected)</p>"
                     f"<table border='1' cellpadding='4'><tr><th>truth \\ detected</th>"
                     + "".join(f"<th>{c}</th>" for c in classes) + f"</tr>{matrix}</table>")
        for k, storey in enumerate(figures.get("storeys", [])):
            accuracy = _fraction(storey["accuracy"])
            parts.append(f'<figure><img src="{floor_picture_name(k)}" style="max-width:100%"><figcaption>floor of '
                         f"{html_text(storey['storey'])}: accuracy {accuracy} over {storey['pixels']:,} pixels "
                         f"({'seen' if storey['counted'] == 'seen' else 'all'})</figcaption></figure>")
    return "".join(parts)
