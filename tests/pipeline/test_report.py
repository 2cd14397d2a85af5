"""Reports name pictures by position and keep user text (wall ids, types) inert in HTML and Markdown."""

from __future__ import annotations

import json
import re
from pathlib import Path

import cv2

from pipeline.bim.check import CheckResult
from pipeline.bim.check_report import write_check_report
from pipeline.bim.design import Design
from pipeline.evaluate import TruthFile, evaluate
from pipeline.models import Detection, DetectionsFile
from pipeline.report import write_report

EVIL = "../../escaped<img src=x onerror=alert(1)>"
EVIL_TYPE = 'socket"><script>alert(2)</script>'
WALL = {"id": EVIL, "origin": [0, 0, 0], "u": [1, 0, 0], "v": [0, 0, 1], "normal": [0, -1, 0], "width": 2,
        "height": 2}


def _detections() -> DetectionsFile:
    detection = Detection(id="d<b>1</b>", type=EVIL_TYPE, wall=EVIL, center=(1.0, 0.0, 1.0), u=1.0, v=1.0,
                          width=0.08, height=0.08, score=0.8, alpha=0.5, source="depth", rho_depth=0.8)
    return DetectionsFile(walls=[WALL], detections=[detection])


def _inert(folder: Path, root: Path, documents: tuple[str, str], pictures: tuple[str, ...] = ("wall-001.png",)) -> None:
    """Only the report's own files, inside the folder; no raw user markup in either document."""
    assert sorted(p.name for p in root.rglob("*.png")) == sorted(pictures)
    assert (folder / "wall-001.png").is_file()
    page, markdown = ((folder / name).read_text() for name in documents)
    for raw in ("<img src=x", "<script>", "<b>"):
        assert raw not in page and not re.search(r"(?<!\\)" + re.escape(raw), markdown)
    assert "&lt;img src=x onerror=alert(1)&gt;" in page and "&lt;script&gt;" in page
    assert "\\<img src=x onerror=alert\\(1\\)\\>" in markdown


def test_evaluation_report_names_pictures_by_index_and_escapes_ids(tmp_path: Path) -> None:
    truth = TruthFile.model_validate({"objects": [{"id": "t<i>", "type": EVIL_TYPE, "center": [1.5, 0, 1]}]})
    folder = tmp_path / "a" / "b" / "rep"
    written = write_report(folder, evaluate(_detections(), truth), _detections())
    assert all(path.parent == folder for path in written)
    _inert(folder, tmp_path, ("report.html", "report.md"), ("reliability.png", "wall-001.png"))


def test_evaluation_report_has_the_type_confusion_and_the_reliability_of_scores(tmp_path: Path) -> None:
    truth = TruthFile.model_validate({"objects": [{"id": "t1", "type": "switch", "center": [1.0, 0, 1.01]},
                                                  {"id": "t2", "type": "socket", "center": [0.5, 0, 1.0]}]})
    detections = _detections()
    detections.detections[0] = detections.detections[0].model_copy(update={"type": "socket", "score": 0.9})
    write_report(tmp_path / "rep", evaluate(detections, truth), detections)
    metrics = json.loads((tmp_path / "rep" / "metrics.json").read_text())
    assert metrics["confusion"] == {"switch": {"socket": 1}, "socket": {"none": 1}}
    assert metrics["reliability"]["bins"] == [{"low": 0.9, "high": 1.0, "count": 1, "mean_score": 0.9,
                                               "share_right": 0.0}]
    assert metrics["reliability"]["expected_calibration_error"] == 0.9
    assert cv2.imread(str(tmp_path / "rep" / "reliability.png")).shape == (360, 360, 3)


def test_check_report_names_pictures_by_index_and_escapes_ids(tmp_path: Path) -> None:
    result = CheckResult(found=[], displaced=[], missing=[], extra=[{"type": EVIL_TYPE, "detection": "d<b>1</b>"}],
                         skipped=[], warnings=[f"wall {EVIL} has no design wall"])
    folder = tmp_path / "a" / "b" / "rep"
    write_check_report(folder, result, Design("IFC4", [], []), _detections())
    _inert(folder, tmp_path, ("check.html", "check.md"))


def test_check_pictures_mark_the_objects_compared_by_size_on_the_wall_they_stand_before(tmp_path: Path) -> None:
    from pipeline.bim.check_report import ORANGE
    from pipeline.report import BLUE, GREEN, RED
    from tests.pipeline.bim.test_bcf import OBJECTS, WALLS

    # the matched unknown is extra to the devices too; drawn as such, its detection (not in the file) is looked up
    extra = [{"detection": "d-u1", "type": "unknown", "center": [0.5, 0, 1.5]}]
    result = CheckResult(found=[], displaced=[], missing=[], extra=extra, skipped=[], objects=OBJECTS)
    write_check_report(tmp_path / "rep", result, Design("IFC4", [], []), DetectionsFile(walls=WALLS, detections=[]))
    picture = cv2.imread(str(tmp_path / "rep" / "wall-001.png"))
    rows = picture.shape[0]

    def corner(key: str) -> tuple[int, ...]:
        """The colour at the top-left corner of the row's box (its centre's u, v; width and height)."""
        row = OBJECTS[key][0]
        (u, _, v), (w, _, h) = row["center"], row["size_mm"]
        return tuple(int(c) for c in picture[int(rows - (v + h / 2000) / 0.005), int((u - w / 2000) / 0.005)])

    assert corner("matched") == GREEN
    assert corner("size_mismatched") == ORANGE
    assert corner("missing_from_design") == RED
    assert corner("not_found_in_scan") == BLUE, "a desk 0.4 m out, drawn on the wall it stands before"
