"""The project's points in a spatial tile store (issue 11): read once, in chunks; each stage reads its tiles.

Scans of any size stream through `pipeline.io.stream_file` (the same pose, NaN, far-point and offset rules as
an in-memory `Scan`) into cubic tiles of `tile_m` metres of the project's local frame, keyed by integer
(i, j, k) = floor(local / tile_m). Nothing of a scan is held but a bounded buffer of points waiting to be
written, so building takes the memory of `buffer_points` (and, for the overviews at the end, of the largest
tile) whatever the project's size; a read takes what it returns plus one tile, beside a per-process cache of
decoded tiles bounded at `TILE_CACHE_BYTES` (a project's faces read overlapping tiles). Everything is
Parquet, which a distributed engine reads directly (a tile's folder is a Parquet dataset).

Layout, under `<project>/cache/tiles/`:
    build.json                       version and fingerprint of the build in progress
    scans/NNNN.json                  scan NNNN done: its tiles' counts, bounds and part files (written after them)
    files/FFFF.json                  every scan of input file FFFF done (so a resumed build need not open it)
    tiles/I_J_K/sNNNN-MMMMM.parquet  points of scan NNNN in tile (I, J, K): x y z float32, r g b uint8,
                                     station uint16, row uint32 (the point's place in its scan)
    tiles/I_J_K/overview.parquet     the tile's overview over all scans: one point per voxel
    manifest.json                    written last: offset, tile size, stations, per-tile counts, bounds, parts

An interrupted build (a crash, Ctrl-C, Cancel) leaves part files of an unfinished scan behind but no record
naming them; the next build removes them and reads that scan again, keeping the scans already done. A store
is only ever read through its manifest, so half-written parts are never read. Records and the manifest are
written atomically and durably (`pipeline.atomic`); parts and overviews are plain writes, named only once
whole (an fsync per part cost more than writing it), so after a power cut a part the disk lost reads as a
`TileStoreError` naming it rather than as wrong points.

A manifest of another format version: `TileStore.open` (what a worker handed the folder calls) refuses it with
one `TileStoreError` line; `build_store` / `project_store`, which own the folder as a cache of the scan files,
rebuild it instead. One process builds at a time (a lock file beside the folder); build before handing the
folder to workers, which only open it.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import shutil
import threading
from collections import OrderedDict
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, TypeVar

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from pipeline import atomic
from pipeline.errors import ProjectError, TileStoreError, first_line, os_cause
from pipeline.geometry import WallFrame
from pipeline.io import Scan, ScanReading, WorldOffset, stream_file
from pipeline.models import Point, read_json_model
from pipeline.progress import Progress
from pipeline.project import Project

TILES_VERSION = 1
"""Format version of the store; a manifest of another version is refused by `TileStore.open`."""

TileKey = tuple[int, int, int]
M = TypeVar("M", bound=BaseModel)

TILE_CACHE_BYTES = 384 * 2**20
"""Decoded tiles kept per process, least recently used dropped first: each face of a project reads its band and
the region that can shadow it, which overlap the other faces' (the example corridor's four walls opened 243
tiles of 62). Bounded whatever the project's size, so a worker's memory is this plus what a read returns: the
building's one-process runs peaked at 1.0–1.4 GB without it, under the 2 GB a worker may take. It holds the
corridor's whole store (266 MB decoded); a read wanting more than it holds decodes again what was dropped."""

_SCHEMA = pa.schema([("x", pa.float32()), ("y", pa.float32()), ("z", pa.float32()), ("r", pa.uint8()),
                     ("g", pa.uint8()), ("b", pa.uint8()), ("station", pa.uint16()), ("row", pa.uint32())])
_MAX_STATIONS = 1 << 16
_MAX_SCAN_POINTS = 1 << 32


