"""Real third-party scans (../shared/data/scans), read in place."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.io import read_scans


def test_real_e57_laser_scan(shared_data: Path) -> None:
    scan_set = read_scans([shared_data / "scans" / "pumpAVisualReferenceImage.e57"])
    (scan,) = scan_set.scans
    assert scan.n_points == 155_201
    assert scan.has_colour and scan.rgb.std() > 5
    extent = scan.xyz.max(axis=0) - scan.xyz.min(axis=0)
    np.testing.assert_allclose(extent, [4.6, 4.5, 3.7], atol=0.15)
    assert scan.origin is not None


def test_real_e57_without_colour(shared_data: Path) -> None:
    (scan,) = read_scans([shared_data / "scans" / "testWithNormals.e57"]).scans
    assert scan.n_points == 2 and not scan.has_colour


def test_real_wall_scan_ply(shared_data: Path) -> None:
    (scan,) = read_scans([shared_data / "scans" / "frag_115.ply"]).scans
    assert scan.n_points == 64_365 and scan.has_colour
    # one painted wall: its points lie close to a plane
    centred = scan.xyz - scan.xyz.mean(axis=0)
    thinnest = np.linalg.svd(centred[::10].astype(np.float64), full_matrices=False)[1][-1]
    assert thinnest / np.sqrt(len(centred[::10])) < 0.1


def test_real_pcd(shared_data: Path) -> None:
    (scan,) = read_scans([shared_data / "scans" / "fragment.pcd"]).scans
    assert scan.n_points == 113_662 and scan.has_colour
    assert scan.rgb.mean() > 50


def test_all_real_files_in_one_read(shared_data: Path) -> None:
    files = sorted(p for p in (shared_data / "scans").iterdir() if "LICENSE" not in p.name)
    scan_set = read_scans(files)
    assert len(scan_set.scans) == len(files)
