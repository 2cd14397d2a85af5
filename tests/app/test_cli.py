"""The command line: exit codes, one-line errors, --skip-bad, and the project commands."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from app.cli import main
from pipeline.errors import printable
from pipeline.io.ply import write_ply
from tests.app.conftest import tiny_project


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
    assert metrics["unknowns"]["truth"] > 0 and metrics["unknowns"]["on_library"] == 0  # measured on their own
    report = (tmp_path / "report" / "report.md").read_text()
    assert "| object | ρ_D | ρ_C | α | recognised | Δ1 (mm) | Δ2 (mm) |" in report
    assert (tmp_path / "report" / "wall-001.png").is_file() and (tmp_path / "report" / "report.html").is_file()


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


# --- options: repeatable ones gather, the others refuse a second value (DESIGN.md §4.1) ---------------------


@pytest.mark.parametrize("command", [
    ["init", "P", "--scan", "a.ply", "b.ply", "c.ply"],
    ["init", "P", "--scan", "a.ply", "--scan", "b.ply", "--scan", "c.ply"],
    ["init", "P", "--scan", "a.ply", "b.ply", "--scan", "c.ply"],
])
def test_repeated_scan_options_mean_the_same(command: list[str]) -> None:
    from app.cli import _parser

    assert _parser().parse_args(command).scan == [Path("a.ply"), Path("b.ply"), Path("c.ply")]


@pytest.mark.parametrize(("command", "dest", "expected"), [
    (["check", "--design", "A.ifc", "--design", "B.ifc"], "design", [Path("A.ifc"), Path("B.ifc")]),
    (["check", "--design", "A.ifc", "P"], "project", Path("P")),
    (["detect", "P", "--walls", "W1", "--walls", "W3"], "walls", ["W1", "W3"]),
    (["detect", "P", "--walls", "W1,W3", "--walls", "W4"], "walls", ["W1", "W3", "W4"]),
    (["detect", "--walls", "W1", "P"], "paths", [Path("P")]),
    (["serve", "--allow-origin", "https://a.example", "P"], "project", Path("P")),
    (["serve", "P", "--allow-origin", "https://a.example", "--allow-origin", "http://b.example:8443"],
     "allow_origin", ["https://a.example", "http://b.example:8443"]),
])
def test_every_repeatable_option_gathers(command: list[str], dest: str, expected: list) -> None:
    from app.cli import _parser

    assert getattr(_parser().parse_args(command), dest) == expected


@pytest.mark.parametrize("origin", ["http://evil.example/path", "evil.example", "javascript:alert(1)", "*"])
def test_an_allowed_origin_must_be_an_origin(origin: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["serve", "P", "--allow-origin", origin]) == 2
    error = capsys.readouterr().err.strip()
    assert error.startswith("asis: argument --allow-origin: ") and "is not an origin" in error and "\n" not in error


@pytest.mark.parametrize("name", ["a\nb.ply", "c\x1b[31mred.ply", "tab\there.ply"])
def test_control_characters_in_a_file_name_stay_one_escaped_line(tmp_path: Path, name: str,
                                                                   capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / name).write_bytes(b"ply\nformat nonsense\n")
    assert main(["info", str(tmp_path / name)]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and error.startswith("asis: ") and "\x1b" not in error
    assert printable(name) in error


def test_init_keeps_every_repeated_scan(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    a, b, c = (_scan(tmp_path / f"{name}.ply", n) for name, n in (("a", 100), ("b", 200), ("c", 300)))
    assert main(["init", str(tmp_path / "proj"), "--scan", str(a), "--scan", str(b), str(c)]) == 0
    assert "with 3 scans" in capsys.readouterr().out
    assert main(["info", str(tmp_path / "proj")]) == 0
    printed = capsys.readouterr().out
    assert all(f"{name}.ply: {n} points" in printed for name, n in (("a", 100), ("b", 200), ("c", 300)))


@pytest.mark.parametrize(("command", "option"), [
    (["init", "{tmp}/proj", "--scan", "{scan}", "--library", "x", "--library", "y"], "--library"),
    (["export", "--detections", "d.json", "--ifc", "a.ifc", "--ifc", "b.ifc"], "--ifc"),
    (["export", "--detections", "d.json", "--ifc", "a.ifc", "--all", "--all"], "--all"),
    (["check", "--design", "A.ifc", "--tolerance-mm", "50", "--tolerance-mm=20"], "--tolerance-mm"),
    (["library", "add-image", "n", "i.png", "--size-mm", "1", "2", "--size-mm", "3", "4", "--library", "L"],
     "--size-mm"),
])
def test_a_single_value_option_given_twice_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                      command: list[str], option: str) -> None:
    scan = _scan(tmp_path / "s.ply")
    arguments = [part.format(tmp=tmp_path, scan=scan) for part in command]
    assert main(arguments) == 2
    error = capsys.readouterr().err
    assert error.startswith(f"asis: argument {option}: given twice; it takes one value") and error.count("\n") == 1
    assert not (tmp_path / "proj").exists()


def test_a_bad_option_is_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["init", "P"]) == 2
    assert capsys.readouterr().err == ("asis: the following arguments are required: --scan "
                                       "(see `asis init --help`)\n")


# --- the safety net: an OS error is one line naming the file, a bug one line then its traceback -------------


def _failing_info(monkeypatch: pytest.MonkeyPatch, error: BaseException) -> None:
    def fail(args: object) -> int:
        raise error

    monkeypatch.setattr("app.cli._info", fail)


@pytest.mark.parametrize(("error", "line"), [
    (PermissionError(13, "Permission denied", "/data/scan.ply"), "asis: /data/scan.ply: permission denied"),
    (IsADirectoryError(21, "Is a directory", "review.sqlite"), "asis: review.sqlite: is a directory"),
    (OSError(28, "No space left on device"), "asis: no space left on device"),
    (OSError(30, "Read-only file system", "a", None, "b"), "asis: a -> b: read-only file system"),
    (PermissionError(13, "Permission denied", "caf\udce9.ply"), "asis: caf\\xe9.ply: permission denied"),
])
def test_an_os_error_is_one_line_naming_the_file(monkeypatch: pytest.MonkeyPatch,
                                                  capsys: pytest.CaptureFixture[str], error: OSError,
                                                  line: str) -> None:
    _failing_info(monkeypatch, error)
    assert main(["info", "x.ply"]) == 2
    assert capsys.readouterr().err == line + "\n"


def test_a_bug_is_one_line_then_the_traceback(monkeypatch: pytest.MonkeyPatch,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    _failing_info(monkeypatch, ZeroDivisionError("division by zero"))
    assert main(["info", "x.ply"]) == 1
    lines = capsys.readouterr().err.splitlines()
    assert lines[0] == ("asis: internal error (a bug in asis; please report it with the traceback below): "
                        "ZeroDivisionError: division by zero")
    assert lines[1] == "Traceback (most recent call last):" and lines[-1] == "ZeroDivisionError: division by zero"


def test_a_non_utf8_file_name_prints(tmp_path: Path) -> None:
    name = os.fsdecode(b"caf\xe9.pcd")
    (tmp_path / name).write_text("garbage\n")
    done = subprocess.run([sys.executable, "-m", "app.cli", "info", name], cwd=tmp_path, capture_output=True,
                          check=False)
    assert done.returncode == 2
    assert done.stderr.decode() == "asis: caf\\xe9.pcd: not a PCD file: unexpected header line 'garbage'\n"


# --- export --usd --points: a sample of the project's scan points in the stage ------------------------------


def test_export_usd_with_points(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import json

    from pxr import Usd, UsdGeom

    rng = np.random.default_rng(0)
    xyz = rng.uniform(0, 3, (5000, 3)).astype(np.float32)
    write_ply(tmp_path / "s.ply", xyz, rng.integers(0, 255, (5000, 3)).astype(np.uint8))
    project = tmp_path / "proj"
    assert main(["init", str(project), "--scan", str(tmp_path / "s.ply")]) == 0
    (project / "detections.json").write_text(json.dumps({"walls": [WALL], "detections": [DETECTION]}))
    out = tmp_path / "out.usda"
    assert main(["export", str(project), "--usd", str(out), "--points", "800"]) == 0
    stage = Usd.Stage.Open(str(out))
    points = np.array(UsdGeom.Points(stage.GetPrimAtPath("/World/Scan")).GetPointsAttr().Get())
    assert 400 <= len(points) <= 800  # one per voxel, at most N
    assert np.all(points.min(axis=0) >= xyz.min(axis=0) - 1e-6) and np.all(points.max(axis=0) <= xyz.max(axis=0))
    capsys.readouterr()
    assert main(["export", "--detections", str(project / "detections.json"), "--usd", str(out),
                 "--points", "10"]) == 2
    assert "--points N takes N ≥ 0 and goes with a PROJECT and --usd OUT" in capsys.readouterr().err


WALL = {"id": "A", "origin": [0, 0, 0], "u": [1, 0, 0], "v": [0, 0, 1], "normal": [0, -1, 0], "width": 3,
        "height": 2.5}
DETECTION = {"id": "d-1", "type": "socket_2gang", "wall": "A", "center": [1, 0, 0.3], "u": 1, "v": 0.3,
             "width": 0.157, "height": 0.086, "score": 0.8, "rho_depth": 0.8, "rho_colour": None, "alpha": 0.5,
             "source": "depth", "status": "confirmed"}



def test_export_refuses_a_journal_that_is_a_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import json

    project = tmp_path / "proj"
    assert main(["init", str(project), "--scan", str(_scan(tmp_path / "s.ply"))]) == 0
    (project / "detections.json").write_text(json.dumps({"walls": [WALL], "detections": [DETECTION]}))
    (project / "review.sqlite").mkdir()
    capsys.readouterr()
    assert main(["export", str(project), "--ifc", str(tmp_path / "out.ifc")]) == 2
    assert capsys.readouterr().err == (f"asis: {project / 'review.sqlite'}: not a review journal (not a file); "
                                       "the reviewed states cannot be read\n")
    assert not (tmp_path / "out.ifc").exists()


def test_init_completes_when_only_the_preview_cache_cannot_be_written(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    from pipeline.atomic import WriteError

    def full(project: object, scans: object, budget: int) -> None:
        raise WriteError(tmp_path / "proj" / "cache" / "preview" / "k.npz", OSError(28, "No space left on device"))

    monkeypatch.setattr("app.cli.cached_preview", full)
    assert main(["init", str(tmp_path / "proj"), "--scan", str(_scan(tmp_path / "s.ply"))]) == 0
    assert capsys.readouterr().err.splitlines()[-1] == (
        f"asis: warning: the review preview was not cached ({tmp_path}/proj/cache/preview/k.npz: cannot write: "
        "no space left on device); `asis serve` will compute it")
    assert main(["info", str(tmp_path / "proj")]) == 0


def test_serve_ends_cleanly_on_sigterm(tmp_path: Path) -> None:
    """A service manager's stop: exit 0 with the journal closed and the temporary folders gone, not death by
    signal (which runs no clean-up)."""
    import signal
    import time

    _scan(tmp_path / "s.ply", 2000)
    assert main(["init", str(tmp_path / "p"), "--scan", str(tmp_path / "s.ply")]) == 0
    server = subprocess.Popen([sys.executable, "-m", "app.cli", "serve", str(tmp_path / "p"), "--port", "8397"],
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    assert server.stdout is not None
    deadline = time.monotonic() + 60
    while "asis: serving" not in server.stdout.readline():
        assert time.monotonic() < deadline and server.poll() is None, "the server did not start"
    server.send_signal(signal.SIGTERM)
    assert server.wait(timeout=30) == 0


def test_learn_without_a_journal_is_one_line_and_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    project = tiny_project(tmp_path)
    assert main(["learn", str(project.folder)]) == 2
    errors = capsys.readouterr().err.strip().splitlines()
    assert errors == [f"asis: {project.folder}: no review journal (review.sqlite) to learn from: review detections "
                      "first (`asis serve`)"]
    assert not (project.folder / "review.sqlite").exists()  # not created by asking
