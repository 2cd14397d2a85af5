"""Bad scan files give one error naming the file and the problem, never a traceback or a half-read cloud."""

from __future__ import annotations

import json
from pathlib import Path

import laspy
import numpy as np
import pytest

from pipeline.errors import ScanError
from pipeline.io import read_scans
from pipeline.io.e57 import write_e57
from pipeline.io.ply import write_ply


def _points(n: int) -> np.ndarray:
    return np.random.default_rng(1).uniform(0, 3, (n, 3)).astype(np.float32)


def _error(path: Path) -> str:
    with pytest.raises(ScanError) as caught:
        read_scans([path])
    message = str(caught.value)
    assert message.startswith(path.name + ": "), message
    assert "\n" not in message
    return message


def test_unknown_extension(tmp_path: Path) -> None:
    path = tmp_path / "scan.abc"
    path.write_text("1 2 3\n")
    assert "unknown scan format '.abc'" in _error(path)


def test_missing_and_empty_files(tmp_path: Path) -> None:
    assert "no such file" in _error(tmp_path / "absent.ply")
    (tmp_path / "empty.ply").write_bytes(b"")
    assert "empty file" in _error(tmp_path / "empty.ply")


def test_truncated_binary_ply_says_how_many_points_remain(tmp_path: Path) -> None:
    path = tmp_path / "scan_3.ply"
    write_ply(path, _points(3000), np.zeros((3000, 3), np.uint8))
    data = path.read_bytes()
    path.write_bytes(data[: len(data) - 15 * 1000 - 7])  # 15 bytes a point: 1000.5 points missing
    assert _error(path) == "scan_3.ply: file ends after 1,999 of 3,000 points"


def test_truncated_ascii_ply(tmp_path: Path) -> None:
    path = tmp_path / "text.ply"
    write_ply(path, _points(100), text=True)
    lines = path.read_text().splitlines()
    path.write_text("\n".join(lines[:-40]) + "\n")
    assert "file ends after 60 of 100 points" in _error(path)


def test_ply_header_that_disagrees_with_the_data(tmp_path: Path) -> None:
    path = tmp_path / "short_header.ply"
    write_ply(path, _points(100))
    data = path.read_bytes().replace(b"element vertex 100", b"element vertex 90 ")
    path.write_bytes(data)
    assert "header and data disagree" in _error(path)


def test_corrupt_ply_header(tmp_path: Path) -> None:
    path = tmp_path / "garbage.ply"
    path.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex many\nend_header\n\x00\x01")
    assert "PLY header" in _error(path)


def test_nan_points_are_dropped_and_counted(tmp_path: Path) -> None:
    points = _points(1000)
    points[::10, 1] = np.nan
    points[5, 2] = np.inf
    path = tmp_path / "holes.ply"
    write_ply(path, points)
    scan = read_scans([path]).scans[0]
    assert scan.n_points == 899 and scan.dropped_nonfinite == 101
    assert np.isfinite(scan.xyz).all()
    assert any("dropped 101 points" in w for w in scan.warnings)


def test_all_nan_is_an_empty_cloud(tmp_path: Path) -> None:
    path = tmp_path / "void.ply"
    write_ply(path, np.full((10, 3), np.nan, np.float32))
    assert "empty cloud" in _error(path)


def test_ply_with_no_vertices_is_an_empty_cloud(tmp_path: Path) -> None:
    path = tmp_path / "zero.ply"
    write_ply(path, np.zeros((0, 3), np.float32))
    assert "empty cloud" in _error(path)


def test_truncated_pts(tmp_path: Path) -> None:
    path = tmp_path / "station.pts"
    path.write_text("500\n" + "\n".join("1 2 3 0.5 10 20 30" for _ in range(320)) + "\n")
    assert _error(path) == "station.pts: file ends after 320 of 500 points"


def test_text_with_garbage_names_the_line(tmp_path: Path) -> None:
    path = tmp_path / "bad.xyz"
    path.write_text("1 2 3\n4 5 6\n7 eight 9\n")
    assert "after" in _error(path)


def test_text_with_wrong_column_count(tmp_path: Path) -> None:
    path = tmp_path / "five.xyz"
    path.write_text("1 2 3 4 5\n")
    assert "found 5" in _error(path)


def test_corrupt_e57(tmp_path: Path) -> None:
    path = tmp_path / "broken.e57"
    path.write_bytes(b"ASTM-E57" + bytes(2000))
    assert "not a readable E57 file" in _error(path)


def test_truncated_e57(tmp_path: Path) -> None:
    path = tmp_path / "cut.e57"
    write_e57(path, [(_points(20000).astype(np.float64), None, None)])
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    assert "not a readable E57 file: size in file header not same as actual" in _error(path)


def test_truncated_las(tmp_path: Path) -> None:
    header = laspy.LasHeader(point_format=3, version="1.2")
    las = laspy.LasData(header)
    points = _points(5000)
    las.x, las.y, las.z = points.T
    path = tmp_path / "cut.las"
    las.write(str(path))
    data = path.read_bytes()
    path.write_bytes(data[: len(data) - 34 * 2000])  # point format 3 is 34 bytes a point
    assert "file ends after 3,000 of 5,000 points" in _error(path)


def test_bad_poses_json_names_the_entry(tmp_path: Path) -> None:
    write_ply(tmp_path / "a.ply", _points(10))
    (tmp_path / "poses.json").write_text(json.dumps({"scans": {"a.ply": {"pose": [[1, 0, 0], [0, 1, 0]]}}}))
    with pytest.raises(ScanError, match=r"poses.json: scans.a.ply.pose: .*4×4"):
        read_scans([tmp_path / "a.ply"])


def test_skip_bad_keeps_the_other_scans(tmp_path: Path) -> None:
    write_ply(tmp_path / "good.ply", _points(50))
    (tmp_path / "bad.ply").write_bytes(b"not a ply at all")
    scan_set = read_scans([tmp_path / "bad.ply", tmp_path / "good.ply"], skip_bad=True)
    assert [s.name for s in scan_set.scans] == ["good.ply"]
    assert [e.path.name for e in scan_set.skipped] == ["bad.ply"]
