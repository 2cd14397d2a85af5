"""Reports name pictures by position and keep user text (wall ids, types) inert in HTML and Markdown."""

from __future__ import annotations

import re
from pathlib import Path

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


def _inert(folder: Path, root: Path, documents: tuple[str, str]) -> None:
    """Only the report's own files, inside the folder; no raw user markup in either document."""
    assert sorted(p.name for p in root.rglob("*.png")) == ["wall-001.png"]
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
    _inert(folder, tmp_path, ("report.html", "report.md"))


def test_check_report_names_pictures_by_index_and_escapes_ids(tmp_path: Path) -> None:
    result = CheckResult(found=[], displaced=[], missing=[], extra=[{"type": EVIL_TYPE, "detection": "d<b>1</b>"}],
                         skipped=[], warnings=[f"wall {EVIL} has no design wall"])
    folder = tmp_path / "a" / "b" / "rep"
    write_check_report(folder, result, Design("IFC4", [], []), _detections())
    _inert(folder, tmp_path, ("check.html", "check.md"))
