"""In-memory scans and the chunk builder every reader feeds.

Coordinates: every scan of a project shares one float64 world offset; points are kept as float32 in the local
frame (world − offset), which holds millimetre precision anywhere on Earth as long as the building itself is
smaller than a few kilometres. Readers yield chunks in the file's own coordinates (float64, any pose still to
apply); `ScanReading` applies the pose, drops non-finite and far-off points and subtracts the offset one chunk
at a time, for `whole_scan` (one in-memory `Scan`) and the tile store (`pipeline.tiles`, chunks written away)
alike.
"""

from __future__ import annotations

import functools
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np

from pipeline.errors import ScanError
from pipeline.progress import Progress

GREY = 128
"""Colour given to points of files without colour."""

OFFSET_THRESHOLD_M = 1000.0
"""An axis whose coordinates exceed this is recentred: float32 keeps < 0.1 mm steps below it."""

MAX_COORDINATE_M = 1e8
"""Coordinates beyond this (more than 15 Earth radii) are corrupt values, treated like NaN."""

FAR_M = 100_000.0
"""A point farther than this from the project's offset is an outlier or a corrupt value: float32 local
coordinates hold it only to centimetres and it would make the bounds meaningless. Dropped and counted."""

CHUNK_POINTS = 1 << 18
"""Points per chunk: small enough to stay in cache, which makes chunked reading faster than one pass."""


@dataclass
class WorldOffset:
    """The project's float64 world offset, chosen from the first chunk read unless given."""

    value: np.ndarray | None = None
    """(3,) float64 metres; world = local + value."""

    def resolve(self, columns: tuple[np.ndarray, np.ndarray, np.ndarray]) -> np.ndarray:
        if self.value is None:
            # The median, not the extremes: one corrupt or far-off point must not move the frame away from
            # the building (the points near it would then be the ones dropped as far-off).
            middle = np.array([np.floor(np.median(c)) for c in columns])
            self.value = np.where(np.abs(middle) > OFFSET_THRESHOLD_M, middle, 0.0)
        return self.value


@dataclass
class Scan:
    """One station's points in the project's local frame."""

    name: str
    """Unique within a project: the file name, with `#k` for the k-th scan of a multi-scan file."""
    path: Path
    xyz: np.ndarray
    """(N, 3) float32 metres, local frame (world − offset)."""
    rgb: np.ndarray
    """(N, 3) uint8; grey where the file has no colour."""
    has_colour: bool
    origin: np.ndarray | None
    """(3,) float64 scanner position in the local frame, when the file or poses.json gives it."""
    dropped_nonfinite: int = 0
    dropped_far: int = 0
    """Points more than `FAR_M` from the project's offset, dropped."""
    warnings: list[str] = field(default_factory=list)

    @property
    def n_points(self) -> int:
        return len(self.xyz)


class Chunk(NamedTuple):
    """A block of points as columns in the file's own frame (any float or int dtype; no copy needed)."""

    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    colour: tuple[np.ndarray, ...] | None = None
    """Red, green, blue columns already scaled to uint8, or None."""


@dataclass
class ScanSource:
    """What a reader knows of one scan before reading its points."""

    name: str
    path: Path
    expected_points: int
    has_colour: bool
    chunks: Iterator[Chunk]
    pose: np.ndarray | None = None
    """(4, 4) file frame → world, when the format carries one."""
    origin: np.ndarray | None = None
    """(3,) scanner position in world metres, when the format carries one."""
    exact_count: bool = True
    """False when `expected_points` is only an upper bound (text files without a count line)."""


@dataclass(frozen=True)
class ReadContext:
    """What an opener may need besides its file: a scratch folder and the progress to relay.

    Readers that run a native library in a child (`pipeline.contained`) spill its points into `scratch`, which
    `read_scans` removes once the file is read, whatever happened.
    """

    scratch: Path
    progress: Progress | None = None


def count_lines(path: Path, start: int = 0) -> int:
    """Non-empty lines of `path` from byte `start`, counted in blocks without decoding (text point data)."""
    count = 0
    previous = b"\n"
    with open(path, "rb") as stream:
        stream.seek(start)
        while block := stream.read(1 << 24):
            data = np.frombuffer(block, np.uint8)
            ends = data == 0x0A
            before = np.empty_like(ends)
            before[0] = previous == b"\n"
            before[1:] = ends[:-1]
            # a line counts where a byte other than \n or \r follows a newline (or the start)
            starts = before & (data != 0x0A) & (data != 0x0D)
            count += int(np.count_nonzero(starts))
            previous = block[-1:]
    return count


class Truncated(Exception):
    """Raised by a reader's chunk iterator when the file ends early; the builder words the message."""

    def __init__(self, points_read: int) -> None:
        super().__init__(points_read)
        self.points_read = points_read


