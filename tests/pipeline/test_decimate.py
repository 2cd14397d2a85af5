"""Preview decimation: within the budget, one point per voxel, an even density where the scans are uneven."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pipeline.decimate import cached_preview, voxel_preview
from pipeline.io import Scan
from pipeline.io.ply import write_ply
from pipeline.project import create_project


def _scan(name: str, xyz: np.ndarray) -> Scan:
    return Scan(name, Path(f"{name}.ply"), xyz.astype(np.float32), np.zeros((len(xyz), 3), np.uint8), True, None)


def _wall_seen_from_one_side(rng: np.random.Generator, n: int) -> np.ndarray:
    """A 10 m × 3 m wall whose points crowd near x = 0 (a scanner standing there), as real scans do."""
    x = 10 * rng.random(n) ** 3
    return np.column_stack([x, np.zeros(n), 3 * rng.random(n)])


@pytest.mark.parametrize("seed", [0, 1])
def test_preview_is_within_budget_and_even(seed: int) -> None:
    rng = np.random.default_rng(seed)
    scans = [_scan("a", _wall_seen_from_one_side(rng, 300_000)), _scan("b", _wall_seen_from_one_side(rng, 100_000))]
    preview = voxel_preview(scans, 20_000)
    points = np.vstack([np.asarray(s.xyz)[i] for s, i in zip(scans, preview.indices, strict=True)])
    assert 10_000 < len(points) <= 20_000
    cells = np.floor(points / preview.voxel_m).astype(np.int64)
    assert len(np.unique(cells, axis=0)) == len(points), "one point per voxel"
    near, far = (np.sum((points[:, 0] >= a) & (points[:, 0] < a + 1)) for a in (0.0, 8.0))
    assert far / near > 0.5, "the far end keeps its share (a random sample would keep ~1/100 of the near end's)"


def test_small_scans_are_shown_whole() -> None:
    scans = [_scan("a", np.random.default_rng(0).random((500, 3)))]
    assert [len(i) for i in voxel_preview(scans, 1000).indices] == [500]


def test_preview_is_cached_for_the_next_start(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    write_ply(tmp_path / "s.ply", _wall_seen_from_one_side(rng, 50_000).astype(np.float32),
              np.zeros((50_000, 3), np.uint8))
    project, _ = create_project(tmp_path / "p", [tmp_path / "s.ply"])
    scans = project.load_scans()
    first = cached_preview(project, scans, 5_000)
    (stored,) = (tmp_path / "p" / "cache" / "preview").iterdir()
    again = cached_preview(project, scans, 5_000)
    assert np.array_equal(first.indices[0], again.indices[0]) and first.voxel_m == again.voxel_m
    stored.write_bytes(b"truncated")
    assert np.array_equal(cached_preview(project, scans, 5_000).indices[0], first.indices[0])


def test_scans_seeing_the_same_surface_share_its_voxels() -> None:
    rng = np.random.default_rng(4)
    wall = _wall_seen_from_one_side(rng, 200_000) - 5.0  # negative coordinates too
    first, second = wall[:100_000], wall[100_000:]
    scans = [_scan("a", first), _scan("b", second[second[:, 0] > -1.0])]  # one surface, overlapping stations
    alone = voxel_preview(scans[:1], 10_000)
    both = voxel_preview(scans, 10_000)
    points = np.vstack([np.asarray(s.xyz)[i] for s, i in zip(scans, both.indices, strict=True)])
    cells = np.floor(points / both.voxel_m).astype(np.int64)
    assert len(np.unique(cells, axis=0)) == len(points), "a voxel seen by two scans keeps one point"
    assert both.voxel_m == pytest.approx(alone.voxel_m, rel=0.2)


def test_scans_keyed_a_group_at_a_time_give_the_same_preview(monkeypatch: pytest.MonkeyPatch) -> None:
    """Many scans are keyed a few at a time (bounded memory); the points chosen are those of one pass."""
    from pipeline import decimate

    rng = np.random.default_rng(5)
    scans = [_scan(f"s{k}", _wall_seen_from_one_side(rng, 40_000) + [0.0, 0.0, 0.01 * k]) for k in range(5)]
    whole = voxel_preview(scans, 15_000)
    monkeypatch.setattr(decimate, "_GROUP_POINTS", 90_000)  # groups of two scans, then one
    grouped = voxel_preview(scans, 15_000)
    assert grouped.voxel_m == whole.voxel_m
    assert all(np.array_equal(a, b) for a, b in zip(whole.indices, grouped.indices, strict=True))
    points = np.vstack([np.asarray(s.xyz)[i] for s, i in zip(scans, grouped.indices, strict=True)])
    assert len(np.unique(np.floor(points / grouped.voxel_m).astype(np.int64), axis=0)) == len(points)
