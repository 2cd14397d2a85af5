"""The finish map of one wall: a label image of regions at a coarse pixel, and each region's finish.

A `FinishMap` is what classification returns, what the wall cache keeps next to the orthoimages, what the
review app draws and corrects, and what the exports read (as `WallFinishes`, its JSON form with each region's
rectangles in wall metres). Region ids are stable: a reviewer's correction changes a region's finish, never its
id, so a journal entry "region 3 of W7 is wood" stays meaningful.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from pipeline.finishes.classes import FINISHES, Finish, FloorFinish

_RECORD = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)


class FinishRegion(BaseModel):
    """One connected region of a wall (or a floor) in one finish."""

    model_config = _RECORD

    id: int = Field(ge=1)
    """Its value in the label image."""
    finish: Finish | FloorFinish
    """One of `FINISHES` on a wall, of `FLOOR_FINISHES` on a floor."""
    confidence: float = Field(ge=0.0, le=1.0)
    """Mean classifier probability of `finish` over the region's cells (1.0 once a reviewer set it)."""
    area_m2: float = Field(ge=0.0)
    reviewed: bool = False
    """A reviewer set the finish (`pipeline.finishes.review.correct_region`)."""


class FinishRegionRecord(FinishRegion):
    """A region as the detections file and the exports carry it: with its shape as rectangles."""

    rects: list[tuple[float, float, float, float]] = Field(default_factory=list)
    """(u0, v0, u1, v1) in wall metres, disjoint, covering the region."""


class WallFinishes(BaseModel):
    """`finishes[]` of a detections file: one wall's regions."""

    model_config = _RECORD

    wall: str
    cell_size_m: float = Field(gt=0)
    regions: list[FinishRegionRecord]

    def region_at(self, u_m: float, v_m: float) -> int:
        """The region id at a point of the wall (wall metres), 0 for none, as `FinishMap.region_at`."""
        return _record_region_at(self.regions, u_m, v_m)


class FloorFinishes(BaseModel):
    """`floors[]` of a detections file: one storey's floor finish regions."""

    model_config = _RECORD

    storey: str
    origin: tuple[float, float, float]
    """World metres: the floor image's corner (x0, y0, floor height); rectangles are (x, y) from it."""
    cell_size_m: float = Field(gt=0)
    regions: list[FinishRegionRecord]
    """Each with its rectangles (x0, y0, x1, y1) in metres from `origin` along world x and y."""

    def region_at(self, x_m: float, y_m: float) -> int:
        """The region id at a point of the floor (metres from `origin` along x and y), 0 for none."""
        return _record_region_at(self.regions, x_m, y_m)


@dataclass(frozen=True)
class FinishMap:
    """One wall's finishes: region labels per cell and what each region is."""

    wall: str
    cell_size_m: float
    """Edge of a label cell, metres (4 orthoimage pixels)."""
    top_m: float
    """v of the label image's top edge (the orthoimage's rows × pixel size), metres: row i spans
    v ∈ [top_m − (i + 1)·cell_size_m, top_m − i·cell_size_m)."""
    labels: np.ndarray
    """(h, w) int32 region id per cell, 0 where no finish is seen (openings, unseen wall)."""
    regions: tuple[FinishRegion, ...]
    palette: tuple[str, ...] = FINISHES
    """The finishes its regions are of: `FINISHES` on a wall, `FLOOR_FINISHES` on a floor."""

    def region(self, region_id: int) -> FinishRegion:
        for region in self.regions:
            if region.id == region_id:
                return region
        raise KeyError(region_id)

    def classes(self) -> np.ndarray:
        """(h, w) uint8 finish index per cell: k for palette[k − 1], 0 for none."""
        lookup = np.zeros(int(self.labels.max(initial=0)) + 1, np.uint8)
        for region in self.regions:
            lookup[region.id] = self.palette.index(region.finish) + 1
        return lookup[self.labels]

    @property
    def bounds_m(self) -> tuple[float, float, float, float]:
        """(u0, v0, u1, v1) wall metres of the map's cells: u from 0, v down from `top_m`."""
        rows, cols = self.labels.shape
        return 0.0, self.top_m - rows * self.cell_size_m, cols * self.cell_size_m, self.top_m

    def region_at(self, u_m: float, v_m: float) -> int:
        """The region id at a point of the wall (wall metres), 0 for none: what a click on the wall picks."""
        row = int(np.floor((self.top_m - v_m) / self.cell_size_m))
        col = int(np.floor(u_m / self.cell_size_m))
        if 0 <= row < self.labels.shape[0] and 0 <= col < self.labels.shape[1]:
            return int(self.labels[row, col])
        return 0

    def record(self, width_m: float, height_m: float) -> WallFinishes:
        """The JSON form, each region's cells as rectangles clipped to the wall's `width_m` × `height_m`."""
        rects = region_rectangles(self.labels, self.cell_size_m, self.top_m, width_m, height_m)
        regions = [FinishRegionRecord(**r.model_dump(), rects=rects.get(r.id, [])) for r in self.regions]
        return WallFinishes(wall=self.wall, cell_size_m=self.cell_size_m, regions=regions)


def _record_region_at(regions: list[FinishRegionRecord], u_m: float, v_m: float) -> int:
    for region in regions:
        if any(u0 <= u_m < u1 and v0 <= v_m < v1 for u0, v0, u1, v1 in region.rects):
            return region.id
    return 0


def region_rectangles(labels: np.ndarray, cell_size_m: float, top_m: float, width_m: float, height_m: float
                      ) -> dict[int, list[tuple[float, float, float, float]]]:
    """Region id → disjoint rectangles (u0, v0, u1, v1) in wall metres covering its cells.

    Runs of one label along each row, then runs with the same columns on consecutive rows joined: a few
    hundred rectangles for a wall, exact to the cell.
    """
    h, w = labels.shape
    if h == 0 or w == 0:
        return {}
    change = np.ones((h, w), bool)
    change[:, 1:] = labels[:, 1:] != labels[:, :-1]
    rows, starts = np.nonzero(change)
    ends = np.empty_like(starts)
    ends[:-1] = np.where(rows[1:] == rows[:-1], starts[1:], w)
    ends[-1] = w
    values = labels[rows, starts]
    boxes: dict[int, list[tuple[int, int, int, int]]] = {}
    growing: dict[tuple[int, int, int], int] = {}  # (label, c0, c1) → first row, for runs still growing
    bounds = np.searchsorted(rows, np.arange(h + 1))
    for row in range(h + 1):
        here: dict[tuple[int, int, int], int] = {}
        if row < h:
            lo, hi = bounds[row], bounds[row + 1]
            for c0, c1, value in zip(starts[lo:hi].tolist(), ends[lo:hi].tolist(), values[lo:hi].tolist()):
                if value != 0:
                    here[(value, c0, c1)] = growing.pop((value, c0, c1), row)
        for (value, c0, c1), first in growing.items():  # runs that did not go on into this row
            boxes.setdefault(value, []).append((first, row, c0, c1))
        growing = here
    out: dict[int, list[tuple[float, float, float, float]]] = {}
    for value, cells in boxes.items():
        for r0, r1, c0, c1 in cells:
            u0, u1 = c0 * cell_size_m, min(c1 * cell_size_m, width_m)
            v0, v1 = max(top_m - r1 * cell_size_m, 0.0), min(top_m - r0 * cell_size_m, height_m)
            if u1 > u0 and v1 > v0:
                out.setdefault(value, []).append((round(u0, 4), round(v0, 4), round(u1, 4), round(v1, 4)))
    return out
