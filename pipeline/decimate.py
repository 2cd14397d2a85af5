"""Preview decimation: at most `budget` points of a set of scans, one per voxel, so the preview has an even
spatial density (a uniform random sample keeps the scanner's bias: most points within a metre of each
station, where the browser then draws them on top of each other) and can be drawn with points as large as
the voxels, closing surfaces without overdraw.
"""

from __future__ import annotations

import hashlib
import io
import json
import zipfile
from dataclasses import dataclass

import numpy as np
import pandas as pd

from pipeline import atomic
from pipeline.io import Scan
from pipeline.project import Project

DEFAULT_POINT_BUDGET = 2_000_000
"""Browsers draw a few million points fluently (DESIGN.md §6)."""
_PROBE_POINTS = 1_000_000
_PROBE_VOXEL_M = 0.05
"""Surfaces occupy area / size² voxels: counted once at 5 cm on a subsample, that gives the size for the budget."""


@dataclass
class Preview:
    indices: list[np.ndarray]
    """Per scan, sorted indices of its preview points."""
    voxel_m: float
    """The voxel edge; draw points about this large."""


def voxel_preview(scans: list[Scan], budget: int, seed: int = 0) -> Preview:
    """One point per occupied voxel of the size that makes about `budget` voxels, cut to `budget` at most."""
    sizes = np.array([s.n_points for s in scans])
    total = int(sizes.sum())
    if total <= budget:
        return Preview([np.arange(n) for n in sizes], _spacing(scans, total))
    voxel = _voxel_for(scans, budget, seed)
    chosen = _first_in_each_voxel(scans, voxel)
    if len(chosen) > budget:
        chosen = np.sort(np.random.default_rng(seed).choice(chosen, size=budget, replace=False))
    ends = np.cumsum(sizes)  # the scans lie one after the other in `keys`: split the sorted positions by scan
    parts = np.split(chosen, np.searchsorted(chosen, ends[:-1]))
    return Preview([part - (end - size) for part, end, size in zip(parts, ends, sizes)], voxel)


def _first_in_each_voxel(scans: list[Scan], voxel: float) -> np.ndarray:
    """Sorted positions (in the scans one after the other) of the first point of each occupied voxel.

    Scans are keyed a group of at most `_GROUP_POINTS` at a time, each group's new voxels checked against the
    voxels taken before, so the memory is that of a group (~24 bytes a point), not of the project.
    """
    seen = np.zeros(0, np.int64)
    chosen, start = [], 0
    for group in _groups(scans):
        keys = np.concatenate([_keys(np.asarray(s.xyz), voxel) for s in group])
        first = np.flatnonzero(~pd.Series(keys).duplicated().to_numpy())  # hashing, not sorting: linear
        first = first[~np.isin(keys[first], seen, assume_unique=True)]
        seen = np.union1d(seen, keys[first])
        chosen.append(first + start)
        start += len(keys)
    return np.concatenate(chosen)


def _groups(scans: list[Scan]) -> list[list[Scan]]:
    """Consecutive scans in groups of at most `_GROUP_POINTS` points (a larger scan makes a group alone)."""
    groups: list[list[Scan]] = [[]]
    held = 0
    for scan in scans:
        if groups[-1] and held + scan.n_points > _GROUP_POINTS:
            groups.append([])
            held = 0
        groups[-1].append(scan)
        held += scan.n_points
    return groups


_GROUP_POINTS = 20_000_000
_METHOD = 2
"""Part of the cache key: a preview cached by an earlier way of choosing the points is computed again."""
_CELL_BITS = 21
"""Cells per axis: 2²¹ voxels either side of the local origin (20 km at 1 cm) fit one int64 key."""


def _keys(xyz: np.ndarray, voxel: float) -> np.ndarray:
    """One int64 per point naming its voxel, the same for every scan (scans share the local frame)."""
    cells = np.floor(xyz / np.float32(voxel)).astype(np.int64) + (1 << (_CELL_BITS - 1))
    cells &= (1 << _CELL_BITS) - 1
    return (cells[:, 0] << (2 * _CELL_BITS)) | (cells[:, 1] << _CELL_BITS) | cells[:, 2]


def _voxel_for(scans: list[Scan], budget: int, seed: int) -> float:
    rng = np.random.default_rng(seed)
    total = sum(s.n_points for s in scans)
    probe = [np.asarray(s.xyz)[rng.random(s.n_points) < _PROBE_POINTS / total] for s in scans]
    occupied = len(np.unique(np.concatenate([_keys(p, _PROBE_VOXEL_M) for p in probe])))
    return float(_PROBE_VOXEL_M * np.sqrt(occupied / budget))


def _spacing(scans: list[Scan], total: int) -> float:
    """Mean spacing when every point is shown: the bounding box's largest face shared by the points."""
    if total == 0:
        return 0.01
    low = np.min([s.xyz.min(axis=0) for s in scans if s.n_points], axis=0)
    high = np.max([s.xyz.max(axis=0) for s in scans if s.n_points], axis=0)
    extent = np.sort(np.maximum(high - low, 1e-3))
    return float(np.clip(np.sqrt(extent[1] * extent[2] * 4 / total), 0.002, 0.05))


def cached_preview(project: Project, scans: list[Scan], budget: int) -> Preview:
    """`voxel_preview` of the project's scans, kept in `cache/preview/` for the next start of the server."""
    records = [r.model_dump(include={"name", "source_size", "source_mtime_ns", "points"}) for r in project.record.scans]
    described = {"scans": records, "budget": budget, "method": _METHOD}
    key = hashlib.sha256(json.dumps(described, sort_keys=True).encode()).hexdigest()[:16]
    path = project.folder / "cache" / "preview" / f"{key}.npz"
    try:
        with np.load(path) as stored:
            indices = [stored[f"scan{k}"] for k in range(len(scans))]
            if all(len(i) == 0 or i[-1] < s.n_points for i, s in zip(indices, scans)):
                return Preview(indices, float(stored["voxel_m"]))
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        pass  # missing or stale: compute again
    preview = voxel_preview(scans, budget)
    buffer = io.BytesIO()
    arrays = {"voxel_m": np.asarray(preview.voxel_m)} | {f"scan{k}": i for k, i in enumerate(preview.indices)}
    np.savez(buffer, allow_pickle=False, **arrays)
    atomic.write_bytes(path, buffer.getvalue())
    return preview
