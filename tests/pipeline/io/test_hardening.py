"""Issue 10's scan repros, one per class: native crashes, wrong data, unbounded memory, tracebacks.

Reads that could crash or allocate run in a forked child (`run_isolated`), so without the fix the test fails on
the child's signal or memory instead of taking pytest down.
"""

from __future__ import annotations

import json
import os
import struct
import tempfile
from pathlib import Path

import laspy
import numpy as np
import open3d as o3d
import plyfile
import pytest

from pipeline import contained
from pipeline.errors import ScanError, ScratchError
from pipeline.io import read_scans
from pipeline.io.e57 import write_e57
from pipeline.io.ply import write_ply
from pipeline.progress import Progress
from tests.fuzz import mutate
from tests.fuzz.scans import _e57_edit_xml

N = 3000


def _xyz(n: int = N) -> np.ndarray:
    return np.random.default_rng(3).uniform(0, 3, (n, 3)).astype(np.float32)


def _count(path: Path) -> int:
    return sum(scan.n_points for scan in read_scans([path]).scans)


def _isolated(path: Path) -> mutate.Ended:
    contained.preload("pipeline.io", "open3d")
    return mutate.run_isolated(lambda: _count(path), timeout_s=60)


def _refused(path: Path, expected: str) -> mutate.Ended:
    ended = _isolated(path)
    assert (ended.kind, ended.value) == ("raised", "ScanError"), ended
    assert ended.message.startswith(f"{path.name}: ") and "\n" not in ended.message
    assert expected in ended.message
    return ended


def _pcd(path: Path, **options: bool) -> Path:
    cloud = o3d.t.geometry.PointCloud(o3d.core.Tensor(_xyz()))
    cloud.point.normals = o3d.core.Tensor(np.tile([[0.0, 0.0, 1.0]], (N, 1)).astype(np.float32))
    o3d.t.io.write_point_cloud(str(path), cloud, **options)
    return path


def _las(path: Path, *, returns: bool = True) -> Path:
    las = laspy.LasData(laspy.LasHeader(point_format=3, version="1.2"))
    las.x, las.y, las.z = _xyz().T
    if returns:  # as scanners write: one return each, counted in the header
        las.return_number[:], las.number_of_returns[:] = 1, 1
    las.write(str(path))
    return path


# --- native crashes become one error ---------------------------------------------------------------------


def test_pcd_with_a_renamed_field_is_one_error_not_a_segfault(tmp_path: Path) -> None:
    path = _pcd(tmp_path / "renamed.pcd")
    path.write_bytes(path.read_bytes().replace(b"normal_z", b"normal_q"))
    _refused(path, "Open3D crashed reading this file (SIGSEGV): the file is corrupt")


def test_laz_whose_chunk_table_offset_is_flipped_is_one_error_not_an_abort(tmp_path: Path) -> None:
    path = _las(tmp_path / "flipped.laz")
    data = bytearray(path.read_bytes())
    data[struct.unpack_from("<I", data, 96)[0]] ^= 0x01  # the chunk table offset, one byte on: lazrs aborts
    path.write_bytes(bytes(data))
    _refused(path, "lazrs crashed reading this file (SIGABRT)")


def test_a_crashing_file_is_skipped_like_any_bad_scan(tmp_path: Path) -> None:
    bad = _pcd(tmp_path / "renamed.pcd")
    bad.write_bytes(bad.read_bytes().replace(b"normal_z", b"normal_q"))
    write_ply(tmp_path / "good.ply", _xyz(10))
    contained.preload("pipeline.io", "open3d")
    scan_set = read_scans([bad, tmp_path / "good.ply"], skip_bad=True)
    assert [s.name for s in scan_set.scans] == ["good.ply"]
    assert [str(e) for e in scan_set.skipped] == [
        "renamed.pcd: Open3D crashed reading this file (SIGSEGV): the file is corrupt"]


def test_contained_reads_relay_progress_and_leave_no_scratch_files(tmp_path: Path,
                                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "scan.e57"
    write_e57(path, [(_xyz(300_000).astype(np.float64), None, None)])
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))  # this read's own temporary folder, shared by no one
    stages: list[str] = []
    scan_set = read_scans([path], progress=Progress(lambda stage, fraction: stages.append(stage)))
    assert scan_set.scans[0].n_points == 300_000
    assert "decoding scan.e57" in stages and "reading scan.e57" in stages  # the child's, then the builder's
    assert list(scratch.glob("asis-read-*")) == []  # (multiprocessing may keep its own pymp-* folder there)


