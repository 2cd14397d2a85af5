"""Every output of the command line on a full or read-only disk (real tmpfs mounts, tests/disks.py): one line
naming the file and the cause, exit 2, and the disk as it was."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from app.cli import main
from pipeline.bim.ifc import build_ifc, write_ifc
from pipeline.library import load_library
from tests.app.test_cli import DETECTION, WALL
from tests.disks import contents, fill, tmpfs
from tests.pipeline.bim.test_ifc import WALLS, _detections

FULL = "no space left on device"
READ_ONLY = "read-only file system"


def _detections_file(folder: Path) -> Path:
    path = folder / "d.json"
    rows = [DETECTION | {"id": f"d-{k}", "center": [0.2 + 0.3 * k, 0, 0.3], "u": 0.2 + 0.3 * k}
            for k in range(8)]
    path.write_text(json.dumps({"walls": [WALL], "detections": rows}))
    return path


def _fails_with_one_line(capsys: pytest.CaptureFixture[str], arguments: list[str], file: Path,
                         cause: str) -> None:
    capsys.readouterr()
    assert main(arguments) == 2
    assert capsys.readouterr().err == f"asis: {file}: cannot write: {cause}\n"


@pytest.mark.parametrize(("option", "name"), [("--ifc", "out.ifc"), ("--ifc", "out.ifczip"),
                                              ("--usd", "out.usda"), ("--usd", "out.usdz"),
                                              ("--bcf", "out.bcf")])
def test_export_on_a_full_disk(tmp_path: Path, capsys: pytest.CaptureFixture[str], option: str,
                               name: str) -> None:
    detections = _detections_file(tmp_path)
    with tmpfs(tmp_path / "disk", size_kb=512) as disk:
        fill(disk, leave_kb=0)
        _fails_with_one_line(capsys, ["export", "--detections", str(detections), option, str(disk / name)],
                             disk / name, FULL)
        assert contents(disk) == []  # no .part, no IfcOpenShell .tmp


@pytest.mark.parametrize(("option", "name"), [("--ifc", "out.ifc"), ("--usd", "out.usda"), ("--bcf", "out.bcf")])
def test_export_on_a_read_only_disk(tmp_path: Path, capsys: pytest.CaptureFixture[str], option: str,
                                    name: str) -> None:
    detections = _detections_file(tmp_path)
    with tmpfs(tmp_path / "disk", read_only=True) as disk:
        _fails_with_one_line(capsys, ["export", "--detections", str(detections), option, str(disk / name)],
                             disk / name, READ_ONLY)


def test_a_failed_export_keeps_the_previous_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    detections = _detections_file(tmp_path)
    with tmpfs(tmp_path / "disk", size_kb=512) as disk:
        out = disk / "out.ifc"
        assert main(["export", "--detections", str(detections), "--ifc", str(out)]) == 0
        before = out.read_bytes()
        fill(disk, leave_kb=0)
        _fails_with_one_line(capsys, ["export", "--detections", str(detections), "--ifc", str(out), "--all"],
                             out, FULL)
        assert out.read_bytes() == before and contents(disk) == ["out.ifc"]


def test_usd_textures_are_removed_when_the_layer_fails(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    import numpy as np

    from pipeline.bim.usd import write_usd
    from pipeline.errors import AsisError

    texture = np.random.default_rng(0).integers(0, 255, (200, 240, 3)).astype(np.uint8)
    with tmpfs(tmp_path / "disk", size_kb=512) as disk:
        fill(disk, leave_kb=200)  # room for the texture (~145 kB), not for it and the layer's temporary
        with pytest.raises(AsisError, match=f"out.usda: cannot write: {FULL}"):
            write_usd(disk / "out.usda", [WALL], [], load_library(), textures={"A": texture},
                      points=(np.zeros((8000, 3)), np.zeros((8000, 3), np.uint8)))
        assert contents(disk) == []


def test_check_outputs_on_a_full_disk(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    design = tmp_path / "design.ifc"
    write_ifc(design, build_ifc(WALLS, _detections(), load_library(), project_name="design"))
    detections = tmp_path / "d.json"
    detections.write_text(json.dumps({"walls": WALLS, "detections": [d.model_dump() for d in _detections()]}))
    base = ["check", "--design", str(design), "--detections", str(detections)]
    with tmpfs(tmp_path / "disk", size_kb=1024) as disk:
        assert main([*base, "--out", str(tmp_path / "r.json"), "--report", str(disk / "old")]) == 0
        before = {p: (disk / p).read_bytes() for p in contents(disk) if (disk / p).is_file()}
        fill(disk, leave_kb=0)
        capsys.readouterr()
        assert main([*base, "--out", str(tmp_path / "r.json"), "--report", str(disk / "new")]) == 2
        error = capsys.readouterr().err
        assert error.startswith(f"asis: {disk / 'new'}/") and error.endswith(f": cannot write: {FULL}\n")
        assert main([*base, "--out", str(tmp_path / "r.json"), "--report", str(disk / "old")]) == 2
        assert {p: (disk / p).read_bytes() for p in contents(disk) if (disk / p).is_file()} == before
        for option, name in (("--out", "r.json"), ("--bcf", "r.bcf"), ("--as-is", "as-is.ifc")):
            arguments = [*base, "--out", str(tmp_path / "r.json"), option, str(disk / name)]
            if option == "--out":
                arguments = [*base, "--out", str(disk / name)]
            _fails_with_one_line(capsys, arguments, disk / name, FULL)
        assert {p: (disk / p).read_bytes() for p in contents(disk) if (disk / p).is_file()} == before


def test_evaluate_report_on_a_read_only_disk(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    detections = _detections_file(tmp_path)
    truth = tmp_path / "truth.json"
    truth.write_text(json.dumps({"objects": [{"id": "t1", "type": "socket_2gang", "center": [0.2, 0, 0.3]}]}))
    with tmpfs(tmp_path / "disk", read_only=True) as disk:
        capsys.readouterr()
        assert main(["evaluate", str(detections), "--truth", str(truth), "--report", str(disk / "report")]) == 2
        assert capsys.readouterr().err == f"asis: {disk / 'report'}: cannot write: {READ_ONLY}\n"


def test_example_on_a_full_disk_leaves_nothing_and_can_be_rerun(tmp_path: Path,
                                                                capsys: pytest.CaptureFixture[str]) -> None:
    small = ["--angular-step-deg", "1", "--stations", "1"]
    with tmpfs(tmp_path / "disk", size_kb=512) as disk:  # less than the one station's PLY
        capsys.readouterr()
        assert main(["example", str(disk / "corridor"), *small]) == 2
        assert capsys.readouterr().err.splitlines()[-1] == f"asis: {disk / 'corridor'}: cannot write: {FULL}"
        assert contents(disk) == []  # no truncated station_1.ply
    with tmpfs(tmp_path / "disk", size_kb=8192) as disk:
        assert main(["example", str(disk / "corridor"), *small]) == 0
        assert json.loads((disk / "corridor" / "project.json").read_text())["name"] == "corridor"
        assert (disk / "corridor" / "scans" / "station_1.ply").stat().st_size > 500_000


def test_a_non_utf8_output_name_prints(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    detections = _detections_file(tmp_path)
    with tmpfs(tmp_path / "disk", read_only=True) as disk:
        out = disk / os.fsdecode(b"caf\xe9.ifc")
        capsys.readouterr()
        assert main(["export", "--detections", str(detections), "--ifc", str(out)]) == 2
        assert capsys.readouterr().err == f"asis: {disk}/caf\\xe9.ifc: cannot write: {READ_ONLY}\n"


def test_review_export_on_a_read_only_disk(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from tests.app.test_cli import _scan

    project = tmp_path / "proj"
    assert main(["init", str(project), "--scan", str(_scan(tmp_path / "s.ply"))]) == 0
    (project / "detections.json").write_text(json.dumps({"walls": [WALL], "detections": [DETECTION]}))
    with tmpfs(tmp_path / "disk", read_only=True) as disk:
        _fails_with_one_line(capsys, ["review", "export", str(project), "--out", str(disk / "r.json")],
                             disk / "r.json", READ_ONLY)


def test_wall_sheets_on_a_full_disk(small_example, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with tmpfs(tmp_path / "disk", size_kb=256) as disk:
        capsys.readouterr()
        assert main(["walls", str(small_example.folder), "--preview", str(disk / "sheets")]) == 2
        error = capsys.readouterr().err.splitlines()[-1]  # after the progress lines
        assert error.startswith(f"asis: {disk / 'sheets'}/W") and error.endswith(f".png: cannot write: {FULL}")
        assert contents(disk) == []


def _without_root_override(arguments: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    """Run the CLI as root without CAP_DAC_OVERRIDE, so file permissions bind it (chmod is no test as root)."""
    import shutil

    setpriv = shutil.which("setpriv")
    if setpriv is None or os.geteuid() != 0:
        reason = "permission faults need root and setpriv (util-linux) to drop CAP_DAC_OVERRIDE"
        if os.environ.get("CI") == "true":
            pytest.fail(reason)
        pytest.skip(reason)
    root = Path(__file__).resolve().parents[2]
    return subprocess.run([setpriv, "--bounding-set", "-dac_override,-dac_read_search", sys.executable, "-m",
                           "app.cli", *arguments], cwd=cwd, capture_output=True, text=True, check=False,
                          env=os.environ | {"PYTHONPATH": str(root)})


def test_permission_denied_output_and_input(tmp_path: Path) -> None:
    detections = _detections_file(tmp_path)
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    done = _without_root_override(["export", "--detections", str(detections), "--ifc", str(locked / "o.ifc")],
                                  tmp_path)
    assert (done.returncode, done.stderr) == (2, f"asis: {locked / 'o.ifc'}: cannot write: permission denied\n")
    assert list(locked.iterdir()) == []
    detections.chmod(0o000)
    done = _without_root_override(["export", "--detections", str(detections), "--ifc", str(tmp_path / "o.ifc")],
                                  tmp_path)
    assert done.returncode == 2 and done.stderr.count("\n") == 1
    assert done.stderr.startswith(f"asis: {detections}") and "permission denied" in done.stderr
