"""The command line: exit codes, one-line errors, --skip-bad, and the project commands."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from app.cli import main
from pipeline.io.ply import write_ply


def _scan(path: Path, n: int = 100) -> Path:
    write_ply(path, np.random.default_rng(0).uniform(0, 1, (n, 3)).astype(np.float32))
    return path


def test_info_on_files(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["info", str(_scan(tmp_path / "a.ply"))]) == 0
    printed = capsys.readouterr().out
    assert "a.ply: 100 points, no colour" in printed and "bounds:" in printed


def test_bad_file_is_one_line_and_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "scan_3.ply"
    _scan(bad, 3000)
    bad.write_bytes(bad.read_bytes()[:-12 * 1500])
    assert main(["info", str(bad)]) == 2
    errors = capsys.readouterr().err.strip().splitlines()
    assert errors[-1] == "asis: scan_3.ply: file ends after 1,500 of 3,000 points"


def test_skip_bad_reports_and_goes_on(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    good = _scan(tmp_path / "good.ply")
    bad = tmp_path / "bad.pcd"
    bad.write_text("garbage\n")
    assert main(["info", "--skip-bad", str(bad), str(good)]) == 2
    captured = capsys.readouterr()
    assert "good.ply: 100 points" in captured.out
    assert "asis: bad.pcd: not a PCD file" in captured.err


def test_init_then_info(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    scan = _scan(tmp_path / "s.ply")
    assert main(["init", str(tmp_path / "proj"), "--scan", str(scan)]) == 0
    assert main(["info", str(tmp_path / "proj")]) == 0
    assert "s.ply: 100 points" in capsys.readouterr().out
    assert main(["init", str(tmp_path / "proj"), "--scan", str(scan)]) == 2


def test_export_needs_an_output(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["export", "--detections", "d.json"]) == 2
    assert "nothing to export" in capsys.readouterr().err


def test_console_script_help() -> None:
    done = subprocess.run([sys.executable, "-m", "app.cli", "serve", "--help"], capture_output=True, text=True,
                          check=False)
    assert done.returncode == 0 and "--host" in done.stdout and "127.0.0.1" in done.stdout


def test_walls_command_prints_walls_and_writes_previews(small_example, tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    import cv2

    assert main(["walls", str(small_example.folder), "--preview", str(tmp_path / "sheets")]) == 0
    printed = capsys.readouterr().out
    assert "plain wall colour std" in printed and "door u" in printed and "window u" in printed
    sheets = sorted((tmp_path / "sheets").glob("W*.png"))
    assert len(sheets) == 4
    sheet = cv2.imread(str(sheets[0]))
    assert sheet is not None and sheet.shape[0] > 4 * 300 and sheet.std() > 10


def test_detect_on_scan_files_then_evaluate_with_report(small_example, tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    import json

    scans = sorted((small_example.folder / "scans").glob("*.ply"))
    out = tmp_path / "detections.json"
    assert main(["detect", *map(str, scans), "--library", str(small_example.library_folder), "--out", str(out),
                 "--walls", "W1,W2"]) == 0
    document = json.loads(out.read_text())
    assert {w["id"] for w in document["walls"]} == {"W1", "W2"} and document["detections"]
    capsys.readouterr()
    assert main(["evaluate", str(out), "--truth", str(small_example.folder / "truth.json"),
                 "--report", str(tmp_path / "report")]) == 0
    metrics = json.loads(capsys.readouterr().out)
    assert metrics["overall"]["tp"] > 0 and "per_type" in metrics
    report = (tmp_path / "report" / "report.md").read_text()
    assert "| object | ρ_D | ρ_C | α | recognised | Δ1 (mm) | Δ2 (mm) |" in report
    assert (tmp_path / "report" / "W1.png").is_file() and (tmp_path / "report" / "report.html").is_file()


def test_detect_with_a_malformed_library_is_one_line(small_example, tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "library.json").write_text('{"objects": [{"name": "x", "size_mm": [1, 2]}]}')
    assert main(["detect", str(small_example.folder), "--library", str(tmp_path)]) == 2
    error = capsys.readouterr().err.strip()
    assert error.startswith("asis: ") and "object 'x': size_mm" in error and "\n" not in error


def test_evaluate_with_a_broken_truth_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    detections = tmp_path / "d.json"
    detections.write_text('{"walls": [], "detections": []}')
    truth = tmp_path / "t.json"
    truth.write_text('{"objects": [{"type": "socket"}]}')
    assert main(["evaluate", str(detections), "--truth", str(truth)]) == 2
    assert "t.json: objects.0.id: Field required" in capsys.readouterr().err


def test_library_add_image_and_show(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import cv2

    image = tmp_path / "sign.png"
    cv2.imwrite(str(image), np.full((100, 100, 3), (40, 40, 200), np.uint8))
    assert main(["library", "add-image", "red_sign", str(image), "--size-mm", "150", "150", "--library",
                 str(tmp_path / "lib")]) == 0
    assert main(["library", "show", str(tmp_path / "lib")]) == 0
    assert "red_sign: 150 × 150 × 2 mm, IfcSign.PICTORAL" in capsys.readouterr().out


def test_export_one_shot_ifc(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import json

    import ifcopenshell

    detections = tmp_path / "d.json"
    wall = {"id": "A", "origin": [0, 0, 0], "u": [1, 0, 0], "v": [0, 0, 1], "normal": [0, -1, 0], "width": 3,
            "height": 2.5}
    row = {"id": "d-1", "type": "socket_2gang", "wall": "A", "center": [1, 0, 0.3], "u": 1, "v": 0.3, "width": 0.157,
           "height": 0.086, "score": 0.8, "rho_depth": 0.8, "rho_colour": None, "alpha": 0.5, "source": "depth",
           "status": "confirmed"}
    detections.write_text(json.dumps({"walls": [wall], "detections": [row, row | {"id": "d-2", "status": "proposed"}]}))
    out = tmp_path / "out.ifc"
    assert main(["export", "--detections", str(detections), "--ifc", str(out)]) == 0
    assert len(ifcopenshell.open(str(out)).by_type("IfcOutlet")) == 1
    assert main(["export", "--detections", str(detections), "--ifc", str(out), "--all", "--schema", "IFC4X3"]) == 0
    assert len(ifcopenshell.open(str(out)).by_type("IfcOutlet")) == 2
    usd, bcf = tmp_path / "out.usda", tmp_path / "out.bcf"
    assert main(["export", "--detections", str(detections), "--usd", str(usd), "--bcf", str(bcf), "--all"]) == 0
    assert usd.is_file() and bcf.is_file()
    assert main(["export", "--detections", str(tmp_path / "absent.json"), "--ifc", str(out)]) == 2
    assert "absent.json: no such detections file" in capsys.readouterr().err