def colour_to_uint8(values: np.ndarray, full_scale: float | None = None) -> np.ndarray:
    """Scale a colour channel of any type to uint8, rounding to nearest.

    `full_scale` is the channel's maximum (255, 65535, 1.0); when None it follows from the dtype, and float
    colours are taken as 0–1 when they stay within 1, else as 0–255.
    """
    if values.dtype == np.uint8 and full_scale in (None, 255, 255.0):
        return values
    if values.dtype in (np.uint8, np.uint16):
        return _lookup_table(int(full_scale or np.iinfo(values.dtype).max), values.dtype.itemsize)[values]
    if np.issubdtype(values.dtype, np.integer):
        scale = int(full_scale or np.iinfo(values.dtype).max)
        wide = values.astype(np.int64)
        return np.clip((wide * 255 + scale // 2) // scale, 0, 255).astype(np.uint8)
    if full_scale is None:
        full_scale = 1.0 if values.size == 0 or np.nanmax(values) <= 1.0 else 255.0
    scaled = values.astype(np.float32) * np.float32(255.0 / full_scale)
    return np.clip(np.rint(np.nan_to_num(scaled)), 0, 255).astype(np.uint8)


@functools.lru_cache(maxsize=8)
def _lookup_table(full_scale: int, itemsize: int) -> np.ndarray:
    """uint8 value of every 8- or 16-bit level: one gather instead of integer arithmetic per point."""
    levels = np.arange(1 << (8 * itemsize), dtype=np.int64)
    return np.clip((levels * 255 + full_scale // 2) // full_scale, 0, 255).astype(np.uint8)


def before_done(read: int, expected: int) -> float:
    """A stage's fraction short of 1: a stage is done (a "done" line) only once its checks have passed."""
    return min(read / max(expected, 1), 0.999)


class LocalChunk(NamedTuple):
    """A block of kept points in world coordinates (any pose applied) and the offset to subtract."""

    columns: tuple[np.ndarray, np.ndarray, np.ndarray]
    colour: tuple[np.ndarray, ...] | None
    offset: np.ndarray

    def __len__(self) -> int:
        return len(self.columns[0])

    def write(self, xyz: np.ndarray, rgb: np.ndarray) -> None:
        """Write the local coordinates into `xyz` (n, 3) float32 and the colours (if any) into `rgb` (n, 3)."""
        for k in range(3):
            # ufunc with out= writes the strided column in place: ~7× faster than assigning a temporary
            np.subtract(self.columns[k], self.offset[k], out=xyz[:, k], casting="same_kind")
            if self.colour is not None:
                np.copyto(rgb[:, k], self.colour[k])

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(n, 3) float32 local coordinates and (n, 3) uint8 colours (grey without colour)."""
        xyz = np.empty((len(self), 3), np.float32)
        rgb = np.full((len(self), 3), GREY, np.uint8)
        self.write(xyz, rgb)
        return xyz, rgb


class ScanReading:
    """One scan read chunk by chunk into the local frame of `offset`: the rules every consumer shares.

    The pose (the format's, then `extra_pose` from poses.json) is applied, points with NaN, infinite or
    impossible coordinates and points farther than `FAR_M` from the offset are dropped and counted, and the
    header's count is held to. `chunks()` yields only kept points; once it is exhausted, the counts,
    `warnings()` and `origin()` describe the scan. Nothing is kept between chunks, so a consumer that writes
    each chunk away (the tile store) reads a scan of any size in the memory of one chunk.
    """

    def __init__(
        self,
        source: ScanSource,
        offset: WorldOffset,
        extra_pose: np.ndarray | None = None,
        origin_override: np.ndarray | None = None,
        progress: Progress | None = None,
    ) -> None:
        self.source = source
        self._offset = offset
        self._extra_pose = extra_pose
        self._pose = _compose(extra_pose, source.pose)
        self._origin_override = origin_override
        self._progress = progress
        self.kept = self.dropped_nonfinite = self.dropped_far = 0

    def chunks(self) -> Iterator[LocalChunk]:
        """The kept points; raises `ScanError` for a file cut short, over its declared count, or empty."""
        source, pose, progress = self.source, self._pose, self._progress
        read = 0
        try:
            for chunk in source.chunks:
                read += len(chunk.x)
                if read > source.expected_points:
                    raise ScanError(
                        source.path,
                        f"holds more points than the {source.expected_points:,} its header declares",
                    )
                columns, colour = (chunk.x, chunk.y, chunk.z), chunk.colour
                # NaN compares false and infinity is beyond the limit: one comparison per axis finds both
                finite = (np.abs(chunk.x) <= MAX_COORDINATE_M) & (np.abs(chunk.y) <= MAX_COORDINATE_M) & (
                    np.abs(chunk.z) <= MAX_COORDINATE_M)
                if not finite.all():
                    self.dropped_nonfinite += int(finite.size - np.count_nonzero(finite))
                    columns = tuple(c[finite] for c in columns)
                    colour = None if colour is None else tuple(c[finite] for c in colour)
                if len(columns[0]) == 0:
                    continue
                if pose is not None and not np.array_equal(pose, np.eye(4)):
                    columns = _transform(pose, columns)
                origin = self._offset.resolve(columns)
                near = _near(columns, origin)
                if near is not None:
                    self.dropped_far += int(near.size - np.count_nonzero(near))
                    columns = tuple(c[near] for c in columns)
                    colour = None if colour is None else tuple(c[near] for c in colour)
                if len(columns[0]):
                    self.kept += len(columns[0])
                    yield LocalChunk(columns, colour, origin)
                if progress is not None:
                    progress.update(f"reading {source.name}", before_done(read, source.expected_points))
        except Truncated as end:
            raise ScanError(
                source.path,
                f"file ends after {end.points_read:,} of {source.expected_points:,} points",
            ) from None
        if source.exact_count and read < source.expected_points:
            raise ScanError(source.path, f"file ends after {read:,} of {source.expected_points:,} points")
        if self.kept == 0:
            lost = self.dropped_nonfinite + self.dropped_far
            problem = ("no points" if lost == 0 else
                       f"all {lost:,} points have NaN, infinite or far-off (over {FAR_M / 1000:g} km) coordinates")
            raise ScanError(source.path, f"empty cloud: {problem}")
        if progress is not None:
            progress.update(f"reading {source.name}", 1.0)

    def warnings(self) -> list[str]:
        warnings = []
        if self.dropped_nonfinite:
            warnings.append(f"dropped {self.dropped_nonfinite:,} points with NaN, infinite, invalid-flagged or "
                            f"impossible (beyond {MAX_COORDINATE_M / 1000:,.0f} km) coordinates")
        if self.dropped_far:
            warnings.append(f"dropped {self.dropped_far:,} points more than {FAR_M / 1000:g} km from the others")
        if not self.source.has_colour:
            warnings.append("no colour: points shown grey, colour recognition will find nothing")
        return warnings

    def origin(self) -> np.ndarray | None:
        """(3,) float64 scanner position in the local frame, when known; only once a chunk fixed the offset."""
        scanner = _scanner_origin(self.source, self._extra_pose, self._pose, self._origin_override)
        assert self._offset.value is not None
        return None if scanner is None else np.asarray(scanner, np.float64) - self._offset.value


def whole_scan(reading: ScanReading) -> Scan:
    """Every chunk of `reading` assembled into one `Scan`: arrays sized by the header, trimmed to what is kept,
    so peak memory stays near the size of the output."""
    source = reading.source
    xyz_out = np.empty((source.expected_points, 3), np.float32)
    rgb_out = np.full((source.expected_points, 3), GREY, np.uint8)
    kept = 0
    for chunk in reading.chunks():
        rows = slice(kept, kept + len(chunk))
        chunk.write(xyz_out[rows], rgb_out[rows])
        kept += len(chunk)
    return Scan(
        name=source.name,
        path=source.path,
        xyz=xyz_out[:kept] if kept < len(xyz_out) else xyz_out,
        rgb=rgb_out[:kept] if kept < len(rgb_out) else rgb_out,
        has_colour=source.has_colour,
        origin=reading.origin(),
        dropped_nonfinite=reading.dropped_nonfinite,
        dropped_far=reading.dropped_far,
        warnings=reading.warnings(),
    )


def _near(columns: tuple[np.ndarray, ...], origin: np.ndarray) -> np.ndarray | None:
    """Which points lie within `FAR_M` of `origin`, or None when all do (the common case costs two passes)."""
    if all(c.min() - o >= -FAR_M and c.max() - o <= FAR_M for c, o in zip(columns, origin, strict=True)):
        return None
    return np.logical_and.reduce([np.abs(np.asarray(c, np.float64) - o) <= FAR_M
                                  for c, o in zip(columns, origin, strict=True)])


def _scanner_origin(
    source: ScanSource,
    extra_pose: np.ndarray | None,
    pose: np.ndarray | None,
    origin_override: np.ndarray | None,
) -> np.ndarray | None:
    """World scanner position: poses.json's origin, else the format's (moved by poses.json's pose), else the
    translation of the whole pose (points given in their scanner's own frame)."""
    if origin_override is not None:
        return np.asarray(origin_override, np.float64)
    if source.origin is not None:
        if extra_pose is None:
            return source.origin
        return extra_pose[:3, :3] @ source.origin + extra_pose[:3, 3]
    if pose is not None:
        return pose[:3, 3].copy()
    return None


def _transform(
    pose: np.ndarray, columns: tuple[np.ndarray, ...]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Apply a rigid 4×4 to coordinate columns in float64, without stacking them."""
    x, y, z = (np.asarray(c, np.float64) for c in columns)
    return tuple(pose[k, 0] * x + pose[k, 1] * y + pose[k, 2] * z + pose[k, 3] for k in range(3))


def _compose(outer: np.ndarray | None, inner: np.ndarray | None) -> np.ndarray | None:
    if outer is None:
        return inner
    if inner is None:
        return outer
    return outer @ inner
