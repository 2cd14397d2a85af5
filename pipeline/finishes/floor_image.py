"""A storey's floor as an orthoimage (`pipeline.finishes.floors` describes the method): where it is, the
rasteriser on a horizontal frame, and the box of points each window of it reads (`pipeline.box_read`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.geometry import WallFrame
from pipeline.models import OrthoParams
from pipeline.ortho import Window, image_shape, rasterise
from pipeline.wallimages import WallSet
from pipeline.walls import Wall

FLOOR_BAND_M = 0.03
"""Points this close above or below a storey's floor height are its floor (a sill, a rug's edge or a stair's
bottom tread are not; furniture stands higher)."""
MARGIN_M = 0.05
"""The floor image reaches this far beyond the storey's faces."""
_X, _Y, _Z = np.eye(3)


@dataclass(frozen=True)
class StoreyFloor:
    """Where a storey's floor is: local metres."""

    storey: str
    floor_z: float
    bounds: tuple[float, float, float, float]
    """(x0, y0, x1, y1) plan extent of the image."""

    @property
    def frame(self) -> WallFrame:
        """u = +x, v = +y, normal = +z, origin at (x0, y0, floor_z): u × v = normal, as a wall's frame."""
        x0, y0, _, _ = self.bounds
        return WallFrame(np.array([x0, y0, self.floor_z]), _X, _Y, _Z)


@dataclass(frozen=True)
class FloorImage:
    """The top-down orthoimage of one storey's floor (pixel (r, c) covers x ∈ x0 + [c, c + 1)·res,
    y ∈ y0 + [H − 1 − r, H − r)·res, as a wall's does in u and v)."""

    floor: StoreyFloor
    rgb: np.ndarray
    """(H, W, 3) uint8: the scans' colour gains applied."""
    depth_mm: np.ndarray
    """(H, W) float32 height above the floor, NaN where not seen."""
    count: np.ndarray
    """(H, W) uint16 points per pixel."""
    valid: np.ndarray
    """(H, W) bool observed (or a filled pinhole)."""
    pixel_size_m: float


class _Slab(Wall):
    """A storey's floor as the rasteriser takes a wall: its frame horizontal, its 'height' along +y."""

    floor: StoreyFloor | None = None

    @property
    def frame(self) -> WallFrame:
        assert self.floor is not None
        return self.floor.frame


def storey_floors(wall_set: WallSet) -> list[StoreyFloor]:
    """Each storey's floor height (the median of its faces' bottom edges) and the plan extent of its faces.

    A project of one room (faces without a storey) has one floor, "S1".
    """
    by_storey: dict[str, list[Wall]] = {}
    for face in wall_set.faces:
        by_storey.setdefault(face.wall.storey or "S1", []).append(face.wall)
    floors = []
    for storey, walls in sorted(by_storey.items()):
        ends = np.array([end for w in walls for end in (w.origin, w.origin + w.frame.u * w.width)], float)
        low, high = ends[:, :2].min(axis=0) - MARGIN_M, ends[:, :2].max(axis=0) + MARGIN_M
        floor_z = float(np.median([w.origin[2] for w in walls]))
        floors.append(StoreyFloor(storey, floor_z, (float(low[0]), float(low[1]), float(high[0]), float(high[1]))))
    return floors


def image_floor(xyz: np.ndarray, rgb: np.ndarray, floor: StoreyFloor, params: OrthoParams | None = None, *,
                station: np.ndarray | None = None, gains: np.ndarray | None = None,
                window: Window | None = None) -> FloorImage:
    """The floor image of one storey (or the `window` of it, in its pixels: see `pipeline.ortho.rasterise`).

    Args:
        xyz: (N, 3) points, local metres (any; those off the floor's band are left out).
        rgb: (N, 3) their colours.
        floor: the storey's floor height and extent.
        params: the orthoimage parameters (pixel size, pinholes); its band is replaced by `FLOOR_BAND_M` either
            side.
        station: (N,) the scan of each point, with `gains` (S, 3) the scans' colour gains.
        window: (row, col, rows, cols) of the storey's image, or None for all of it.
    """
    params = floor_params(params)
    raster = rasterise(xyz, rgb, slab(floor), params, station=station, gains=gains, window=window, majority=False,
                       as_scanned=False)
    colour = raster.balanced.copy()
    colour[~raster.valid] = 0
    return FloorImage(floor, colour, raster.depth_mm, raster.count, raster.valid, params.pixel_size_m)


def floor_params(params: OrthoParams | None) -> OrthoParams:
    """The orthoimage parameters with the floor's band, `FLOOR_BAND_M` either side."""
    return (params or OrthoParams()).model_copy(update={"band_behind_m": FLOOR_BAND_M, "band_front_m": FLOOR_BAND_M})


def slab(floor: StoreyFloor) -> Wall:
    """The storey's floor as the rasteriser takes a wall."""
    x0, y0, x1, y1 = floor.bounds
    wall = _Slab(floor.frame.origin, _Z, x1 - x0, y1 - y0, 0, 0.0, id=f"{floor.storey} floor", storey=floor.storey)
    wall.floor = floor
    return wall


def floor_shape(floor: StoreyFloor, pixel_size_m: float) -> tuple[int, int]:
    """(H, W) pixels of the storey's floor image."""
    return image_shape(slab(floor), pixel_size_m)


def window_box(floor: StoreyFloor, window: Window, pixel_size_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) local metres of the points a window of the floor image can hold: its pixels' extent and one pixel
    more (the rasteriser rounds in float32), within the storey's bounds (where the whole image reads) and the
    floor's band."""
    x0, y0, x1, y1 = floor.bounds
    height, _ = floor_shape(floor, pixel_size_m)
    row, col, rows, cols = window
    lo = np.array([max(x0 + (col - 1) * pixel_size_m, x0), max(y0 + (height - row - rows - 1) * pixel_size_m, y0),
                   floor.floor_z - FLOOR_BAND_M])
    hi = np.array([min(x0 + (col + cols + 1) * pixel_size_m, x1), min(y0 + (height - row + 1) * pixel_size_m, y1),
                   floor.floor_z + FLOOR_BAND_M])
    return lo, hi
