"""Steps 1–4 of the method for a set of scans: walls, their orthoimages, colour normalisation, openings.

`build_wall_images` is what `asis walls` and detection call; it reports progress per stage and per wall,
and a wall seen too little to recognise on is kept with a warning (one with no point is skipped), never a failure
of the others.

From a tile store (`pipeline.tiles`) the same images come one wall at a time, reading only what a wall needs:
its band, and the things off the structure between it and its scanners (what casts its shadows). What
`image_walls` takes from the whole cloud is computed once instead: the per-scan colour gains
(`store_station_gains`, from the same points near the wall planes), passed to every wall's task.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import overload

import numpy as np

from pipeline.geometry import WallFrame, rows_where
from pipeline.io import Scan
from pipeline.models import OrthoParams, WallParams, WallRecord
from pipeline.normalise import (
    PLANE_BAND_M,
    gain_step,
    gains_from,
    head_on_map,
    highlight_weighting,
    normalise,
    on_wall_planes,
    plain_wall,
    station_gains,
)
from pipeline.openings import find_openings, opening_mask
from pipeline.ortho import image_shape, rasterise, shadow_region, shadows
from pipeline.progress import Progress
from pipeline.tiles import Points, Selection, TileStore, bounds, in_box
from pipeline.walls import Segmentation, Wall, merged_cloud, segment_walls

_MIN_VALID_SHARE = 0.02
"""A wall whose image is emptier than this has too few points to be worth recognising on."""


@dataclass
class WallImage:
    """The 4-D orthoimage J_CD of one wall with what recognition needs around it."""

    record: WallRecord
    """World frame, openings and warnings."""
    wall: Wall
    """Local frame (the project's float32 coordinates)."""
    rgb_raw: np.ndarray
    """(H, W, 3) uint8 as scanned."""
    rgb: np.ndarray
    """(H, W, 3) uint8 normalised: stations balanced, light flattened, highlights removed."""
    depth_mm: np.ndarray
    """(H, W) float32, + toward the room, NaN where not seen."""
    count: np.ndarray
    """(H, W) uint16 points per pixel."""
    valid: np.ndarray
    """(H, W) bool observed or pinhole-filled."""
    visible: np.ndarray
    """(H, W) bool: the visible wall area (valid, not an opening)."""
    highlights: np.ndarray
    """(H, W) bool: flash highlights that were inpainted."""
    pixel_size_m: float = 0.005
    """The pixel's size (square) the wall was rasterised at, metres. Not the wall's height over its rows: both
    the rows and the columns are rounded up (`ortho.image_shape`), so that ratio is smaller, and a position
    read with it falls short of the truth by up to one pixel per wall height (16 mm, 10 m along a wall)."""


@dataclass(frozen=True)
class Face:
    """What is known of an imaged wall without its images: enough to plan work on it, small enough to hold for
    every face of a building."""

    record: WallRecord
    wall: Wall
    pixel_size_m: float

    @staticmethod
    def of(image: WallImage) -> Face:
        return Face(image.record, image.wall, image.pixel_size_m)


class ReadWhenUsed(Sequence[WallImage]):
    """A wall set's images read one at a time when they are used: a building's are gigabytes (4.3 GB for the 435
    faces of a terrace of 11 houses), most of its work needs only the faces, and what does need the images takes
    them one wall at a time. The last read are kept, up to `keep_bytes` (and always the last one: a wall is often
    asked for again at once); thread-safe (the review app's handlers read from several threads)."""

    def __init__(self, faces: list[Face], read: Callable[[Face], WallImage], *, keep_bytes: int = 0) -> None:
        self.faces = faces
        self.keep_bytes = keep_bytes
        self._read = read
        self._kept: OrderedDict[int, WallImage] = OrderedDict()
        self._lock = threading.Lock()

    def __getstate__(self) -> dict:
        return {"faces": self.faces, "read": self._read, "keep_bytes": self.keep_bytes}  # what it holds stays here

    def __setstate__(self, state: dict) -> None:
        self.__init__(state["faces"], state["read"], keep_bytes=state["keep_bytes"])  # type: ignore[misc]

    def __len__(self) -> int:
        return len(self.faces)

    @overload
    def __getitem__(self, index: int) -> WallImage: ...

    @overload
    def __getitem__(self, index: slice) -> list[WallImage]: ...

    def __getitem__(self, index: int | slice) -> WallImage | list[WallImage]:
        if isinstance(index, slice):
            return [self[k] for k in range(len(self.faces))[index]]
        index = range(len(self.faces))[index]  # a negative index counted from the end; IndexError past it
        with self._lock:
            if index in self._kept:
                self._kept.move_to_end(index)
                return self._kept[index]
        image = self._read(self.faces[index])
        with self._lock:
            self._kept[index] = image
            while len(self._kept) > 1 and sum(map(image_bytes, self._kept.values())) > self.keep_bytes:
                self._kept.popitem(last=False)
        return image


def image_bytes(image: WallImage) -> int:
    """The memory a wall's images take."""
    return sum(a.nbytes for a in (image.rgb_raw, image.rgb, image.depth_mm, image.count, image.valid,
                                  image.visible, image.highlights))


@dataclass
class WallSet:
    images: Sequence[WallImage]
    """In memory (a list), or `ReadWhenUsed` from a wall cache: iterate it, or take one wall by `image`, rather
    than keeping many."""
    floor_z: float | None
    ceiling_z: float | None
    warnings: list[str] = field(default_factory=list)
    colour_spread: dict[str, tuple[float, float]] = field(default_factory=dict)
    """Per wall: standard deviation of the plain wall colour, raw and normalised (mean over channels)."""
    gains: np.ndarray | None = None
    """(S, 3) the per-scan colour gains the walls were imaged with (`station_gains`, `store_station_gains`), kept
    with the walls so the floors take the same without reading every wall plane again; None when not known (a
    wall cache written before it kept them, a wall set made by hand)."""
    faces: list[Face] = field(init=False)
    """Each wall's record and frame, in the images' order, known without reading an image."""

    def __post_init__(self) -> None:
        self.faces = list(self.images.faces if isinstance(self.images, ReadWhenUsed)
                          else (Face.of(image) for image in self.images))

    def records(self) -> list[WallRecord]:
        return [face.record for face in self.faces]

    def image(self, wall_id: str) -> WallImage | None:
        """The wall's images (read now for a cached set), or None when the set has no such wall."""
        index = next((k for k, face in enumerate(self.faces) if face.record.id == wall_id), None)
        return None if index is None else self.images[index]

    def keep(self, budget_bytes: int) -> None:
        """Keep up to this many bytes of the images read in memory (a set read from a cache; one in memory holds
        them all anyway): the review app redraws every wall when the reviewer changes their rendering."""
        if isinstance(self.images, ReadWhenUsed):
            self.images.keep_bytes = budget_bytes

    @property
    def pixel_size_m(self) -> float:
        """The orthoimages' pixel size, metres (one set uses one; the default 5 mm for a set without walls)."""
        return self.faces[0].pixel_size_m if self.faces else OrthoParams().pixel_size_m


def build_wall_images(
    scans: list[Scan],
    world_offset: np.ndarray,
    *,
    wall_params: WallParams | None = None,
    ortho_params: OrthoParams | None = None,
    progress: Progress | None = None,
) -> WallSet:
    """Walls of the scans with their orthoimages: steps 1–4 of DESIGN.md §3.

    Args:
        scans: registered scans in the project's local frame (float32 `xyz`, metres).
        world_offset: (3,) metres, world = local + offset; the walls' records are in world coordinates.
        wall_params: segmentation (default: `WallParams()`).
        ortho_params: orthoimages and colour normalisation (default: `OrthoParams()`).
        progress: told each stage and wall, with the fraction done.

    Returns:
        One `WallImage` per wall that has enough points (the others become warnings), floor and ceiling
        heights (local metres, None when not found), warnings, and the plain-wall colour spread per wall.
    """
    wall_params = wall_params or WallParams()
    ortho_params = ortho_params or OrthoParams()
    cloud = merged_cloud(scans)  # once for both stages: a copy of every point
    segmentation = segment_walls(scans, wall_params, progress, cloud=cloud)
    return image_walls(scans, segmentation, world_offset, ortho_params, progress, cloud=cloud)


def image_walls(scans: list[Scan], segmentation: Segmentation, world_offset: np.ndarray,
                params: OrthoParams, progress: Progress | None = None, *,
                cloud: tuple[np.ndarray, np.ndarray] | None = None) -> WallSet:
    """Orthoimages, colour normalisation and openings of already segmented walls (steps 2–4); `cloud` is
    `merged_cloud(scans)` when the caller has made it."""
    xyz, station = merged_cloud(scans) if cloud is None else cloud
    rgb = np.concatenate([np.asarray(s.rgb) for s in scans]) if scans else np.zeros((0, 3), np.uint8)
    origins = np.array([np.full(3, np.nan) if s.origin is None else s.origin for s in scans])
    gains = station_gains(xyz, rgb, station, segmentation.walls, len(scans))
    loose = _off_structure(xyz, segmentation)
    clutter = rows_where(xyz, loose)  # once: every wall of no room shares it
    rooms = {room.id: room for room in segmentation.rooms}
    images = []
    for k, wall in enumerate(segmentation.walls):
        if progress is not None:
            progress.update(f"orthoimage {wall.id}", k / max(len(segmentation.walls), 1))
        stations = _seeing(wall, rooms)
        if stations is None:
            images.append(_image_wall(xyz, rgb, station, origins, gains, clutter, wall, world_offset, params,
                                      origins))
        else:
            seen = np.isin(station, stations)
            images.append(_image_wall(xyz[seen], rgb[seen], station[seen], origins, gains, xyz[loose & seen], wall,
                                      world_offset, params, _only(origins, stations)))
    if progress is not None:
        progress.update("orthoimages", 1.0)
    return collect_wall_set(images, segmentation, any_colour=not scans or any(s.has_colour for s in scans),
                            gains=gains)


def image_walls_from_store(store: TileStore, segmentation: Segmentation, params: OrthoParams,
                           progress: Progress | None = None) -> WallSet:
    """`image_walls` from a tile store, one wall's reads at a time: the same `WallSet` on the same points.

    The serial form of what a distributed run does: `store_station_gains` once, `image_wall_from_store` per
    wall (any order, any process), `collect_wall_set` over the images in the walls' order.
    """
    gains = store_station_gains(store, segmentation.walls)
    images = []
    for k, wall in enumerate(segmentation.walls):
        if progress is not None:
            progress.update(f"orthoimage {wall.id}", k / max(len(segmentation.walls), 1))
        images.append(image_wall_from_store(store, wall, segmentation, params, gains=gains))
    if progress is not None:
        progress.update("orthoimages", 1.0)
    return collect_wall_set(images, segmentation, any_colour=not store.stations or any(
        s.has_colour for s in store.stations), gains=gains)


def collect_wall_set(images: list[WallImage], segmentation: Segmentation, *, any_colour: bool,
                     gains: np.ndarray | None = None) -> WallSet:
    """The `WallSet` of every wall's image (in the walls' order): walls seen too little to recognise on are kept
    with a warning, walls with no point skipped; the plain-wall colour spread is measured where enough is seen.
    `gains` are the per-scan colour gains the images were made with, kept in the set."""
    warnings = list(segmentation.warnings)
    if not any_colour:
        warnings.append("no scan has colour: orthoimages are depth-only (grey), colour recognition finds nothing")
    kept, spread = [], {}
    for image in images:
        wall_id = image.record.id
        seen, colour_spread = assess(image)
        if not image.valid.any():
            warnings.append(f"{wall_id}: no point on the wall; skipped")
            continue
        if not seen:
            warnings.append(sparse_warning(image))
        kept.append(image)
        if colour_spread is not None:
            spread[wall_id] = colour_spread
    return WallSet(kept, segmentation.floor_z, segmentation.ceiling_z, warnings, spread, gains)


def sparse_warning(image: WallImage) -> str:
    """What to tell of a wall `assess` finds too sparse to recognise on (it is kept: it is still a wall)."""
    return (f"{image.record.id}: only {image.valid.mean():.1%} of the wall seen ({int(image.count.sum()):,} points), "
            "too little to recognise objects on")


def assess(image: WallImage) -> tuple[bool, tuple[float, float] | None]:
    """Whether a wall's image holds enough points to recognise on, and the standard deviation of its plain
    wall colour, raw and normalised (None when too little plain wall is seen)."""
    if image.valid.mean() < _MIN_VALID_SHARE:
        return False, None
    plain = plain_wall(image.rgb, image.visible, image.depth_mm)
    if plain.sum() <= 100:
        return True, None
    return True, (_plain_spread(image.rgb_raw, plain), _plain_spread(image.rgb, plain))


def _plain_spread(rgb: np.ndarray, plain: np.ndarray) -> float:
    """Standard deviation of the colour over `plain` (mean over channels), from each channel's histogram of its
    256 levels: without widening the pixels to float64 as numpy's std does, and the same in every process
    (OpenCV's meanStdDev sums in another order with more threads: a worker's spread differed in the last bit)."""
    levels = np.arange(256.0)
    spread = []
    for k in range(3):
        counts = np.bincount(rgb[..., k][plain], minlength=256)
        mean = counts @ levels / counts.sum()
        spread.append(np.sqrt(counts @ (levels - mean) ** 2 / counts.sum()))
    return float(np.mean(spread))


def store_station_gains(store: TileStore, walls: list[Wall]) -> np.ndarray:
    """(S, 3) the per-scan colour gains `image_walls` computes, from a tile store: computed once per project
    and passed to every wall's `image_wall_from_store`.

    The same points as the in-memory path (every `gain_step`-th point of the merged cloud, by `Points.index`)
    near the same planes, so the gains are equal; only tiles a wall's plane crosses are read, and only the
    chosen points are kept (~2 M at most).
    """
    step = gain_step(store.n_points)
    keys, lo, hi = store.tile_boxes()
    crossed = np.zeros(len(keys), bool)
    for wall in walls:
        depth = _corner_depths(lo, hi, wall.frame)
        reach = PLANE_BAND_M + 1e-3  # slack: the points are float32, the bounds float64
        crossed |= (depth.min(axis=1) < reach) & (depth.max(axis=1) > -reach)

    def chosen(points: Points) -> np.ndarray:
        # the step first: the planes are tested on one point in `step`, not on every point against every plane
        sampled = np.flatnonzero(points.index % np.uint64(step) == 0)
        keep = np.zeros(len(points), bool)
        keep[sampled[on_wall_planes(np.take(points.xyz, sampled, axis=0), walls)]] = True
        return keep

    samples = store.read(store.select(crossed, chosen))[0]
    return gains_from(samples.rgb, samples.station, len(store.stations))


def image_wall_from_store(store: TileStore, wall: Wall, segmentation: Segmentation, params: OrthoParams, *,
                          gains: np.ndarray) -> WallImage:
    """The `WallImage` `image_walls` makes of `wall`, reading only what the wall needs from a tile store.

    Args:
        store: the project's tile store (its offset is the world offset of the record).
        wall: one wall of `segmentation`, local frame.
        segmentation: all walls, floor and ceiling: what is structure, so not a shadow-casting thing.
        params: orthoimage parameters.
        gains: (S, 3) per-scan colour gains, from `store_station_gains` once for all walls.

    Reads the wall's band (one pixel wider on every side than the image, which `rasterise` crops) and the
    things off the structure between the wall and its scanners (`shadow_region`), tile by tile. A wall with
    almost no points is returned as it is; `collect_wall_set` keeps it with a warning, and skips a wall with none.
    """
    pixel = params.pixel_size_m
    height, width = image_shape(wall, pixel)
    frame = wall.frame
    margin = WallFrame(frame.origin - pixel * (frame.u + frame.v), frame.u, frame.v, frame.normal)
    band = store.band(margin, width=(width + 2) * pixel, height=(height + 2) * pixel,
                      behind_m=params.band_behind_m + pixel, front_m=params.band_front_m + pixel)
    origins = store.origins()
    stations = _seeing(wall, {room.id: room for room in segmentation.rooms})
    shadowing = origins if stations is None else _only(origins, stations)
    points, clutter = store.read(band, _clutter_selection(store, wall, segmentation, shadowing, params))
    if stations is not None:
        points = points.take(np.flatnonzero(np.isin(points.station, stations)))
        clutter = clutter.take(np.flatnonzero(np.isin(clutter.station, stations)))
    return _image_wall(points.xyz, points.rgb, points.station, origins, gains, clutter.xyz, wall, store.offset,
                       params, shadowing)


def _clutter_selection(store: TileStore, wall: Wall, segmentation: Segmentation, origins: np.ndarray,
                       params: OrthoParams, margin_m: float = 0.01) -> Selection:
    """The off-structure points inside the region that can shadow `wall` (`shadow_region`)."""
    boxes = [(lo - margin_m, hi + margin_m) for lo, hi in shadow_region(wall, origins, params)]
    _, tile_lo, tile_hi = store.tile_boxes()
    meets = np.zeros(len(tile_lo), bool)
    for lo, hi in boxes:
        meets |= np.all((tile_lo <= hi) & (tile_hi >= lo), axis=1)

    def loose(points: Points) -> np.ndarray:
        inside = np.zeros(len(points), bool)
        for lo, hi in boxes:
            inside |= in_box(points.xyz, lo.astype(np.float32), hi.astype(np.float32))
        inside[inside] = _off_structure(points.xyz[inside], segmentation)
        return inside

    return store.select(meets, loose)


def _corner_depths(lo: np.ndarray, hi: np.ndarray, frame: WallFrame) -> np.ndarray:
    """(T, 8) signed distances of the corners of boxes lo–hi (T, 3) from the frame's plane."""
    pick = np.array([[a, b, c] for a in (0, 1) for b in (0, 1) for c in (0, 1)], bool)
    corners = np.where(pick[None], hi[:, None], lo[:, None])
    return corners @ frame.normal - frame.normal @ frame.origin


def _off_structure(xyz: np.ndarray, segmentation: Segmentation, band_m: float = 0.02) -> np.ndarray:
    """Points on no wall, floor or ceiling: furniture and people, the things that cast shadows on walls.

    In a building every room's floor and ceiling count (a wall's plane is infinite, so one storey's walls
    also shed the other storeys' points on the same planes; they are structure all the same).
    """
    heights = {segmentation.floor_z, segmentation.ceiling_z}
    heights |= {round(h, 3) for room in segmentation.rooms for h in (room.floor_z, room.ceiling_z) if h is not None}
    loose = np.ones(len(xyz), bool)
    for height in sorted(h for h in heights if h is not None):
        loose &= np.abs(xyz[:, 2] - np.float32(height)) >= band_m
    rest = np.flatnonzero(loose)  # floors and ceilings are half the points: the planes are tested on the others
    between = np.take(xyz, rest, axis=0)
    off = np.ones(len(rest), bool)
    if not len(rest):
        return loose
    # A plane clear of the points' bounding box (a tile's, read from a store, misses most planes) sheds none.
    lo, hi = bounds(between)
    reach = band_m + 1e-3  # slack: the points' depths are float32, the box's float64
    for wall in segmentation.walls:
        corners = _corner_depths(lo[None], hi[None], wall.frame)
        if corners.min() > reach or corners.max() < -reach:
            continue
        off &= np.abs(wall.frame.depth_of(between)) >= band_m
    loose[rest] = off
    return loose


def _seeing(wall: Wall, rooms: dict) -> list[int] | None:
    """The stations that image a face: its room's (a partition's other side is another room's view), or None
    (every station) for a wall of no known room."""
    room = rooms.get(wall.room or "")
    return list(room.stations) if room is not None and room.stations else None


def _only(origins: np.ndarray, stations: list[int]) -> np.ndarray:
    """`origins` with the rows of other stations unknown (NaN): they do not see the face."""
    kept = np.full_like(origins, np.nan)
    kept[stations] = origins[stations]
    return kept


def _image_wall(xyz: np.ndarray, rgb: np.ndarray, station: np.ndarray, origins: np.ndarray, gains: np.ndarray,
                clutter: np.ndarray, wall: Wall, world_offset: np.ndarray, params: OrthoParams,
                shadowing: np.ndarray) -> WallImage:
    """`shadowing`: the origins (S, 3) that see the wall, NaN for the others (a face sees its room's stations)."""
    raster = rasterise(xyz, rgb, wall, params, station=station, gains=gains,
                       weigh=highlight_weighting(wall, origins))
    head_on = None
    if np.isfinite(origins).all() and raster.station is not None:
        head_on = head_on_map(wall, raster.station, origins, params.pixel_size_m)
    rgb_normalised, highlights = normalise(raster.balanced, raster.valid, raster.depth_mm, params, head_on)
    cover = shadows(clutter, wall, shadowing, params)
    openings = find_openings(raster.depth_mm, raster.valid, cover, wall.height, params)
    visible = raster.valid & ~opening_mask(openings, raster.valid.shape, params.pixel_size_m)
    record = wall.record(world_offset)
    record.openings = openings
    return WallImage(record, wall, raster.rgb, rgb_normalised, raster.depth_mm, raster.count, raster.valid,
                     visible, highlights, params.pixel_size_m)
