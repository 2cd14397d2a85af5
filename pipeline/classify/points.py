"""The raw points' face cue of the type decision (issue 12): which look-alike front the scanned points fit best.

On sparsely scanned walls (0.3–0.5 points a 5 mm pixel) the orthoimage fills most pixels from their neighbours,
and what tells a 3-gang switch from a 1-gang one (two 2 × 2 px side toggles, 15 grey levels darker) is blurred
into the plate. Here each raw point near the place is compared with each template's grey front at its exact
sub-pixel position: per scan station a gain and an offset are fitted (exposure differs between stations), the
template may shift by up to a pixel in quarter pixels, and the residual sums of squares give Gaussian
log-likelihoods (noise: the best fit's residual variance). Over 42 switches of the typing examples their ratio
told 1- from 3-gang with an area under the ROC curve of 0.997 (`benchmarks/typing_points.py`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from pipeline.geometry import WallFrame
from pipeline.library import Template
from pipeline.models import WallRecord
from pipeline.recognition import Box
from pipeline.tiles import Points

_SHIFTS_PX = np.arange(-1.0, 1.01, 0.25)
_RIM_PX = 2
"""The plate's rim is left out: its grazing returns say nothing about the face."""
_FRONT_MM = 40.0
"""Points further off the wall plane than this are not the plate."""
MIN_POINTS = 20
"""Fewer points on the face than this: no vote."""
CLIP = 10.0
"""The most a type's log-likelihood may fall below its best look-alike's: a ratio of +36 and one of +10 both
say the same thing, and a mis-registered station must not outvote every other cue."""
SAME_SHAPE_MM = 0.5
"""Types whose depth templates differ by no more than this everywhere are of one shape: only their faces differ."""
_GREY = np.array([0.299, 0.587, 0.114], np.float32)


@dataclass(frozen=True)
class PlatePoints:
    """The raw points in front of a template's box."""

    grey: np.ndarray
    """(n,) float32 grey level of each point."""
    station: np.ndarray
    """(n,) int index of the scan station."""
    x: np.ndarray
    y: np.ndarray
    """(n,) float64 column and row in the box, pixels (pixel centres at .5)."""


class PointReader(Protocol):
    """What is read from: a `tiles.TileStore`."""

    @property
    def offset(self) -> np.ndarray: ...

    def read_box(self, lo: np.ndarray, hi: np.ndarray) -> Points: ...


@dataclass(frozen=True)
class WallPoints:
    """One wall's raw points, read from the tile store near one place at a time (never the whole band)."""

    store: PointReader
    frame: WallFrame
    """The wall's frame in the store's local coordinates."""
    height_px: int
    pixel_size_m: float

    @classmethod
    def of_wall(cls, store: PointReader, record: WallRecord, height_px: int, pixel_size_m: float) -> WallPoints:
        """The points of the wall `record` (world frame) whose orthoimage has `height_px` rows."""
        frame = WallFrame.from_wall(record).translated(-store.offset)
        return cls(store, frame, height_px, pixel_size_m)

    def near(self, box: Box, margin_px: float = 2.0) -> PlatePoints:
        """The points within `_FRONT_MM` of the wall plane in front of `box` (plus `margin_px`)."""
        px = self.pixel_size_m
        u = np.array([box[0] - margin_px, box[2] + margin_px]) * px
        v = (self.height_px - np.array([box[3] + margin_px, box[1] - margin_px])) * px
        depth = np.array([-1.0, 1.0]) * _FRONT_MM / 1000
        corners = self.frame.to_world(u[[0, 1, 0, 1, 0, 1, 0, 1]], v[[0, 0, 1, 1, 0, 0, 1, 1]],
                                      depth[[0, 0, 0, 0, 1, 1, 1, 1]])
        points = self.store.read_box(corners.min(axis=0), corners.max(axis=0))
        s, t, off = self.frame.to_wall(points.xyz.astype(np.float64))
        front = np.abs(off) * 1000 < _FRONT_MM
        grey = points.rgb[front].astype(np.float32) @ _GREY
        return PlatePoints(grey, points.station[front].astype(np.int64), s[front] / px - box[0],
                           self.height_px - t[front] / px - box[1])


