"""The project's cache of walls and orthoimages: computed once per inputs and parameters, then reused.

    cache/walls/<key>/walls.json          walls (world frames, openings), floor, ceiling, parameters, warnings,
                                          the per-scan colour gains the walls were imaged with
    cache/walls/<key>/<id>_rgb.png        normalised colour
    cache/walls/<key>/<id>_rgb_raw.png    colour as scanned
    cache/walls/<key>/<id>_depth.npy      float32 mm, + toward the room, NaN where not seen
    cache/walls/<key>/<id>_count.npy      uint16 points per pixel
    cache/walls/<key>/<id>_mask.png       255 visible wall, 128 opening, 0 not seen
    cache/walls/<key>/<id>_highlights.png 255 where a flash highlight was inpainted

The key hashes the scans (names, sizes, modification times, points), the world offset and the parameters.
`walls.json` is written last, so a folder without it is an interrupted run and is never read. A cache whose
files are not all there with the shapes and types written (edited, missing, arrays of another shape or type)
is recomputed, not trusted; a file damaged past its header (a PNG cut short) is found when its wall is read,
which names it: the images are read when they are used, one wall at a time.
A cache written before `walls.json` kept the colour gains is still read; the floors compute its gains once and
add them to its `walls.json` (`wall_gains`).
"""

from __future__ import annotations

import functools
import hashlib
import json
from pathlib import Path

import cv2
import numpy as np
import PIL.Image
from pydantic import BaseModel, ConfigDict, Field, model_validator

from pipeline import atomic
from pipeline.errors import AsisError
from pipeline.models import Metres, OrthoParams, Point, WallParams, WallRecord, read_json_model
from pipeline.project import Project
from pipeline.tiles import TileStore
from pipeline.wallimages import Face, ReadWhenUsed, WallImage, WallSet, store_station_gains
from pipeline.walls import Wall

_VISIBLE, _OPENING = 255, 128


