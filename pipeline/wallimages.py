"""Steps 1–4 of the method for a set of scans: walls, their orthoimages, colour normalisation, openings.

`build_wall_images` is what `asis walls` and detection call; it reports progress per stage and per wall,
and a wall that cannot be imaged (almost no points) becomes a warning, not a failure of the others.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pipeline.io import Scan
from pipeline.models import OrthoParams, WallParams, WallRecord
from pipeline.normalise import head_on_map, highlight_weighting, normalise, plain_wall, station_gains
from pipeline.openings import find_openings, opening_mask
from pipeline.ortho import rasterise, shadows
from pipeline.progress import Progress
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


@dataclass
class WallSet:
    images: list[WallImage]
    floor_z: float | None
    ceiling_z: float | None
    warnings: list[str] = field(default_factory=list)
    colour_spread: dict[str, tuple[float, float]] = field(default_factory=dict)
    """Per wall: standard deviation of the plain wall colour, raw and normalised (mean over channels)."""

    def records(self) -> list[WallRecord]:
        return [image.record for image in self.images]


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
    segmentation = segment_walls(scans, wall_params, progress)
    return image_walls(scans, segmentation, world_offset, ortho_params, progress)


def image_walls(scans: list[Scan], segmentation: Segmentation, world_offset: np.ndarray,
                params: OrthoParams, progress: Progress | None = None) -> WallSet:
    """Orthoimages, colour normalisation and openings of already segmented walls (steps 2–4)."""
    xyz, station = merged_cloud(scans)
    rgb = np.concatenate([np.asarray(s.rgb) for s in scans]) if scans else np.zeros((0, 3), np.uint8)
    origins = np.array([np.full(3, np.nan) if s.origin is None else s.origin for s in scans])
    gains = station_gains(xyz, rgb, station, segmentation.walls, len(scans))
    warnings = list(segmentation.warnings)
    if scans and not any(s.has_colour for s in scans):
        warnings.append("no scan has colour: orthoimages are depth-only (grey), colour recognition finds nothing")
    loose = _off_structure(xyz, segmentation)
    clutter = xyz[loose]
    rooms = {room.id: room for room in segmentation.rooms}
    images, spread = [], {}
    for k, wall in enumerate(segmentation.walls):
        if progress is not None:
            progress.update(f"orthoimage {wall.id}", k / max(len(segmentation.walls), 1))
        room = rooms.get(wall.room or "")
        if room is not None and room.stations:  # a face is imaged from what its room's stations saw
            seen = np.isin(station, room.stations)
            image = _image_wall(xyz[seen], rgb[seen], station[seen], origins, gains, xyz[loose & seen], wall,
                                world_offset, params, _only(origins, room.stations))
        else:
            image = _image_wall(xyz, rgb, station, origins, gains, clutter, wall, world_offset, params, origins)
        if image.valid.mean() < _MIN_VALID_SHARE:
            warnings.append(f"{wall.id}: almost no points on the wall ({int(image.count.sum()):,}); skipped")
            continue
        images.append(image)
        plain = plain_wall(image.rgb, image.visible, image.depth_mm)
        if plain.sum() > 100:
            spread[wall.id] = (float(image.rgb_raw[plain].std(axis=0).mean()),
                               float(image.rgb[plain].std(axis=0).mean()))
    if progress is not None:
        progress.update("orthoimages", 1.0)
    return WallSet(images, segmentation.floor_z, segmentation.ceiling_z, warnings, spread)


def _off_structure(xyz: np.ndarray, segmentation: Segmentation, band_m: float = 0.02) -> np.ndarray:
    """Points on no wall, floor or ceiling: furniture and people, the things that cast shadows on walls.

    In a building every room's floor and ceiling count (a wall's plane is infinite, so one storey's walls
    also shed the other storeys' points on the same planes; they are structure all the same).
    """
    loose = np.ones(len(xyz), bool)
    for wall in segmentation.walls:
        loose &= np.abs(wall.frame.depth_of(xyz)) >= band_m
    heights = {segmentation.floor_z, segmentation.ceiling_z}
    heights |= {round(h, 3) for room in segmentation.rooms for h in (room.floor_z, room.ceiling_z) if h is not None}
    for height in sorted(h for h in heights if h is not None):
        loose &= np.abs(xyz[:, 2] - np.float32(height)) >= band_m
    return loose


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
                     visible, highlights)