# --- never exit 0 with wrong data ------------------------------------------------------------------------


def test_truncated_ascii_pcd_is_refused_not_read_from_uninitialised_memory(tmp_path: Path) -> None:
    path = _pcd(tmp_path / "cut.pcd", write_ascii=True)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) * 2 // 3])
    _refused(path, "file ends after 1,9")


_ASCII_PCD = ("VERSION 0.7\nFIELDS x y z rgb\nSIZE 4 4 4 4\nTYPE F F F U\nCOUNT 1 1 1 1\nWIDTH 1000\n"
              "HEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 1000\nDATA ascii\n")


@pytest.mark.parametrize(("rows", "expected"), [
    ({0: "a b c 0"}, "row 1 has 'a' for field 'x', which is not a number"),
    ({500: "1 2 3"}, "row 501 has 3 values, the header declares 4"),
    ({500: "1 2 3 4 5"}, "row 501 has 5 values, the header declares 4"),
    ({500: "1.0 2.0", 501: "1.0 2.0 3.0 4.0 5.0"}, "row 501 has 2 values, the header declares 4"),
    ({500: "1.0,2.0,3.0,0"}, "row 501 has 1 value, the header declares 4"),
    ({500: "1.0 abc 1.0 0"}, "row 501 has 'abc' for field 'y', which is not a number"),
    ({999: "1 2 3 1.5"}, "row 1,000 has 1.5 for field 'rgb', which is not a 32-bit unsigned integer"),
    ({7: "1e300 2 3 0"}, "row 8 has 1e+300 for field 'x', which is not a 32-bit float"),
])
def test_ascii_pcd_rows_that_do_not_match_the_header_are_refused(tmp_path: Path, rows: dict[int, str],
                                                                 expected: str) -> None:
    lines = [rows.get(k, f"{k}.5 2 3 16711680") for k in range(1000)]
    path = tmp_path / "rows.pcd"
    path.write_text(_ASCII_PCD + "\n".join(lines) + "\n")
    _refused(path, expected)


def test_ascii_pcd_rows_that_match_the_header_read_exactly(tmp_path: Path) -> None:
    path = tmp_path / "rows.pcd"
    z = ["nan"] + ["3"] * 999
    path.write_text(_ASCII_PCD + "".join(f"  {k}.5 2 {z[k]} 16711680 \r\n" for k in range(1000)))
    scan_set = read_scans([path])  # leading blanks and CRLF are fine; the NaN point is dropped, and only it
    xyz = scan_set.scans[0].xyz.astype(np.float64) + scan_set.offset
    assert len(xyz) == 999 and xyz[:, 0].max() == 999.5 and set(xyz[:, 2]) == {3.0}


def test_pcd_data_zip_is_refused_not_read_as_zeros(tmp_path: Path) -> None:
    path = _pcd(tmp_path / "zip.pcd")
    path.write_bytes(path.read_bytes().replace(b"DATA binary", b"DATA zip"))
    _refused(path, "unsupported PCD DATA 'zip'")


@pytest.mark.parametrize("declared", [N + 1, 400_000_000])
def test_e57_whose_record_count_exceeds_its_points_is_refused_quickly(tmp_path: Path, declared: int) -> None:
    path = tmp_path / "lying.e57"
    write_e57(path, [(_xyz().astype(np.float64), None, None)])
    path.write_bytes(_e57_edit_xml(path.read_bytes(), b'recordCount="%d"' % N, b'recordCount="%d"' % declared))
    ended = _refused(path, f"file ends after {N:,} of {declared:,} points")
    assert ended.seconds < 20
    assert ended.growth_mb < 200 and contained.last_child_growth_mb() < 200


def test_e57_whose_record_count_is_below_its_points_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "short.e57"
    write_e57(path, [(_xyz().astype(np.float64), None, None)])
    path.write_bytes(_e57_edit_xml(path.read_bytes(), b'recordCount="%d"' % N, b'recordCount="%d"' % (N - 1)))
    _refused(path, f"recordCount is {N - 1:,} but the file stores at least {N:,} points")


def test_ply_whose_count_is_smaller_than_its_data_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "short.ply"
    write_ply(path, _xyz(), text=True)
    path.write_bytes(path.read_bytes().replace(b"element vertex %d" % N, b"element vertex %d" % (N - 10)))
    _refused(path, "holds 10 lines more: header and data disagree")