def one_shape(templates: list[Template], chosen: str) -> list[int]:
    """Indices of the templates of the same shape as `chosen`'s (itself included) that draw a colour front."""
    base = next(t for t in templates if t.name == chosen)
    return [k for k, t in enumerate(templates) if t.colour is not None and t.depth_mm.shape == base.depth_mm.shape
            and float(np.abs(t.depth_mm - base.depth_mm).max()) <= SAME_SHAPE_MM]


def grey_front(template: Template) -> np.ndarray:
    """The template's colour front as grey levels (h, w) float32, weighted as the points' grey."""
    assert template.colour is not None
    return template.colour.astype(np.float32) @ _GREY


def residual(points: PlatePoints, front: np.ndarray) -> tuple[float, int]:
    """The least residual sum of squares of the points' grey against `front` (h, w) over the shifts, with a gain
    and an offset per station; and over how many points (0: too few on the face at every shift)."""
    height, width = front.shape
    stations = np.unique(points.station, return_inverse=True)[1].ravel()
    best, count = np.inf, 0
    for dx in _SHIFTS_PX:
        for dy in _SHIFTS_PX:
            tx, ty = points.x + dx - 0.5, points.y + dy - 0.5
            face = (tx >= _RIM_PX) & (tx <= width - 1 - _RIM_PX) & (ty >= _RIM_PX) & (ty <= height - 1 - _RIM_PX)
            n = int(face.sum())
            if n < MIN_POINTS:
                continue
            total = _station_fit_rss(_bilinear(front, tx[face], ty[face]), points.grey[face], stations[face])
            if total < best:
                best, count = total, n
    return best, count


def log_likelihoods(points: PlatePoints, fronts: list[np.ndarray]) -> np.ndarray | None:
    """Per front, the points' Gaussian log-likelihood under it, relative to the mean over the fronts, each at
    most `CLIP` below the best; None when too few points fall on the face."""
    fits = [residual(points, front) for front in fronts]
    count = fits[0][1]
    rss = np.array([r for r, _ in fits])
    if count == 0 or not np.isfinite(rss).all():
        return None
    noise = max(float(rss.min()) / count, 1e-6)
    values = np.maximum(-(rss - rss.min()) / (2 * noise), -CLIP)
    return values - values.mean()


def _bilinear(image: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """`image` sampled at (x, y) (pixel centres at integers), all inside."""
    x0 = np.minimum(np.floor(x).astype(int), image.shape[1] - 2)
    y0 = np.minimum(np.floor(y).astype(int), image.shape[0] - 2)
    fx, fy = x - x0, y - y0
    top = image[y0, x0] * (1 - fx) + image[y0, x0 + 1] * fx
    bottom = image[y0 + 1, x0] * (1 - fx) + image[y0 + 1, x0 + 1] * fx
    return top * (1 - fy) + bottom * fy


def _station_fit_rss(drawn: np.ndarray, grey: np.ndarray, station: np.ndarray) -> float:
    """Residual sum of squares of `grey` regressed on `drawn` with a gain and an offset per station (`station`:
    0 … k − 1); a station whose points see one grey level of the drawing gets its offset only."""
    n = np.maximum(np.bincount(station), 1).astype(np.float64)
    dx = drawn - (np.bincount(station, drawn) / n)[station]
    dy = grey - (np.bincount(station, grey) / n)[station]
    sxx = np.bincount(station, dx * dx)
    sxy = np.bincount(station, dx * dy)
    syy = np.bincount(station, dy * dy)
    explained = np.divide(sxy * sxy, sxx, out=np.zeros_like(sxx), where=sxx > 1e-9)
    return float(np.sum(np.maximum(syy - explained, 0.0)))
