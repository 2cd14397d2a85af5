"""Every scan format round-trips: what we write with the format's own library comes back unchanged."""

from __future__ import annotations

import json
from pathlib import Path

import laspy
import numpy as np
import open3d as o3d
import plyfile
import pytest

from pipeline.io import read_scans
from pipeline.io.e57 import write_e57
from pipeline.io.ply import write_ply


def _cloud(n: int = 5000, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return rng.uniform(-5, 5, (n, 3)), rng.integers(0, 256, (n, 3)).astype(np.uint8)


def _read_one(path: Path):
    scan_set = read_scans([path])
    assert len(scan_set.scans) == 1
    return scan_set.scans[0], scan_set.offset


@pytest.mark.parametrize("text", [False, True], ids=["binary", "ascii"])
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_ply_round_trip(tmp_path: Path, text: bool, dtype: type) -> None:
    xyz, rgb = _cloud()
    path = tmp_path / "cloud.ply"
    write_ply(path, xyz.astype(dtype), rgb, text=text)
    scan, offset = _read_one(path)
    np.testing.assert_allclose(scan.xyz + offset, xyz, atol=1e-5)
    np.testing.assert_array_equal(scan.rgb, rgb)
    assert scan.has_colour and scan.warnings == []


@pytest.mark.parametrize("colour_type, scale", [("u2", 257.0), ("f4", 1 / 255.0)], ids=["ushort", "float01"])
def test_ply_wide_colours_are_scaled_to_8_bit(tmp_path: Path, colour_type: str, scale: float) -> None:
    xyz, rgb = _cloud(300)
    rows = np.empty(len(xyz), [("x", "f4"), ("y", "f4"), ("z", "f4"), ("red", colour_type),
                               ("green", colour_type), ("blue", colour_type)])
    rows["x"], rows["y"], rows["z"] = xyz.T
    for k, c in enumerate(("red", "green", "blue")):
        rows[c] = rgb[:, k] * scale
    path = tmp_path / "wide.ply"
    plyfile.PlyData([plyfile.PlyElement.describe(rows, "vertex")]).write(str(path))
    scan, _ = _read_one(path)
    np.testing.assert_array_equal(scan.rgb, rgb)


def test_ply_without_colour_is_grey_and_reported(tmp_path: Path) -> None:
    xyz, _ = _cloud(100)
    path = tmp_path / "plain.ply"
    write_ply(path, xyz.astype(np.float32))
    scan, _ = _read_one(path)
    assert not scan.has_colour
    assert (scan.rgb == 128).all()
    assert any("no colour" in w for w in scan.warnings)


@pytest.mark.parametrize("ascii_format", [True, False], ids=["ascii", "binary"])
def test_pcd_round_trip(tmp_path: Path, ascii_format: bool) -> None:
    xyz, rgb = _cloud()
    cloud = o3d.t.geometry.PointCloud(o3d.core.Tensor(xyz.astype(np.float32)))
    cloud.point.colors = o3d.core.Tensor(rgb.astype(np.float32) / 255.0)
    path = tmp_path / "cloud.pcd"
    o3d.t.io.write_point_cloud(str(path), cloud, write_ascii=ascii_format)
    scan, offset = _read_one(path)
    np.testing.assert_allclose(scan.xyz + offset, xyz, atol=1e-4)
    assert np.abs(scan.rgb.astype(int) - rgb).max() <= 1


@pytest.mark.parametrize("layout", ["xyz", "xyzrgb", "xyzirgb", "xyzrgb01", "csv"])
def test_text_formats_round_trip(tmp_path: Path, layout: str) -> None:
    xyz, rgb = _cloud(2000)
    intensity = np.linspace(0, 1, len(xyz))[:, None]
    columns = {"xyz": [xyz], "xyzrgb": [xyz, rgb], "xyzirgb": [xyz, intensity, rgb],
               "xyzrgb01": [xyz, rgb / 255.0], "csv": [xyz, rgb]}[layout]
    table = np.hstack(columns)
    suffix = {"xyz": ".xyz", "xyzirgb": ".pts", "csv": ".csv"}.get(layout, ".txt")
    path = tmp_path / f"cloud{suffix}"
    header = f"{len(xyz)}\n" if suffix == ".pts" else ""
    delimiter = "," if layout == "csv" else " "
    path.write_text(header + "\n".join(delimiter.join(f"{v:.6f}" for v in row) for row in table) + "\n")
    scan, offset = _read_one(path)
    np.testing.assert_allclose(scan.xyz + offset, xyz, atol=1e-5)
    if layout == "xyz":
        assert not scan.has_colour
    else:
        np.testing.assert_array_equal(scan.rgb, rgb)


def test_e57_reads_every_scan_with_its_pose_and_origin(tmp_path: Path) -> None:
    xyz, rgb = _cloud(1000)
    poses = []
    for yaw, t in ((0.3, [1.0, 2.0, 1.5]), (-1.2, [6.0, -1.0, 1.6])):
        pose = np.eye(4)
        pose[:3, :3] = [[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]]
        pose[:3, 3] = t
        poses.append(pose)
    path = tmp_path / "two.e57"
    write_e57(path, [(xyz, rgb, poses[0]), (xyz[:500], rgb[:500], poses[1])])
    scan_set = read_scans([path])
    assert [s.name for s in scan_set.scans] == ["two.e57#0", "two.e57#1"]
    for scan, pose, n in zip(scan_set.scans, poses, (1000, 500)):
        expected = xyz[:n] @ pose[:3, :3].T + pose[:3, 3]
        np.testing.assert_allclose(scan.xyz + scan_set.offset, expected, atol=1e-4)
        np.testing.assert_allclose(scan.origin + scan_set.offset, pose[:3, 3], atol=1e-9)
        np.testing.assert_array_equal(scan.rgb, rgb[:n])


@pytest.mark.parametrize("suffix", [".las", ".laz"])
@pytest.mark.parametrize("sixteen_bit", [True, False], ids=["16bit", "8bit-in-16"])
def test_las_round_trip(tmp_path: Path, suffix: str, sixteen_bit: bool) -> None:
    xyz, rgb = _cloud()
    header = laspy.LasHeader(point_format=3, version="1.2")
    header.scales = [0.0001] * 3
    header.offsets = [0.0] * 3
    las = laspy.LasData(header)
    las.x, las.y, las.z = xyz.T
    factor = 257 if sixteen_bit else 1
    las.red, las.green, las.blue = (rgb.astype(np.uint16) * factor).T
    path = tmp_path / f"cloud{suffix}"
    las.write(str(path))
    scan, offset = _read_one(path)
    np.testing.assert_allclose(scan.xyz + offset, xyz, atol=1e-4)
    np.testing.assert_array_equal(scan.rgb, rgb)


def test_poses_json_registers_files_and_keeps_origins(tmp_path: Path) -> None:
    xyz, rgb = _cloud(400)
    pose = np.array([[0, -1, 0, 10.0], [1, 0, 0, 20.0], [0, 0, 1, 1.5], [0, 0, 0, 1]])
    write_ply(tmp_path / "a.ply", xyz.astype(np.float32), rgb)
    write_ply(tmp_path / "b.ply", xyz.astype(np.float32), rgb)
    poses = {"scans": {"a.ply": {"pose": pose.tolist()}, "b.ply": {"origin": [1.0, 2.0, 3.0]}}}
    (tmp_path / "poses.json").write_text(json.dumps(poses))
    scan_set = read_scans([tmp_path / "a.ply", tmp_path / "b.ply"])
    a, b = scan_set.scans
    np.testing.assert_allclose(a.xyz + scan_set.offset, xyz @ pose[:3, :3].T + pose[:3, 3], atol=1e-4)
    np.testing.assert_allclose(a.origin + scan_set.offset, pose[:3, 3])
    np.testing.assert_allclose(b.xyz + scan_set.offset, xyz, atol=1e-5)
    np.testing.assert_allclose(b.origin + scan_set.offset, [1.0, 2.0, 3.0])


def test_georeferenced_cloud_keeps_millimetres(tmp_path: Path) -> None:
    rng = np.random.default_rng(4)
    world = np.array([512000.0, 5403000.0, 300.0]) + rng.uniform(0, 30, (20000, 3))
    path = tmp_path / "utm.ply"
    write_ply(path, world)
    scan, offset = _read_one(path)
    assert scan.xyz.dtype == np.float32
    assert np.abs(scan.xyz).max() < 1000.0
    error = np.abs(scan.xyz.astype(np.float64) + offset - world).max()
    assert error < 0.0001, f"round-trip error {error * 1000:.3f} mm"


def test_scans_of_one_read_share_one_offset(tmp_path: Path) -> None:
    base = np.array([512000.0, 5403000.0, 300.0])
    write_ply(tmp_path / "a.ply", base + np.zeros((10, 3)))
    write_ply(tmp_path / "b.ply", base + 25.0 + np.zeros((10, 3)))
    scan_set = read_scans([tmp_path / "a.ply", tmp_path / "b.ply"])
    np.testing.assert_allclose(scan_set.scans[1].xyz - scan_set.scans[0].xyz, 25.0, atol=1e-4)