def test_las_whose_count_is_smaller_than_its_data_is_refused(tmp_path: Path) -> None:
    path = _las(tmp_path / "short.las", returns=False)
    data = bytearray(path.read_bytes())
    struct.pack_into("<I", data, 107, N - 10)
    path.write_bytes(bytes(data))
    _refused(path, "holds 340 bytes more: header and data disagree")  # 10 points of 34 bytes


def test_laz_whose_count_is_smaller_than_its_returns_is_refused(tmp_path: Path) -> None:
    path = _las(tmp_path / "short.laz")
    data = bytearray(path.read_bytes())
    struct.pack_into("<I", data, 107, N - 10)
    path.write_bytes(bytes(data))
    _refused(path, f"declares {N - 10:,} points but {N:,} by return number")


@pytest.mark.parametrize("points", [N, 120_000])  # one chunk, three chunks of 50,000
def test_laz_whose_count_is_one_short_within_its_last_chunk_is_refused(tmp_path: Path, points: int) -> None:
    las = laspy.LasData(laspy.LasHeader(point_format=3, version="1.2"))
    las.x, las.y, las.z = _xyz(points).T  # return numbers 0: the header's per-return counts stay 0
    path = tmp_path / "short.laz"
    las.write(str(path))
    data = bytearray(path.read_bytes())
    struct.pack_into("<I", data, 107, points - 1)
    path.write_bytes(bytes(data))
    _refused(path, "its last compressed chunk holds more: header and data disagree")


@pytest.mark.parametrize("point_format", [6, 7, 8])
@pytest.mark.parametrize("declared", [70_000, 69_000, 50_001])  # exact, short in the last chunk, by one
def test_layered_laz_whose_count_is_smaller_than_its_data_is_refused(tmp_path: Path, point_format: int,
                                                                      declared: int) -> None:
    las = laspy.LasData(laspy.LasHeader(point_format=point_format, version="1.4"))
    las.x, las.y, las.z = _xyz(70_000).T
    path = tmp_path / "layered.laz"
    las.write(str(path))
    data = bytearray(path.read_bytes())
    struct.pack_into("<Q", data, 247, declared)
    path.write_bytes(bytes(data))
    if declared == 70_000:
        assert _isolated(path).value == 70_000
    else:
        _refused(path, f"header declares {declared:,} points but the file holds 2 compressed chunks")


@pytest.mark.parametrize("declared", [N, N - 1])
def test_a_refused_read_never_marks_a_stage_done(tmp_path: Path, declared: int) -> None:
    las = laspy.LasData(laspy.LasHeader(point_format=3, version="1.2"))
    las.x, las.y, las.z = _xyz().T
    path = tmp_path / "short.laz"
    las.write(str(path))
    data = bytearray(path.read_bytes())
    struct.pack_into("<I", data, 107, declared)
    path.write_bytes(bytes(data))
    done: list[str] = []
    progress = Progress(lambda stage, fraction: done.append(stage) if fraction >= 1.0 else None)
    if declared == N:
        read_scans([path], progress=progress)
        assert done == [f"decompressing {path.name}", f"reading {path.name}"]
    else:
        with pytest.raises(ScanError, match="last compressed chunk holds more"):
            read_scans([path], progress=progress)
        assert done == []


# --- declared sizes are checked before anything is allocated ---------------------------------------------


def test_las_vlr_count_of_2_31_is_refused_at_once(tmp_path: Path) -> None:
    path = _las(tmp_path / "vlrs.las")
    data = bytearray(path.read_bytes())
    struct.pack_into("<I", data, 100, 2**31)
    path.write_bytes(bytes(data))
    ended = _refused(path, "declares 2,147,483,648 VLRs")
    assert ended.seconds < 10 and ended.growth_mb < 50


@pytest.mark.parametrize("declared", [400_000_000, 10**12])
@pytest.mark.parametrize("kind", ["ply", "pcd", "pts", "las"])
def test_huge_declared_counts_are_refused_within_the_memory_bound(tmp_path: Path, kind: str,
                                                                  declared: int) -> None:
    path = tmp_path / f"huge.{kind}"
    if kind == "ply":  # ASCII: plyfile would allocate the declared rows before reading them
        write_ply(path, _xyz(), text=True)
        path.write_bytes(path.read_bytes().replace(b"vertex %d" % N, b"vertex %d" % declared))
    elif kind == "pcd":  # ASCII: Open3D would allocate the declared points
        _pcd(path, write_ascii=True)
        path.write_bytes(path.read_bytes().replace(b"POINTS %d" % N, b"POINTS %d" % declared)
                         .replace(b"WIDTH %d" % N, b"WIDTH %d" % declared))
    elif kind == "pts":
        path.write_text(f"{declared}\n" + "1 2 3 0 10 20 30\n" * N)
    else:
        _las(path)
        data = bytearray(path.read_bytes())
        struct.pack_into("<I", data, 107, declared % 2**32)
        struct.pack_into("<I", data, 111, declared % 2**32)
        path.write_bytes(bytes(data))
    ended = _refused(path, "file ends after")
    assert ended.growth_mb < 2 * path.stat().st_size / 2**20 + 50, ended


