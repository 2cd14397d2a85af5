"""The points of a box, wherever they are kept: one reader type for every stage that reads around a face, a
floor or a cluster (the building's refits, the floors, the free-standing objects), so each stage is written once
for a project's tile store, for a cluster's task and for scan files read into memory.

`TileStore.read_box` is one already; `StoreBoxes` is the same for a cluster (a path, so a task pickles it and
opens the store where it runs); `scans_boxes` reads scans in memory as the store would have stored them: the same
points, the same order, the same exact float64 bounds.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.io import Scan
from pipeline.tiles import Points, TileStore

BoxRead = Callable[[np.ndarray, np.ndarray], Points]
"""(lo, hi) local metres, (3,) each → the points with lo ≤ xyz ≤ hi, in merged-cloud order."""


@dataclass(frozen=True)
class StoreBoxes:
    """`TileStore.read_box` of a project's store, carried by its folder: a cluster's task pickles it and opens the
    store where it runs."""

    folder: Path
    cached: bool = True
    """Whether the tiles read are kept in the process's tile cache (`TileStore.read`)."""

    def __call__(self, lo: np.ndarray, hi: np.ndarray) -> Points:
        return TileStore.open(self.folder).read_box(lo, hi, cached=self.cached)


def scans_boxes(scans: Sequence[Scan]) -> BoxRead:
    """The points of a box from scans in memory (`asis detect SCAN...`): each scan's index is its station, each
    point's place in the scans one after another its index."""
    starts = np.cumsum([0] + [s.n_points for s in scans]).astype(np.uint64)

    def read(lo: np.ndarray, hi: np.ndarray) -> Points:
        lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)  # compared exactly, as the store does
        parts = []
        for n, scan in enumerate(scans):
            rows = _rows_in_box(scan.xyz, lo, hi)
            parts.append(Points(np.take(scan.xyz, rows, axis=0), np.take(scan.rgb, rows, axis=0),
                                np.full(len(rows), n, np.uint16), starts[n] + rows.astype(np.uint64)))
        return Points.concatenate(parts)

    return read


def _rows_in_box(xyz: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Indices of the points (N, 3) with lo ≤ xyz ≤ hi: x over all of them, y and z over those left (a box around
    one face holds a small part of a building's scans, so this is ~3× fewer comparisons than a mask per axis)."""
    rows = np.flatnonzero((xyz[:, 0] >= lo[0]) & (xyz[:, 0] <= hi[0]))
    for axis in (1, 2):
        column = xyz[rows, axis]
        rows = rows[(column >= lo[axis]) & (column <= hi[axis])]
    return rows