class _LocalWall(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    origin: Point
    """Local frame (world minus the project offset), metres."""
    inliers: int = Field(ge=0)
    rms_m: float = Field(ge=0)


class WallCacheFile(BaseModel):
    """`walls.json` of a cached wall set."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    floor_z: Metres | None
    ceiling_z: Metres | None
    warnings: list[str]
    colour_spread: dict[str, tuple[float, float]]
    parameters: dict
    walls: list[WallRecord]
    local: list[_LocalWall]
    station_gains: list[tuple[float, float, float]] | None = None
    """(S, 3) the per-scan colour gains the walls were imaged with; absent in a cache written before it was kept."""

    @model_validator(mode="after")
    def _one_local_frame_per_wall(self) -> WallCacheFile:
        if len(self.walls) != len(self.local):
            raise ValueError(f"{len(self.walls)} walls but {len(self.local)} local frames")
        return self


METHOD = 4
"""Part of the cache key: walls cached by an earlier way of finding or imaging them are computed again (2: the
building's stairs, hidden corners and stairwell faces; sparse faces kept; 3: a building's plan sample up to 8 M
points)."""


def cache_key(project: Project, wall_params: WallParams, ortho_params: OrthoParams) -> str:
    scans = [s.model_dump(include={"name", "source_size", "source_mtime_ns", "points"}) for s in project.record.scans]
    aligned = {} if project.record.alignment is None else {"frame": project.record.alignment.matrix}
    text = json.dumps({"scans": scans, "offset": project.record.offset, "walls": wall_params.model_dump(),
                       "ortho": ortho_params.model_dump(), "method": METHOD, **aligned}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def cache_folder(project: Project) -> Path:
    """Where the walls of the project's current scans and parameters are (or would be) cached."""
    return project.folder / "cache" / "walls" / cache_key(project, project.record.walls, project.record.ortho)


def cached_wall_set(project: Project) -> WallSet | None:
    """The cached walls of the project's current scans and parameters, without computing anything."""
    return load_wall_set(cache_folder(project), project.offset)


def save_wall_set(folder: Path, wall_set: WallSet, wall_params: WallParams, ortho_params: OrthoParams) -> None:
    (folder / "walls.json").unlink(missing_ok=True)
    for image in wall_set.images:
        save_wall_image(folder, image)
    write_summary(folder, wall_set.records(), [face.wall for face in wall_set.faces],
                  floor_z=wall_set.floor_z, ceiling_z=wall_set.ceiling_z, warnings=wall_set.warnings,
                  colour_spread=wall_set.colour_spread, wall_params=wall_params, ortho_params=ortho_params,
                  station_gains=wall_set.gains)


def save_wall_image(folder: Path, image: WallImage) -> None:
    """One wall's images into the cache folder (a worker of a distributed run writes its walls itself)."""
    wall_id = image.record.id
    _write_png(folder / f"{wall_id}_rgb.png", cv2.cvtColor(image.rgb, cv2.COLOR_RGB2BGR))
    _write_png(folder / f"{wall_id}_rgb_raw.png", cv2.cvtColor(image.rgb_raw, cv2.COLOR_RGB2BGR))
    atomic.save_npy(folder / f"{wall_id}_depth.npy", np.where(image.valid, image.depth_mm, np.nan)
                    .astype(np.float32))
    atomic.save_npy(folder / f"{wall_id}_count.npy", image.count)
    mask = np.where(image.visible, _VISIBLE, np.where(image.valid, _OPENING, 0)).astype(np.uint8)
    _write_png(folder / f"{wall_id}_mask.png", mask)
    _write_png(folder / f"{wall_id}_highlights.png", image.highlights.astype(np.uint8) * 255)


def write_summary(folder: Path, records: list[WallRecord], walls: list[Wall], *, floor_z: float | None,
                  ceiling_z: float | None, warnings: list[str], colour_spread: dict[str, tuple[float, float]],
                  wall_params: WallParams, ortho_params: OrthoParams, station_gains: np.ndarray | None) -> None:
    """`walls.json`, written last: the images of `records` are in `folder`, so the cache is complete.
    `station_gains` (S, 3) are the per-scan colour gains the images were made with (None: not known)."""
    summary = {
        "floor_z": floor_z,
        "ceiling_z": ceiling_z,
        "warnings": warnings,
        "colour_spread": colour_spread,
        "parameters": {"walls": wall_params.model_dump(), "ortho": ortho_params.model_dump()},
        "walls": [record.model_dump() for record in records],
        "local": [{"origin": wall.origin.tolist(), "inliers": wall.inliers, "rms_m": wall.rms_m} for wall in walls],
        "station_gains": None if station_gains is None else np.asarray(station_gains, np.float32).tolist(),
    }
    atomic.write_text(folder / "walls.json", json.dumps(summary, indent=1))


def load_wall_set(folder: Path, world_offset: np.ndarray) -> WallSet | None:
    """The cached wall set, or None when absent, interrupted or unreadable (it is then recomputed).

    Its images are read when used (`ReadWhenUsed`): here only their files' headers are checked, every one there
    with the shape and type `save_wall_set` wrote. An image whose body is damaged past its header is found when
    it is read: `AsisError` naming the file.
    """
    if not (folder / "walls.json").is_file():
        return None
    try:
        summary = read_json_model(folder / "walls.json", WallCacheFile, "wall cache")
        pixel_size_m = OrthoParams.model_validate(summary.parameters["ortho"]).pixel_size_m
        faces = [_face(record, local, pixel_size_m) for record, local in zip(summary.walls, summary.local)]
        for face in faces:
            _check_headers(folder, face.record.id)
    except (AsisError, OSError, ValueError, KeyError):
        return None
    gains = None if summary.station_gains is None else np.array(summary.station_gains, np.float32).reshape(-1, 3)
    return WallSet(ReadWhenUsed(faces, functools.partial(_read_face, folder)), summary.floor_z, summary.ceiling_z,
                   summary.warnings, dict(summary.colour_spread), gains)


def wall_gains(folder: Path, wall_set: WallSet, store: TileStore) -> np.ndarray:
    """(S, 3) the per-scan colour gains the walls of the cache `folder` were imaged with: the wall set's own.

    A cache written before `walls.json` kept them has none: they are computed once as the walls computed them
    (`store_station_gains` on its walls, reading every wall plane's tiles) and added to its `walls.json`, so the
    next run reads them; the wall set takes them too.
    """
    if wall_set.gains is not None and wall_set.gains.shape == (len(store.stations), 3):
        return wall_set.gains
    gains = store_station_gains(store, [face.wall for face in wall_set.faces])
    wall_set.gains = gains
    path = folder / "walls.json"
    try:
        summary = json.loads(path.read_text())
    except (OSError, ValueError):
        return gains  # no cache (walls made in memory) or one that no longer reads: nothing to add them to
    if isinstance(summary, dict):
        summary["station_gains"] = np.asarray(gains, np.float32).tolist()
        atomic.write_text(path, json.dumps(summary, indent=1))
    return gains


def load_wall_image(folder: Path, wall_id: str) -> WallImage:
    """One wall of a cached wall set, for work on one wall in another process (`pipeline.distributed`).

    Raises `AsisError` naming the folder when the cache is absent, unreadable or has no such wall: the caller
    has just read the same cache, so this is a folder the process cannot see or a cache changed meanwhile.
    """
    path = folder / "walls.json"
    if not path.is_file():
        raise AsisError(f"{folder}: no wall cache here (no walls.json)")
    summary = read_json_model(path, WallCacheFile, "wall cache")
    for record, local in zip(summary.walls, summary.local):
        if record.id == wall_id:
            try:
                pixel_size_m = OrthoParams.model_validate(summary.parameters["ortho"]).pixel_size_m
            except (ValueError, KeyError) as error:
                raise AsisError(f"{folder}: wall cache unreadable: {error}") from None
            return _read_face(folder, _face(record, local, pixel_size_m))
    raise AsisError(f"{path}: no wall {wall_id} in the wall cache")


def _face(record: WallRecord, local: _LocalWall, pixel_size_m: float) -> Face:
    wall = Wall(np.asarray(local.origin), np.asarray(record.normal), record.width, record.height,
                local.inliers, local.rms_m, record.id, record.storey, record.room, record.thickness, record.partner,
                record.building)
    return Face(record, wall, pixel_size_m)


_COLOUR_IMAGES = ("rgb", "rgb_raw")
_GREY_IMAGES = ("mask", "highlights")


def _check_headers(folder: Path, wall_id: str) -> None:
    """ValueError unless every image of the wall is there with the shape and type `save_wall_image` writes, read
    from the files' headers alone (a PNG's size and mode, a .npy's shape and dtype)."""
    depth_shape, depth_type = _npy_header(folder / f"{wall_id}_depth.npy")
    count_shape, count_type = _npy_header(folder / f"{wall_id}_count.npy")
    sizes = {name: _png_header(folder / f"{wall_id}_{name}.png") for name in _COLOUR_IMAGES + _GREY_IMAGES}
    if (depth_type, count_type, len(depth_shape)) != (np.float32, np.uint16, 2) or count_shape != depth_shape:
        raise ValueError(f"{wall_id}: cached arrays of different shapes or types")
    rows, cols = depth_shape
    wanted = {name: ((cols, rows), "RGB") for name in _COLOUR_IMAGES} | {
        name: ((cols, rows), "L") for name in _GREY_IMAGES}
    if sizes != wanted:
        raise ValueError(f"{wall_id}: cached images of another size or mode than its depth")


def _npy_header(path: Path) -> tuple[tuple[int, ...], np.dtype]:
    with path.open("rb") as file:
        version = np.lib.format.read_magic(file)
        shape, _, dtype = (np.lib.format.read_array_header_1_0(file) if version == (1, 0)
                           else np.lib.format.read_array_header_2_0(file))
    return shape, dtype


def _png_header(path: Path) -> tuple[tuple[int, int], str]:
    try:
        with PIL.Image.open(path, formats=["PNG"]) as image:  # reads the header only
            return image.size, image.mode
    except (PIL.UnidentifiedImageError, PIL.Image.DecompressionBombError):
        raise ValueError(f"{path.name} is no PNG of a wall's size") from None


def _read_face(folder: Path, face: Face) -> WallImage:
    """The images of one face of the cache; `AsisError` naming the file when one does not read back as written."""
    try:
        return _load_image(folder, face)
    except (OSError, ValueError) as error:
        raise AsisError(f"{folder}: wall cache unreadable: {error} (`asis walls --force` recomputes it)") from None


def _load_image(folder: Path, face: Face) -> WallImage:
    """One wall's images; ValueError unless every one is there with the shape and type `save_wall_set` wrote."""
    wall_id = face.record.id
    rgb = _read_png(folder / f"{wall_id}_rgb.png", colour=True)
    rgb_raw = _read_png(folder / f"{wall_id}_rgb_raw.png", colour=True)
    depth = np.load(folder / f"{wall_id}_depth.npy", allow_pickle=False)
    count = np.load(folder / f"{wall_id}_count.npy", allow_pickle=False)
    mask = _read_png(folder / f"{wall_id}_mask.png", colour=False)
    highlights = _read_png(folder / f"{wall_id}_highlights.png", colour=False) > 0
    shape = depth.shape
    if (depth.dtype, count.dtype, depth.ndim) != (np.float32, np.uint16, 2) or not (
            rgb.shape == rgb_raw.shape == (*shape, 3) and count.shape == mask.shape == highlights.shape == shape):
        raise ValueError(f"{wall_id}: cached images of different shapes or types")
    valid = np.isfinite(depth)
    return WallImage(face.record, face.wall, rgb_raw, rgb, depth, count, valid, mask == _VISIBLE, highlights,
                     face.pixel_size_m)


def _write_png(path: Path, image: np.ndarray) -> None:
    ok, data = cv2.imencode(".png", image)
    if not ok:
        raise OSError(f"could not encode {path.name}")
    atomic.write_bytes(path, data.tobytes())


def _read_png(path: Path, *, colour: bool) -> np.ndarray:
    image = cv2.imread(str(path), cv2.IMREAD_COLOR if colour else cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise ValueError(f"{path.name} unreadable")
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB) if colour else image