# --- one line, not a traceback ---------------------------------------------------------------------------


def test_unreadable_file_is_one_line(tmp_path: Path) -> None:
    """Run as another user in a child (tests run as root, whom permissions do not stop)."""
    folder = tmp_path / "shared"
    folder.mkdir()
    os.chmod(tmp_path, 0o755)
    os.chmod(folder, 0o755)
    path = folder / "secret.ply"
    write_ply(path, _xyz(10))
    os.chmod(path, 0o600)

    def as_nobody() -> int:
        os.setgid(65534)
        os.setuid(65534)
        return _count(path)

    ended = mutate.run_isolated(as_nobody)
    assert (ended.kind, ended.value) == ("raised", "ScanError"), ended
    assert ended.message == "secret.ply: cannot read this file: permission denied"


def test_a_folder_named_like_a_scan_is_one_line(tmp_path: Path) -> None:
    (tmp_path / "x.ply").mkdir()
    with pytest.raises(ScanError, match=r"^x\.ply: is a folder, not a scan file$"):
        read_scans([tmp_path / "x.ply"])


@pytest.mark.parametrize(("edit", "expected"), [
    ((b"SIZE 4 4 4 4 4 4\n", b""), "header has no SIZE line"),
    ((b"SIZE 4 4 4", b"SIZE 4 x 4"), "SIZE 'x' is not a whole number"),
    ((b"SIZE 4 4 4 4 4 4", b"SIZE 4 4 4 4 4"), "lists 6 FIELDS but 5 SIZE values"),
    ((b"TYPE F F F", b"TYPE F Q F"), "TYPE Q with SIZE 4"),
    ((b"WIDTH %d" % N, b"WIDTH 12"), "WIDTH 12 × HEIGHT 1 but POINTS 3000"),
])
def test_bad_pcd_header_values_are_one_line(tmp_path: Path, edit: tuple[bytes, bytes], expected: str) -> None:
    path = _pcd(tmp_path / "header.pcd")
    path.write_bytes(path.read_bytes().replace(*edit))
    _refused(path, expected)


@pytest.mark.parametrize(("count", "expected"), [(2**63, "file ends after 3,000 of 9,223,372,036,854,775,808"),
                                                  (-5, "element 'vertex' has -5 rows")])
def test_ply_counts_of_2_63_or_negative_are_one_line(tmp_path: Path, count: int, expected: str) -> None:
    path = tmp_path / "count.ply"
    write_ply(path, _xyz())
    path.write_bytes(path.read_bytes().replace(b"vertex %d" % N, b"vertex %d" % count))
    _refused(path, expected)


def test_las_version_9_is_one_line(tmp_path: Path) -> None:
    path = _las(tmp_path / "v9.las")
    data = bytearray(path.read_bytes())
    data[25] = 9
    path.write_bytes(bytes(data))
    _refused(path, "unsupported LAS version 1.9")


@pytest.mark.parametrize(("content", "expected"), [
    (b"\xff\xfe{}", "not a poses file: not UTF-8 text"),
    (b"[" * 100_000, "not valid JSON (recursion limit exceeded"),
    (json.dumps({"scans": {"a.ply": {"pose": [[1, 0, 0, 0], [0, 1, 0]]}}}).encode(), "pose must be 4×4"),
])
def test_malformed_poses_json_is_one_line(tmp_path: Path, content: bytes, expected: str) -> None:
    write_ply(tmp_path / "a.ply", _xyz(10))
    (tmp_path / "poses.json").write_bytes(content)
    with pytest.raises(ScanError) as caught:
        read_scans([tmp_path / "a.ply"])
    assert str(caught.value).startswith("poses.json: ") and expected in str(caught.value)
    assert "\n" not in str(caught.value)