class _TileEntry(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    key: tuple[int, int, int]
    count: int = Field(ge=0)
    lo: Point
    """Bounds of the points actually in the tile, local metres."""
    hi: Point
    parts: list[str]
    """Part files of the tile's folder, in station order."""
    overview: int = Field(default=0, ge=0)
    """Points of the tile's `overview.parquet` (0 in a scan's record: the overview is made at the end)."""


class StationRecord(BaseModel):
    """One scan of the store, as read."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    name: str
    path: str
    origin: Point | None
    """Scanner position, local metres."""
    points: int = Field(ge=0)
    has_colour: bool
    dropped_nonfinite: int = Field(ge=0)
    dropped_far: int = Field(ge=0)
    warnings: list[str]


class _ScanDone(BaseModel):
    """`scans/NNNN.json`: one scan written, with where its points are."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    version: int
    fingerprint: str
    offset: Point
    station: StationRecord
    tiles: list[_TileEntry]


class _FileDone(BaseModel):
    """`files/FFFF.json`: every scan of input file FFFF written; `build.json` (scans 0): the build's inputs."""

    model_config = ConfigDict(extra="forbid")

    version: int
    fingerprint: str
    scans: int = Field(ge=0)


class _Version(BaseModel):
    """What is read of a manifest before anything else: whether this code can read the rest."""

    format: str
    version: int


class TileManifest(BaseModel):
    """`manifest.json`: a complete store."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    format: Literal["asis-tiles"] = "asis-tiles"
    version: int = TILES_VERSION
    fingerprint: str
    """Hash of the inputs (files, sizes, modification times), offset and tiling: a changed input is stale."""
    offset: Point
    """World offset, metres: world = local + offset."""
    tile_m: float = Field(gt=0)
    overview_voxel_m: float = Field(gt=0)
    stations: list[StationRecord]
    tiles: list[_TileEntry]


@dataclass
class Points:
    """Points read from the store, in the order of the merged in-memory cloud (stations in turn, file order)."""

    xyz: np.ndarray
    """(N, 3) float32 metres, local frame (world − offset)."""
    rgb: np.ndarray
    """(N, 3) uint8."""
    station: np.ndarray
    """(N,) uint16 index of the scan (`TileStore.stations`)."""
    index: np.ndarray
    """(N,) uint64 place of the point in the merged cloud of all scans (`pipeline.walls.merged_cloud`)."""

    def __len__(self) -> int:
        return len(self.xyz)

    def take(self, rows: np.ndarray) -> Points:
        """The points at indices `rows` (np.take: ~10× faster than fancy indexing of (N, 3) rows here)."""
        return Points(np.take(self.xyz, rows, axis=0), np.take(self.rgb, rows, axis=0), self.station[rows],
                      self.index[rows])

    @staticmethod
    def concatenate(parts: Sequence[Points]) -> Points:
        """The parts as one, sorted into merged-cloud order (reads then do not depend on the tiling)."""
        if not parts:
            return Points(np.zeros((0, 3), np.float32), np.zeros((0, 3), np.uint8), np.zeros(0, np.uint16),
                          np.zeros(0, np.uint64))
        joined = parts[0] if len(parts) == 1 else Points(
            np.concatenate([p.xyz for p in parts]), np.concatenate([p.rgb for p in parts]),
            np.concatenate([p.station for p in parts]), np.concatenate([p.index for p in parts]))
        if len(joined) > 1 and not np.all(joined.index[1:] > joined.index[:-1]):
            joined = joined.take(np.argsort(joined.index))
        return joined


def in_box(xyz: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(N,) bool: lo ≤ xyz ≤ hi on every axis, for points (N, 3) and bounds (3,) compared in their dtypes.

    Column by column: `np.all(..., axis=1)` over an (N, 3) mask is ~7× slower, and tiles are filtered by it.
    """
    inside = (xyz[:, 0] >= lo[0]) & (xyz[:, 0] <= hi[0])
    for axis in (1, 2):
        inside &= (xyz[:, axis] >= lo[axis]) & (xyz[:, axis] <= hi[axis])
    return inside


def bounds(xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lowest and highest coordinate (3,) each of points (N ≥ 1, 3), float64; column by column, as `in_box`:
    a reduction over axis 0 of (N, 3) is ~15× slower."""
    return (np.array([xyz[:, k].min() for k in range(3)], np.float64),
            np.array([xyz[:, k].max() for k in range(3)], np.float64))


@dataclass(frozen=True)
class Selection:
    """What to read of a store: tiles, and which of their points to keep (all when `keep` is None)."""

    keys: frozenset[TileKey]
    keep: Callable[[Points], np.ndarray] | None = None
    """(n,) bool of a tile's points; it sees every point of each tile in `keys`."""


class TileCache:
    """Decoded tiles of any store, least recently used dropped first beyond `budget` bytes; thread-safe (a Dask
    worker runs tasks in threads). Its arrays are read-only: every reader shares them."""

    def __init__(self, budget: int) -> None:
        self._budget = budget
        self._tiles: OrderedDict[tuple, Points] = OrderedDict()
        self._bytes = 0
        self._lock = threading.Lock()

    def get(self, key: tuple) -> Points | None:
        with self._lock:
            points = self._tiles.get(key)
            if points is not None:
                self._tiles.move_to_end(key)
            return points

    def put(self, key: tuple, points: Points) -> None:
        size = _nbytes(points)
        if size > self._budget:
            return
        for array in (points.xyz, points.rgb, points.station, points.index):
            array.setflags(write=False)
        with self._lock:
            if key in self._tiles:
                return
            self._tiles[key] = points
            self._bytes += size
            while self._bytes > self._budget:
                _, dropped = self._tiles.popitem(last=False)
                self._bytes -= _nbytes(dropped)


def _nbytes(points: Points) -> int:
    return points.xyz.nbytes + points.rgb.nbytes + points.station.nbytes + points.index.nbytes


_CACHE = TileCache(TILE_CACHE_BYTES)


class TileStore:
    """A complete store, read through its manifest; `tiles_read` counts the tiles its reads took (each read takes
    a tile once), `tiles_opened` those of them decoded from disk rather than found in the process's tile cache."""

    def __init__(self, folder: Path, manifest: TileManifest) -> None:
        self.folder = Path(folder)
        self.manifest = manifest
        self.tiles_read = 0
        self.tiles_opened = 0
        self._tiles = {entry.key: entry for entry in manifest.tiles}
        counts = np.array([s.points for s in manifest.stations], np.uint64)
        self._base = np.concatenate([np.zeros(1, np.uint64), np.cumsum(counts, dtype=np.uint64)[:-1]])
        self._keys = np.array([entry.key for entry in manifest.tiles], np.int64).reshape(-1, 3)
        self._lo = np.array([entry.lo for entry in manifest.tiles], np.float64).reshape(-1, 3)
        self._hi = np.array([entry.hi for entry in manifest.tiles], np.float64).reshape(-1, 3)

    @classmethod
    def open(cls, folder: Path) -> TileStore:
        """The store in `folder`; `TileStoreError` when it has no manifest or one of another format version."""
        path = Path(folder) / "manifest.json"
        if not path.is_file():
            raise TileStoreError(path, "no tile store here (no manifest: never built, or the build was interrupted)")
        head = read_json_model(path, _Version, "tile store manifest", refuse=TileStoreError)
        if head.format != "asis-tiles" or head.version != TILES_VERSION:
            raise TileStoreError(path, f"a tile store of format {head.format!r} version {head.version}; this asis "
                                       f"reads version {TILES_VERSION}: delete {Path(folder)} and it is rebuilt")
        return cls(Path(folder), read_json_model(path, TileManifest, "tile store manifest", refuse=TileStoreError))

    @property
    def offset(self) -> np.ndarray:
        """(3,) float64 metres: world = local + offset."""
        return np.asarray(self.manifest.offset, np.float64)

    @property
    def tile_m(self) -> float:
        return self.manifest.tile_m

    @property
    def stations(self) -> list[StationRecord]:
        return self.manifest.stations

    @property
    def n_points(self) -> int:
        return sum(s.points for s in self.manifest.stations)

    def origins(self) -> np.ndarray:
        """(S, 3) float64 scanner positions, local frame, NaN where unknown (as `pipeline.wallimages` takes them)."""
        return np.array([np.full(3, np.nan) if s.origin is None else s.origin for s in self.stations],
                        np.float64).reshape(-1, 3)

    def tile_boxes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every tile: keys (T, 3) int64 and the bounds of its points, lo and hi (T, 3) local metres."""
        return self._keys, self._lo, self._hi

    def select(self, meets: np.ndarray, keep: Callable[[Points], np.ndarray] | None = None) -> Selection:
        """The tiles where `meets` (T,) bool (over `tile_boxes()`) is true, and `keep` of their points."""
        return Selection(frozenset((int(i), int(j), int(k)) for i, j, k in self._keys[meets]), keep)

    def box(self, lo: np.ndarray, hi: np.ndarray) -> Selection:
        """Points with lo ≤ xyz ≤ hi (local metres, (3,) each), from the tiles whose points meet the box."""
        lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)  # compared exactly, not rounded to float32
        meets = np.all((self._lo <= hi) & (self._hi >= lo), axis=1)
        return self.select(meets, lambda p: in_box(p.xyz, lo, hi))

    def band(self, frame: WallFrame, *, width: float, height: float, behind_m: float, front_m: float
             ) -> Selection:
        """The band around a wall's plane: points with 0 ≤ s ≤ width, 0 ≤ t ≤ height, −behind_m < depth < front_m.

        Args:
            frame: the wall's frame in the store's local frame (`Wall.frame`; a world frame is
                `frame.translated(-store.offset)`).
            width, height: the wall's extent along `u` and `v`, metres.
            behind_m, front_m: how far behind and in front of the plane points are kept, metres.

        Only tiles that meet the band's oriented box are read. Depth is computed as `pipeline.ortho` does
        (float32 `WallFrame.depth_of`), so a band holds every point an orthoimage of the same band uses.
        """
        ranges = np.array([[0.0, width], [0.0, height], [-behind_m, front_m]])

        def keep(points: Points) -> np.ndarray:
            depth = frame.depth_of(points.xyz)
            near = np.flatnonzero((depth > -np.float32(behind_m)) & (depth < np.float32(front_m)))
            s, t, _ = frame.to_wall(np.take(points.xyz, near, axis=0))
            inside = (s >= 0) & (s <= np.float32(width)) & (t >= 0) & (t <= np.float32(height))
            mask = np.zeros(len(points), bool)
            mask[near[inside]] = True
            return mask

        return self.select(_boxes_meet_band(self._lo, self._hi, frame, ranges), keep)

    def read(self, *selections: Selection, overview: bool = False, cached: bool = True) -> list[Points]:
        """The points of each selection (from the tiles' overviews with `overview`), in merged-cloud order.

        A tile several selections want is read once; each tile is filtered as soon as it is read, so memory is
        what is returned plus one tile (and the process's tile cache, which takes the tiles decoded unless not
        `cached`: for a large read whose tiles will not be read again soon, which would only push out others).
        """
        parts: list[list[Points]] = [[] for _ in selections]
        for key in sorted(frozenset().union(*(selection.keys for selection in selections))):
            points = self._read_tile(self._tiles[key], overview, cached)
            for wanted, selection in zip(parts, selections, strict=True):
                if key in selection.keys:
                    keep = selection.keep
                    wanted.append(points if keep is None else points.take(np.flatnonzero(keep(points))))
        return [Points.concatenate(wanted) for wanted in parts]

    def read_box(self, lo: np.ndarray, hi: np.ndarray, *, cached: bool = True) -> Points:
        """`read(box(lo, hi))`: points with lo ≤ xyz ≤ hi (local metres)."""
        return self.read(self.box(lo, hi), cached=cached)[0]

    def read_band(self, frame: WallFrame, *, width: float, height: float, behind_m: float, front_m: float
                  ) -> Points:
        """`read(band(...))`: a wall's band (see `band`)."""
        return self.read(self.band(frame, width=width, height=height, behind_m=behind_m, front_m=front_m))[0]

    def as_scans(self, points: Points) -> list[Scan]:
        """`points` read from this store as one `Scan` per station (empty where a station has none there), the
        input of the in-memory stages: `segment_walls(store.as_scans(store.read_box(lo, hi)))` segments one
        storey or room in the memory of its points, with station indices and scanner origins as in the project.
        """
        bounds = np.searchsorted(points.station, np.arange(len(self.stations) + 1))
        scans = []
        for k, station in enumerate(self.stations):
            rows = slice(int(bounds[k]), int(bounds[k + 1]))
            scans.append(Scan(name=station.name, path=Path(station.path), xyz=points.xyz[rows], rgb=points.rgb[rows],
                              has_colour=station.has_colour,
                              origin=None if station.origin is None else np.asarray(station.origin, np.float64),
                              dropped_nonfinite=station.dropped_nonfinite, dropped_far=station.dropped_far,
                              warnings=list(station.warnings)))
        return scans

    def sample(self, max_points: int, *, seed: int = 0) -> Points:
        """At most `max_points` points spread evenly over the project's surfaces, not by scan density.

        Drawn from the overviews (one random point per `overview_voxel_m` voxel of each tile), so it reads
        a small fraction of the store: a wall 20 m from a scanner is as well represented as the floor at its
        feet. Deterministic for a seed.
        """
        overview = self.read(self.select(np.ones(len(self._keys), bool)), overview=True)[0]
        if len(overview) <= max_points:
            return overview
        chosen = np.random.default_rng(seed).choice(len(overview), size=max_points, replace=False)
        return overview.take(np.sort(chosen))

    def _read_tile(self, entry: _TileEntry, overview: bool, cached: bool = True) -> Points:
        self.tiles_read += 1
        key = (str(self.folder.resolve()), self.manifest.fingerprint, entry.key, tuple(entry.parts), overview)
        points = _CACHE.get(key)
        if points is None:
            points = self._decode_tile(entry, overview)
            if cached:
                _CACHE.put(key, points)
        return points

    def _decode_tile(self, entry: _TileEntry, overview: bool) -> Points:
        self.tiles_opened += 1
        folder = self.folder / "tiles" / _tile_name(entry.key)
        names = ["overview.parquet"] if overview else entry.parts
        expected = entry.overview if overview else entry.count
        tables = [_read_part(folder / name) for name in names]
        table = pa.concat_tables(tables) if len(tables) != 1 else tables[0]
        if table.num_rows != expected:
            raise TileStoreError(folder, f"holds {table.num_rows:,} points where the manifest says {expected:,}: "
                                         f"the store is damaged; delete {self.folder} and it is rebuilt")
        columns = {name: table.column(name).to_numpy() for name in _SCHEMA.names}
        station = columns["station"]
        if len(station) and int(station.max()) >= len(self.stations):
            raise TileStoreError(folder, "names a scan the manifest does not have: the store is damaged")
        xyz = np.column_stack([columns["x"], columns["y"], columns["z"]])
        rgb = np.column_stack([columns["r"], columns["g"], columns["b"]])
        index = self._base[station] + columns["row"].astype(np.uint64)
        return Points(xyz, rgb, station, index)


def build_store(
    folder: Path,
    files: Sequence[Path],
    *,
    offset: np.ndarray | None = None,
    frame: np.ndarray | None = None,
    tile_m: float = 2.0,
    overview_voxel_m: float = 0.05,
    buffer_points: int = 1 << 22,
    progress: Progress | None = None,
    scratch: Path | None = None,
) -> TileStore:
    """The tile store of `files` in `folder`: opened when complete and current, else built or continued.

    Args:
        folder: the store's folder (a project's is `cache/tiles`); a store of other inputs or another
            format version in it is removed and rebuilt.
        files: scan files (any format `pipeline.io` reads); stations are their scans in order.
        offset: (3,) world offset, metres; None chooses it from the first points, as `read_scans` does.
        frame: 4 × 4 rigid transform applied to every scan after its own registration (a project's alignment
            to its design); part of the fingerprint, so aligning rebuilds the store.
        tile_m: edge of the cubic tiles, metres (0.5–100).
        overview_voxel_m: voxel of the overviews `TileStore.sample` draws from, metres (0.005 to tile_m).
        buffer_points: points held before the largest tiles are written out: the build's memory bound
            (~20 bytes a point, plus one reader chunk).
        progress: reading progress per scan, and Cancel (which leaves the store to be continued).
        scratch: where contained readers spill (see `read_scans`).

    Raises `ScanError` for a file that cannot be read (the scans before it stay done), `WriteError` when
    the store cannot be written.
    """
    if not 0.5 <= tile_m <= 100 or not 0.005 <= overview_voxel_m <= tile_m or buffer_points < 1:
        raise ValueError(f"tile_m {tile_m} must be in [0.5, 100], overview_voxel_m {overview_voxel_m} in "
                         f"[0.005, tile_m], buffer_points ≥ 1")
    folder, files = Path(folder), [Path(f) for f in files]
    fingerprint = _fingerprint(files, offset, frame, tile_m, overview_voxel_m)
    current = _current_store(folder, fingerprint)
    if current is not None:
        return current
    with _building(folder):
        current = _current_store(folder, fingerprint)  # another process may have built it while we waited
        if current is not None:
            return current
        layout = _Layout(folder, tile_m, overview_voxel_m, buffer_points)
        return _build(layout, files, fingerprint, offset, frame, progress, scratch)


def _build(layout: _Layout, files: list[Path], fingerprint: str, offset: np.ndarray | None,
           frame: np.ndarray | None, progress: Progress | None, scratch: Path | None) -> TileStore:
    """Build the store, or continue an interrupted build of the same inputs; the caller holds the lock."""
    folder = layout.folder
    resumed = _start_build(folder, fingerprint)
    done = _scans_done(folder, fingerprint)
    world = WorldOffset(None if offset is None else np.asarray(offset, np.float64))
    if world.value is None and done:
        world.value = np.asarray(next(iter(done.values())).offset, np.float64)
    base = 0
    for number, path in enumerate(files):
        marker = folder / "files" / f"{number:04d}.json"
        finished = _read_record(marker, _FileDone, fingerprint)
        if finished is not None:
            base += finished.scans
            continue
        writer = _Writer(layout, base, done, world, fingerprint, resumed)
        scans = stream_file(path, writer, offset=world, frame=frame, progress=progress, scratch=scratch)
        base += len(scans)
        atomic.write_text(marker, _FileDone(version=TILES_VERSION, fingerprint=fingerprint, scans=len(scans))
                          .model_dump_json())
    records = [_read_record(folder / "scans" / f"{k:04d}.json", _ScanDone, fingerprint) for k in range(base)]
    assert all(r is not None for r in records), "every scan of every finished file has its record"
    assert world.value is not None or not records
    return _finish(folder, fingerprint, world.value if world.value is not None else np.zeros(3),
                   [r for r in records if r is not None], layout, progress)


def project_store(project: Project, progress: Progress | None = None) -> TileStore:
    """The tile store of a project's scans (`cache/tiles`), built or continued when missing or stale.

    Stations are the project's scans in `project.json` order, so `Points.station` indexes `project.record.scans`
    as `pipeline.walls.merged_cloud` does. A project whose files no longer hold the scans it lists is a
    `ProjectError`.
    """
    files = list(dict.fromkeys(project.scan_path(record) for record in project.record.scans))
    store = build_store(project.folder / "cache" / "tiles", files, offset=project.offset, frame=project.frame,
                        progress=progress)
    names = [s.name for s in store.stations]
    expected = [record.name for record in project.record.scans]
    if names != expected:
        raise ProjectError(f"the scan files now hold scans {', '.join(names)} where project.json lists "
                           f"{', '.join(expected)}")
    return store


# --- building ------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class _Layout:
    folder: Path
    tile_m: float
    voxel_m: float
    buffer_points: int


class _Writer:
    """Writes each scan `stream_file` hands it into tiles, then its record; scans already done are skipped."""

    def __init__(self, layout: _Layout, base: int, done: dict[int, _ScanDone], world: WorldOffset,
                 fingerprint: str, resumed: bool) -> None:
        self._layout, self._base, self._done, self._world = layout, base, done, world
        self._fingerprint, self._resumed = fingerprint, resumed
        self._in_file = 0

    def __call__(self, reading: ScanReading) -> None:
        station = self._base + self._in_file
        self._in_file += 1
        if station >= _MAX_STATIONS:
            raise TileStoreError(self._layout.folder, f"more than {_MAX_STATIONS:,} scans: the store numbers them in "
                                                      "16 bits")
        previous = self._done.get(station)
        if previous is not None and previous.station.name == reading.source.name:
            return
        if self._resumed:
            _remove_parts(self._layout.folder, station)
        tiles = _ScanTiles(self._layout, station)
        for chunk in reading.chunks():
            if tiles.rows + len(chunk) > _MAX_SCAN_POINTS:
                raise TileStoreError(self._layout.folder, f"{reading.source.name}: more than 2³² points in one scan")
            tiles.add(*chunk.arrays())
        entries = tiles.close()
        origin = reading.origin()
        assert self._world.value is not None
        record = _ScanDone(
            version=TILES_VERSION,
            fingerprint=self._fingerprint,
            offset=_point(self._world.value),
            station=StationRecord(
                name=reading.source.name,
                path=os.fspath(reading.source.path),
                origin=None if origin is None else _point(origin),
                points=reading.kept,
                has_colour=reading.source.has_colour,
                dropped_nonfinite=reading.dropped_nonfinite,
                dropped_far=reading.dropped_far,
                warnings=reading.warnings(),
            ),
            tiles=entries,
        )
        atomic.write_text(self._layout.folder / "scans" / f"{station:04d}.json", record.model_dump_json())


class _ScanTiles:
    """One scan's points grouped by tile and held until `buffer_points` are waiting, then the largest written.

    Each write is a part file (~3 ms of fixed cost each, so parts should be large: a larger buffer gives fewer).
    """

    def __init__(self, layout: _Layout, station: int) -> None:
        self._layout, self._station = layout, station
        self._buffers: dict[TileKey, list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = {}
        self._waiting: dict[TileKey, int] = {}
        self._total = 0
        self._entries: dict[TileKey, _TileEntry] = {}
        self._parts = 0
        self.rows = 0

    def add(self, xyz: np.ndarray, rgb: np.ndarray) -> None:
        ijk = np.floor(xyz / np.float32(self._layout.tile_m)).astype(np.int64)
        low = ijk.min(axis=0)
        span = ijk.max(axis=0) - low + 1
        ijk -= low
        cell = (ijk[:, 0] * span[1] + ijk[:, 1]) * span[2] + ijk[:, 2]
        if span.prod() <= 1 << 16:
            cell = cell.astype(np.uint16)  # a chunk spans few tiles: numpy's stable sort is a radix sort then
        order = np.argsort(cell, kind="stable")  # stable: each tile's points keep their order in the scan
        sorted_cell = cell[order]
        starts = np.flatnonzero(np.r_[True, sorted_cell[1:] != sorted_cell[:-1]])
        xyz, rgb = np.take(xyz, order, axis=0), np.take(rgb, order, axis=0)
        rows = (np.arange(len(order), dtype=np.uint32) + np.uint32(self.rows))[order]
        self.rows += len(order)
        for begin, end in zip(starts.tolist(), [*starts[1:].tolist(), len(order)], strict=True):
            i, rest = divmod(int(sorted_cell[begin]), int(span[1] * span[2]))
            j, k = divmod(rest, int(span[2]))
            tile = (i + int(low[0]), j + int(low[1]), k + int(low[2]))
            # copies, not views: a view of a few points would keep the whole chunk alive until its tile is written
            piece = (xyz[begin:end].copy(), rgb[begin:end].copy(), rows[begin:end].copy())
            self._buffers.setdefault(tile, []).append(piece)
            self._waiting[tile] = self._waiting.get(tile, 0) + end - begin
        self._total += len(order)
        if self._total > self._layout.buffer_points:
            for tile in sorted(self._waiting, key=self._waiting.__getitem__, reverse=True):
                self._flush(tile)
                if self._total <= self._layout.buffer_points // 2:
                    break

    def close(self) -> list[_TileEntry]:
        for tile in list(self._waiting):
            self._flush(tile)
        return [self._entries[tile] for tile in sorted(self._entries)]

    def _flush(self, tile: TileKey) -> None:
        pieces = self._buffers.pop(tile)
        self._total -= self._waiting.pop(tile)
        xyz = np.concatenate([p[0] for p in pieces])
        rgb = np.concatenate([p[1] for p in pieces])
        rows = np.concatenate([p[2] for p in pieces])
        name = f"s{self._station:04d}-{self._parts:05d}.parquet"
        self._parts += 1
        _write_part(self._layout.folder / "tiles" / _tile_name(tile) / name, xyz, rgb,
                    np.full(len(xyz), self._station, np.uint16), rows)
        lo, hi = xyz.min(axis=0).astype(np.float64), xyz.max(axis=0).astype(np.float64)
        entry = self._entries.get(tile)
        if entry is not None:
            lo, hi = np.minimum(lo, entry.lo), np.maximum(hi, entry.hi)
        self._entries[tile] = _TileEntry(key=tile, count=len(xyz) + (0 if entry is None else entry.count),
                                         lo=_point(lo), hi=_point(hi),
                                         parts=[*([] if entry is None else entry.parts), name])


def _finish(folder: Path, fingerprint: str, offset: np.ndarray, records: list[_ScanDone], layout: _Layout,
            progress: Progress | None) -> TileStore:
    """Each tile's overview over all scans, then the manifest: the store is complete once that is written.

    A tile is read whole here, once: the one moment the build holds more than its buffer (the largest tile).
    """
    by_tile: dict[TileKey, list[_TileEntry]] = {}
    for record in records:
        for entry in record.tiles:
            by_tile.setdefault(entry.key, []).append(entry)
    tiles = []
    for n, (key, entries) in enumerate(sorted(by_tile.items())):
        if progress is not None:
            progress.update("tile overviews", n / len(by_tile))
        tile_folder = folder / "tiles" / _tile_name(key)
        parts = [part for entry in entries for part in entry.parts]
        points = pa.concat_tables([_read_part(tile_folder / part) for part in parts])
        xyz = np.column_stack([points.column(c).to_numpy() for c in "xyz"])
        corner = np.asarray(key, np.float64) * layout.tile_m
        thin = _one_per_voxel(xyz, corner, layout, seed=key)
        _write_table(tile_folder / "overview.parquet", points.take(pa.array(thin)))
        lo = np.min([entry.lo for entry in entries], axis=0)
        hi = np.max([entry.hi for entry in entries], axis=0)
        tiles.append(_TileEntry(key=key, count=points.num_rows, lo=_point(lo), hi=_point(hi), parts=parts,
                                overview=len(thin)))
    manifest = TileManifest(fingerprint=fingerprint, offset=_point(offset), tile_m=layout.tile_m,
                            overview_voxel_m=layout.voxel_m, stations=[r.station for r in records], tiles=tiles)
    atomic.write_text(folder / "manifest.json", manifest.model_dump_json())
    if progress is not None:
        progress.update("tile overviews", 1.0)
    return TileStore(folder, manifest)


def _one_per_voxel(xyz: np.ndarray, corner: np.ndarray, layout: _Layout, seed: Iterable[int]) -> np.ndarray:
    """Ascending indices of one random point per `voxel_m` voxel of the tile whose low corner is `corner`."""
    cells = int(np.ceil(layout.tile_m / layout.voxel_m))
    voxel = np.clip(np.floor((xyz - corner.astype(np.float32)) / np.float32(layout.voxel_m)), 0, cells - 1)
    voxel = voxel.astype(np.int64)
    code = (voxel[:, 0] * cells + voxel[:, 1]) * cells + voxel[:, 2]
    shuffled = np.random.default_rng([abs(int(s)) for s in seed]).permutation(len(code))
    keys = code[shuffled]
    if cells**3 <= 1 << 16:
        keys = keys.astype(np.uint16)  # 2 m tiles of 5 cm voxels: a radix sort, 5× faster than np.unique's
    order = np.argsort(keys, kind="stable")
    ordered = keys[order]
    first = order[np.r_[True, ordered[1:] != ordered[:-1]]]  # the first of each voxel in the shuffled order
    return np.sort(shuffled[first])


def _write_part(path: Path, xyz: np.ndarray, rgb: np.ndarray, station: np.ndarray, rows: np.ndarray) -> None:
    """One part file, written in place: no record names it until it is whole (see the module docstring)."""
    columns = [np.ascontiguousarray(xyz[:, k]) for k in range(3)] + [np.ascontiguousarray(rgb[:, k])
                                                                     for k in range(3)]
    path.parent.mkdir(parents=True, exist_ok=True)
    _write_table(path, pa.Table.from_arrays([pa.array(c) for c in [*columns, station, rows]], schema=_SCHEMA))


def _write_table(path: Path, table: pa.Table) -> None:
    """Uncompressed (float coordinates hardly compress; 2× faster to write), dictionary-encoded small integers
    (Parquet stores uint8 as 32-bit otherwise), statistics on coordinates (for an engine's filters)."""
    try:
        pq.write_table(table, path, compression="none", use_dictionary=["r", "g", "b", "station"],
                       write_statistics=["x", "y", "z"])
    except OSError as error:
        raise atomic.WriteError(path, error) from None


def _read_part(path: Path) -> pa.Table:
    try:
        with pq.ParquetFile(path) as part:  # 4× less overhead than pq.read_table on small files
            table = part.read()
    except FileNotFoundError:
        raise TileStoreError(path, "tile file missing: the store is damaged; delete the tile store and it is "
                                   "rebuilt") from None
    except (pa.ArrowException, OSError) as error:
        raise TileStoreError(path, f"corrupt tile file ({first_line(error)}); delete the tile store and it is "
                                   "rebuilt") from None
    if not table.schema.equals(_SCHEMA, check_metadata=False):
        raise TileStoreError(path, f"a tile file of other columns ({', '.join(table.schema.names)}); delete the "
                                   "tile store and it is rebuilt")
    return table


@contextmanager
def _building(folder: Path) -> Iterator[None]:
    """Hold the store's build lock (a file beside it): two processes building one store would remove each
    other's parts; the second waits, then finds the store built."""
    lock = folder.parent / f".{folder.name}.lock"
    try:
        folder.parent.mkdir(parents=True, exist_ok=True)
        stream = open(lock, "a+b")  # noqa: SIM115 - closed below, after the lock is released
    except OSError as error:
        raise atomic.WriteError(lock, error) from None
    with stream:
        fcntl.flock(stream, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(stream, fcntl.LOCK_UN)


def _current_store(folder: Path, fingerprint: str) -> TileStore | None:
    """The complete store in `folder` when it is of this version and these inputs; anything else is stale."""
    try:
        store = TileStore.open(folder)
    except TileStoreError:
        return None
    return store if store.manifest.fingerprint == fingerprint else None


def _start_build(folder: Path, fingerprint: str) -> bool:
    """Keep the scans done by an interrupted build of the same inputs (True) or clear everything (False)."""
    marker = folder / "build.json"
    if _read_record(marker, _FileDone, fingerprint) is not None:
        (folder / "manifest.json").unlink(missing_ok=True)
        return True
    try:
        if folder.exists():
            shutil.rmtree(folder)
    except OSError as error:
        raise TileStoreError(folder, f"cannot clear the stale tile store: {os_cause(error)}") from None
    atomic.write_text(marker, _FileDone(version=TILES_VERSION, fingerprint=fingerprint, scans=0).model_dump_json())
    return False


def _scans_done(folder: Path, fingerprint: str) -> dict[int, _ScanDone]:
    done = {}
    for path in sorted((folder / "scans").glob("*.json")):
        record = _read_record(path, _ScanDone, fingerprint)
        if record is not None and path.stem.isdigit():
            done[int(path.stem)] = record
    return done


def _read_record(path: Path, model: type[M], fingerprint: str) -> M | None:
    """A build record of this version and these inputs, or None (missing, damaged or stale: redo that work)."""
    if not path.is_file():
        return None
    try:
        record = model.model_validate_json(path.read_bytes())
    except (OSError, ValidationError, ValueError):
        return None
    if getattr(record, "version", None) != TILES_VERSION or getattr(record, "fingerprint", None) != fingerprint:
        return None
    return record


def _remove_parts(folder: Path, station: int) -> None:
    """Part files an interrupted build of `station` left (no record names them)."""
    for part in (folder / "tiles").glob(f"*/s{station:04d}-*.parquet"):
        part.unlink(missing_ok=True)


def _fingerprint(files: Sequence[Path], offset: np.ndarray | None, frame: np.ndarray | None, tile_m: float,
                 voxel_m: float) -> str:
    sources: list[tuple[str, int | None, int | None]] = []
    for path in files:
        try:
            status = path.stat()
        except OSError:
            sources.append((os.fspath(path), None, None))  # the read says what is wrong with it
            continue
        sources.append((os.fspath(path.resolve()), status.st_size, status.st_mtime_ns))
    text = json.dumps({"version": TILES_VERSION, "files": sources, "tile_m": tile_m, "voxel_m": voxel_m,
                       "offset": None if offset is None else [float(v) for v in offset],
                       **({} if frame is None else {"frame": np.asarray(frame, float).round(12).tolist()})})
    return hashlib.sha256(text.encode()).hexdigest()[:16]


# --- geometry --------------------------------------------------------------------------------------------------

def _boxes_meet_band(lo: np.ndarray, hi: np.ndarray, frame: WallFrame, ranges: np.ndarray) -> np.ndarray:
    """(T,) whether each box lo–hi (T, 3) meets the oriented box `ranges` (3, 2) of s, t, depth in `frame`.

    Separating axes: the world axes and the frame's; the nine edge cross products are left out, which can only
    keep a box that does not meet the band (read, then filtered), never drop one that does.
    """
    axes = frame.rotation  # columns u, v, normal
    corners = np.array([[a, b, c] for a in ranges[0] for b in ranges[1] for c in ranges[2]])
    band = frame.origin + corners @ axes.T
    meets = np.all((lo <= band.max(axis=0)) & (hi >= band.min(axis=0)), axis=1)
    centre, half = (lo + hi) / 2, (hi - lo) / 2
    for k in range(3):
        axis = axes[:, k]
        middle = (centre - frame.origin) @ axis
        reach = half @ np.abs(axis)
        meets &= (middle + reach >= ranges[k, 0]) & (middle - reach <= ranges[k, 1])
    return meets


def _tile_name(key: Sequence[int]) -> str:
    return "_".join(str(int(k)) for k in key)


def _point(values: np.ndarray | Sequence[float]) -> tuple[float, float, float]:
    x, y, z = (float(v) for v in values)
    return x, y, z

