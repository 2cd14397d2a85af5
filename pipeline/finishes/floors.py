"""Floor finishes (issue 15, part 1, "and floors likewise"): a top-down orthoimage of each storey's floor,
classified per cell into floor tiles, parquet, carpet, vinyl or polished concrete and fused into regions as a
wall's finishes are (`classify.classify_cells`, the same descriptors and fusion; a forest of its own, trained on
floor cells, `model.load_floor_classifier`).

A storey's floor is where its wall faces start (every face's origin is on its room's floor), over the plan
extent of those faces. The floor image is the wall rasteriser (`pipeline.ortho.rasterise`) on a horizontal
frame — u = +x, v = +y, normal = +z, so row 0 is the storey's far (+y) edge, as a plan is drawn — over the
points within `FLOOR_BAND_M` of the floor height, with the scans' colour gains and the light flattened as on
walls. Furniture and things standing on the floor hide it: there it is not seen and takes its neighbours'
finish, as a wall does behind a socket.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from pipeline.finishes.classes import FLOOR_FINISHES
from pipeline.finishes.classify import classify_cells
from pipeline.finishes.features import grid_shape, surface_pixels
from pipeline.finishes.model import FinishClassifier, load_floor_classifier
from pipeline.finishes.record import FinishMap, FinishRegionRecord
from pipeline.geometry import WallFrame
from pipeline.models import FinishParams, OrthoParams
from pipeline.normalise import flatten_illumination
from pipeline.ortho import rasterise
from pipeline.tiles import TileStore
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
    """(H, W, 3) uint8: the scans' colour gains applied, the light flattened."""
    depth_mm: np.ndarray
    """(H, W) float32 height above the floor, NaN where not seen."""
    count: np.ndarray
    """(H, W) uint16 points per pixel."""
    valid: np.ndarray
    """(H, W) bool observed (or a filled pinhole)."""
    pixel_size_m: float


class FloorFinishes(BaseModel):
    """`floors[]` of a detections file: one storey's floor finish regions."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)

    storey: str
    origin: tuple[float, float, float]
    """World metres: the floor image's corner (x0, y0, floor height); rectangles are (x, y) from it."""
    cell_size_m: float = Field(gt=0)
    regions: list[FinishRegionRecord]
    """Each with its rectangles (x0, y0, x1, y1) in metres from `origin` along world x and y."""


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
    for image in wall_set.images:
        by_storey.setdefault(image.wall.storey or "S1", []).append(image.wall)
    floors = []
    for storey, walls in sorted(by_storey.items()):
        ends = np.array([end for w in walls for end in (w.origin, w.origin + w.frame.u * w.width)], float)
        low, high = ends[:, :2].min(axis=0) - MARGIN_M, ends[:, :2].max(axis=0) + MARGIN_M
        floor_z = float(np.median([w.origin[2] for w in walls]))
        floors.append(StoreyFloor(storey, floor_z, (float(low[0]), float(low[1]), float(high[0]), float(high[1]))))
    return floors


def image_floor(xyz: np.ndarray, rgb: np.ndarray, floor: StoreyFloor, params: OrthoParams | None = None, *,
                station: np.ndarray | None = None, gains: np.ndarray | None = None) -> FloorImage:
    """The floor image of one storey.

    Args:
        xyz: (N, 3) points, local metres (any; those off the floor's band are left out).
        rgb: (N, 3) their colours.
        floor: the storey's floor height and extent.
        params: the orthoimage parameters (pixel size, pinholes, light flattening scale); its band is replaced
            by `FLOOR_BAND_M` either side.
        station: (N,) the scan of each point, with `gains` (S, 3) the scans' colour gains.
    """
    params = (params or OrthoParams()).model_copy(update={"band_behind_m": FLOOR_BAND_M,
                                                           "band_front_m": FLOOR_BAND_M})
    x0, y0, x1, y1 = floor.bounds
    slab = _Slab(floor.frame.origin, _Z, x1 - x0, y1 - y0, 0, 0.0, id=f"{floor.storey} floor", storey=floor.storey)
    slab.floor = floor
    raster = rasterise(xyz, rgb, slab, params, station=station, gains=gains)
    pixel = params.pixel_size_m
    colour = flatten_illumination(raster.balanced, raster.valid, pixel, params.illumination_scale_m)
    colour[~raster.valid] = 0
    return FloorImage(floor, colour, raster.depth_mm, raster.count, raster.valid, pixel)


def floor_images(store: TileStore, wall_set: WallSet, params: OrthoParams | None = None, *,
                 gains: np.ndarray | None = None) -> tuple[list[FloorImage], list[str]]:
    """Every storey's floor image from a tile store, and a warning per storey whose floor no scan saw."""
    params = params or OrthoParams()
    images, warnings = [], []
    for floor in storey_floors(wall_set):
        x0, y0, x1, y1 = floor.bounds
        points = store.read_box(np.array([x0, y0, floor.floor_z - FLOOR_BAND_M]),
                                np.array([x1, y1, floor.floor_z + FLOOR_BAND_M]))
        if len(points) == 0:
            warnings.append(f"{floor.storey}: no point on its floor at {floor.floor_z:.2f} m; no floor finishes")
            continue
        images.append(image_floor(points.xyz, points.rgb, floor, params, station=points.station, gains=gains))
    return images, warnings


def classify_floor(image: FloorImage, *, params: FinishParams | None = None,
                   classifier: FinishClassifier | None = None) -> FinishMap | None:
    """The floor finish map of a storey (`FinishMap.wall` is the storey id, its v is plan y), None when the
    image sees no floor at all.

    Args:
        image: the storey's floor image.
        params: window size, fusion and region thresholds (default `FinishParams()`).
        classifier: the floors' forest (default `load_floor_classifier`).
    """
    params = params or FinishParams()
    surface = surface_pixels(image.valid, image.valid, image.depth_mm)
    if not surface.any():
        return None
    classifier = classifier or load_floor_classifier(params.trees)
    area = np.ones(grid_shape(surface.shape, params.cell_px), bool)
    labels, regions = classify_cells(image.rgb, surface, image.depth_mm, area, pixel_size_m=image.pixel_size_m,
                                     params=params, classifier=classifier)
    return FinishMap(image.floor.storey, params.cell_px * image.pixel_size_m, image.rgb.shape[0] * image.pixel_size_m,
                     labels, regions, FLOOR_FINISHES)


def floor_record(finish_map: FinishMap, floor: StoreyFloor, world_offset: np.ndarray) -> FloorFinishes:
    """The detections file's form of a storey's floor finish map."""
    x0, y0, x1, y1 = floor.bounds
    wall_form = finish_map.record(x1 - x0, y1 - y0)
    corner = floor.frame.origin + np.asarray(world_offset, float)
    return FloorFinishes(storey=floor.storey, origin=(float(corner[0]), float(corner[1]), float(corner[2])),
                         cell_size_m=finish_map.cell_size_m, regions=wall_form.regions)