def test_an_oversized_poses_json_is_refused_before_it_is_read(tmp_path: Path) -> None:
    """poses.json goes through the one JSON reader (`read_json_model`) and its size cap."""
    write_ply(tmp_path / "a.ply", _xyz(10))
    with open(tmp_path / "poses.json", "wb") as stream:
        stream.truncate(65 * 2**20)  # sparse: nothing to write, nothing read
    with pytest.raises(ScanError) as caught:
        read_scans([tmp_path / "a.ply"])
    assert str(caught.value) == "poses.json: 65 MB is more than the 64 MB a poses file may have"


def test_a_full_scratch_disk_is_named_as_such(tmp_path: Path) -> None:
    """File size capped in a child (as a full disk would): the spill says where it found no room."""
    import resource
    import signal

    from pipeline.io.cloud import Chunk
    from pipeline.io.spill import Spill

    def spill_too_much() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # the write then fails with EFBIG instead of a signal
        resource.setrlimit(resource.RLIMIT_FSIZE, (1 << 20, 1 << 20))
        column = np.zeros(1 << 20)
        with Spill(tmp_path / "points") as spill:
            spill.append(Chunk(column, column, column))

    ended = mutate.run_isolated(spill_too_much)
    assert (ended.kind, ended.value) == ("raised", "ScratchError"), ended
    assert ended.message.startswith(f"scratch folder {tmp_path}: no room for the points (")


@pytest.mark.parametrize("skip_bad", [False, True])
def test_a_scratch_folder_that_cannot_be_made_stops_the_read(tmp_path: Path, skip_bad: bool) -> None:
    """Not a bad scan: with --skip-bad it would have skipped every file as 'cannot read this file'."""
    write_ply(tmp_path / "a.ply", _xyz(10))
    not_a_folder = tmp_path / "scratch"
    not_a_folder.write_text("a file")
    with pytest.raises(ScratchError) as caught:
        read_scans([tmp_path / "a.ply"], skip_bad=skip_bad, scratch=not_a_folder)
    assert str(caught.value) == (f"scratch folder {not_a_folder}: cannot make a folder for reading scans "
                                 "(not a directory)")


def test_the_default_scratch_is_the_system_temporary_folder(tmp_path: Path,
                                                             monkeypatch: pytest.MonkeyPatch) -> None:
    write_ply(tmp_path / "a.ply", _xyz(10))
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "missing"))  # as TMPDIR=…/missing would
    with pytest.raises(ScratchError, match=r"missing: cannot make a folder .*; set TMPDIR to a folder with room"):
        read_scans([tmp_path / "a.ply"], skip_bad=True)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    assert _count(tmp_path / "a.ply") == 10


@pytest.mark.parametrize("prop", ["x", "red"])
@pytest.mark.parametrize("text", [True, False])
def test_ply_list_coordinates_or_colours_are_one_line(tmp_path: Path, prop: str, text: bool) -> None:
    kinds = {"x": "f4", "y": "f4", "z": "f4", "red": "u1", "green": "u1", "blue": "u1"}
    fields = [(name, "O" if name == prop else kind) for name, kind in kinds.items()]
    rows = np.empty(10, dtype=fields)
    for name, kind in kinds.items():
        rows[name] = [np.array([1, 2, 3], kind) for _ in range(10)] if name == prop else 4
    element = plyfile.PlyElement.describe(rows, "vertex", len_types={prop: "u1"}, val_types={prop: kinds[prop]})
    path = tmp_path / "list.ply"
    plyfile.PlyData([element], text=text).write(str(path))
    kind = "coordinates" if prop == "x" else "colours"
    _refused(path, f"property {prop} is a list; {kind} must be scalar numbers")


def test_points_far_from_the_rest_are_dropped_and_counted_not_read_as_infinite(tmp_path: Path) -> None:
    xyz = _xyz(1000).astype(np.float64)
    xyz[10] = (1e308, 0.0, 0.0)  # finite in float64, infinite once a float32 local coordinate
    xyz[20] = (0.0, -5e5, 0.0)
    path = tmp_path / "far.ply"
    write_ply(path, xyz)
    scan = read_scans([path]).scans[0]
    assert scan.n_points == 998 and np.isfinite(scan.xyz).all() and np.abs(scan.xyz).max() < 1e3
    assert "dropped 1 points more than 100 km from the others" in scan.warnings
    assert "dropped 1 points with NaN, infinite, invalid-flagged or impossible (beyond 100,000 km) coordinates" \
        in scan.warnings
    write_ply(path, np.full((5, 3), 1e308))
    with pytest.raises(ScanError, match="empty cloud: all 5 points have NaN, infinite or far-off"):
        read_scans([path])
