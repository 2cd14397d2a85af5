"""Project folders: `project.json`, a cache of the scans in the local frame, and (later) walls and reviews.

Layout:
    project.json            ProjectFile (scans, world offset, library)
    cache/scans/NNN.xyz.npy float32 local coordinates of scan NNN
    cache/scans/NNN.rgb.npy uint8 colours of scan NNN

Scans are read once at `asis init` and cached as .npy (memory-mapped on load), so serving and detection do
not parse the source formats again; a changed source file is re-read.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydantic import ValidationError
from pydantic_core import PydanticSerializationError

from pipeline import atomic
from pipeline.errors import ProjectError, ScanError, describe
from pipeline.io import Scan, ScanReading, WorldOffset, nothing_read, read_scans, stream_file, whole_scan
from pipeline.models import ProjectFile, ScanRecord, read_json_model
from pipeline.progress import Progress

PROJECT_FILE = "project.json"


@dataclass
class Project:
    folder: Path
    record: ProjectFile

    @property
    def offset(self) -> np.ndarray:
        return np.asarray(self.record.offset, np.float64)

    @property
    def frame(self) -> np.ndarray | None:
        """4 × 4 scans → design transform once `asis align` stored one (`pipeline.bim.align`), else None."""
        return None if self.record.alignment is None else np.asarray(self.record.alignment.matrix, np.float64)

    @property
    def library_folder(self) -> Path | None:
        return None if self.record.library is None else self.folder / self.record.library

    def scan_path(self, record: ScanRecord) -> Path:
        return self.folder / record.path

    def load_scans(self, progress: Progress | None = None) -> list[Scan]:
        """The project's scans in its local frame, from the cache (re-read from source when stale)."""
        scans = []
        for k, record in enumerate(self.record.scans):
            if progress is not None:
                progress.update("loading scans", k / len(self.record.scans))
            scans.append(self._load_cached(k, record) or self._recache(k, record))
        return scans

    def _load_cached(self, k: int, record: ScanRecord) -> Scan | None:
        xyz_path, rgb_path = _cache_paths(self.folder, k)
        source = self.scan_path(record)
        if not (xyz_path.is_file() and rgb_path.is_file() and source.is_file()):
            return None
        stat = source.stat()
        if (stat.st_size, stat.st_mtime_ns) != (record.source_size, record.source_mtime_ns):
            return None
        try:
            xyz = np.load(xyz_path, mmap_mode="r")
            rgb = np.load(rgb_path, mmap_mode="r")
        except (ValueError, OSError):
            return None
        if (xyz.shape, rgb.shape, xyz.dtype, rgb.dtype) != ((record.points, 3), (record.points, 3),
                                                            np.dtype(np.float32), np.dtype(np.uint8)):
            return None
        return _scan_from_record(record, source, xyz, rgb, self.offset)

    def _recache(self, k: int, record: ScanRecord) -> Scan:
        source = self.scan_path(record)
        if not source.is_file():
            raise ProjectError(f"{PROJECT_FILE}: scan {record.name!r} refers to {source}, which does not exist")
        read = read_scans([source], offset=self.offset, frame=self.frame)
        scan = next((s for s in read.scans if s.name == record.name), None)
        if scan is None:
            raise ProjectError(f"{source.name}: no longer holds scan {record.name!r}")
        _write_cache(_cache_paths(self.folder, k), scan)
        return scan


def create_project(
    folder: Path,
    scan_paths: Sequence[Path],
    *,
    library: Path | None = None,
    skip_bad: bool = False,
    progress: Progress | None = None,
) -> tuple[Project, list[ScanError]]:
    """Read the scans, cache them and write `project.json`; an existing project is refused, not merged.

    Args:
        folder: the project folder, created when missing (an existing project in it is refused).
        scan_paths: scan files (any format `pipeline.io` reads); their names must be UTF-8.
        library: an object library folder (DESIGN.md §4.3), or None for the bundled one.
        skip_bad: leave out unreadable scans (returned) instead of refusing.
        progress: reading progress and Cancel.

    Returns the project (world offset chosen from the first points, as `read_scans` does) and the files skipped.
    Each scan is cached as soon as it is read and then dropped, so the memory is that of the largest scan, not
    of the project. On any failure the folder is left as it was: nothing of a half-made project stays behind.
    """
    folder = Path(folder)
    if (folder / PROJECT_FILE).exists():
        raise ProjectError(f"{folder}: already holds a project ({PROJECT_FILE}); choose another folder")
    if library is not None and not (Path(library) / "library.json").is_file():
        raise ProjectError(f"{library}: not an object library (no library.json)")
    for path in [folder.resolve(), *scan_paths, *([] if library is None else [library])]:
        _require_utf8_name(Path(path))
    _refuse_repeats(scan_paths, [])
    offset = WorldOffset(None)
    records: list[ScanRecord] = []
    skipped: list[ScanError] = []
    with _undone_on_failure(folder):
        for source in map(Path, scan_paths):
            def cached(reading: ScanReading, source: Path = source) -> ScanRecord:
                scan = whole_scan(reading)
                assert offset.value is not None  # chosen by the first chunk read
                _write_cache(_cache_paths(folder, len(records)), scan)
                records.append(_record_for(scan, source, folder, offset.value))
                return records[-1]

            kept = len(records)
            try:
                stream_file(source, cached, offset=offset, progress=progress)
            except ScanError as error:
                if not skip_bad:
                    raise
                skipped.append(error)
                _remove_cache(folder, range(kept, len(records)))  # as read_scans, leave out a file that
                del records[kept:]  # fails part-way
        if not records:
            raise nothing_read(skipped)
        assert offset.value is not None
        record = ProjectFile(
            name=folder.resolve().name,
            offset=_point(offset.value),
            scans=records,
            library=None if library is None else _relative(Path(library), folder),
        )
        project = Project(folder, record)
        save_project(project)
    return project, skipped


def add_scans(project: Project, scan_paths: Sequence[Path], progress: Progress | None = None) -> list[Scan]:
    """Read more scans into an existing project, in its frame; `project.json` is rewritten only once every new
    scan has been read and cached, so a bad file leaves the project as it was."""
    for path in scan_paths:
        _require_utf8_name(Path(path))
    _refuse_repeats(scan_paths, [project.scan_path(record) for record in project.record.scans])
    scan_set = read_scans(scan_paths, offset=project.offset, frame=project.frame, progress=progress)
    taken = {s.name for s in project.record.scans}
    clashes = sorted(taken & {s.name for s in scan_set.scans})
    if clashes:
        raise ProjectError(f"{', '.join(clashes)}: the project already has a scan of that name")
    paths = {Path(p).name: Path(p) for p in scan_paths}
    records = list(project.record.scans)
    first = len(records)
    records += [_record_for(scan, paths.get(scan.path.name, scan.path), project.folder, project.offset)
                for scan in scan_set.scans]
    updated = Project(project.folder, project.record.model_copy(update={"scans": records}))
    try:
        for k, scan in enumerate(scan_set.scans, start=first):
            _write_cache(_cache_paths(project.folder, k), scan)
        save_project(updated)
    except BaseException:
        _remove_cache(project.folder, range(first, len(records)))
        raise
    project.record = updated.record
    return scan_set.scans


def open_project(folder: Path) -> Project:
    """The project in `folder`, its `project.json` validated (ranges of every parameter included).

    Raises `ProjectError` naming the file and the field when it is missing, unreadable or invalid.
    """
    path = Path(folder) / PROJECT_FILE
    if not path.exists():
        raise ProjectError(f"{folder}: not a project folder (no {PROJECT_FILE}); create one with `asis init`")
    return Project(Path(folder), read_json_model(path, ProjectFile, "project file", error=ProjectError))


def save_project(project: Project) -> None:
    """Write `project.json` atomically; a record that cannot be JSON (text that is not Unicode) is refused."""
    try:
        text = project.record.model_dump_json(indent=2)
    except PydanticSerializationError as error:
        raise ProjectError(f"{project.folder / PROJECT_FILE}: cannot be written ({str(error).splitlines()[0]})"
                           ) from None
    atomic.write_text(project.folder / PROJECT_FILE, text + "\n")


def is_project(path: Path) -> bool:
    return (Path(path) / PROJECT_FILE).is_file()


def _require_utf8_name(path: Path) -> None:
    """Refuse a path that is not UTF-8 before anything is read or written.

    `project.json` is UTF-8 JSON, and so are the reports, IFC, BCF and browser pages that repeat scan names;
    a name of other bytes (Linux allows any) can be carried by none of them, so storing it "losslessly" would
    only move the failure. Renaming the file is the user's one-second fix.
    """
    try:
        os.fspath(path).encode("utf-8")
    except UnicodeEncodeError:
        shown = os.fsencode(path).decode("utf-8", "backslashreplace")
        raise ProjectError(f"{shown}: the file name is not UTF-8 text; rename it (project files are UTF-8)") from None


@contextmanager
def _undone_on_failure(folder: Path) -> Iterator[None]:
    """Whatever `folder` gains inside the block is removed again when the block fails."""
    existed = folder.exists()
    before = set(folder.iterdir()) if existed else set()
    folder.mkdir(parents=True, exist_ok=True)
    try:
        yield
    except BaseException:
        if not existed:
            shutil.rmtree(folder, ignore_errors=True)
        else:
            for path in set(folder.iterdir()) - before:
                if path.is_dir():
                    shutil.rmtree(path, ignore_errors=True)
                else:
                    path.unlink(missing_ok=True)
        raise


def _cache_paths(folder: Path, k: int) -> tuple[Path, Path]:
    cache = folder / "cache" / "scans"
    return cache / f"{k:03d}.xyz.npy", cache / f"{k:03d}.rgb.npy"


def _refuse_repeats(scan_paths: Sequence[Path], present: Sequence[Path]) -> None:
    """The same file twice (however its path is spelt) would add its points twice."""
    existing = {Path(p).resolve() for p in present}
    given: set[Path] = set()
    for path in scan_paths:
        resolved = Path(path).resolve()
        if resolved in existing:
            raise ProjectError(f"{Path(path).name} is already in the project")
        if resolved in given:
            raise ProjectError(f"{Path(path).name} is given twice")
        given.add(resolved)


def remove_scan_caches(project: Project) -> None:
    """Remove every scan's cached copy (`cache/scans/NNN.*.npy`): they hold the points in the project's local
    frame, which an alignment moves; each is read again from its file when next needed."""
    _remove_cache(project.folder, range(len(project.record.scans)))


def _remove_cache(folder: Path, scans: range) -> None:
    """Remove the cache files of the scans numbered `scans`."""
    for k in scans:
        for path in _cache_paths(folder, k):
            path.unlink(missing_ok=True)


def _write_cache(paths: tuple[Path, Path], scan: Scan) -> None:
    atomic.save_npy(paths[0], scan.xyz)
    atomic.save_npy(paths[1], scan.rgb)


def _record_for(scan: Scan, source: Path, folder: Path, offset: np.ndarray) -> ScanRecord:
    """The project's record of a scan as read; what the record refuses (an origin beyond Earth-sized bounds)
    is a problem of the scan file."""
    stat = source.stat()
    index = int(scan.name.rsplit("#", 1)[1]) if "#" in scan.name else 0
    origin = None if scan.origin is None else _point(scan.origin + offset)
    try:
        return ScanRecord(
            name=scan.name,
            path=_relative(source, folder),
            index_in_file=index,
            points=scan.n_points,
            has_colour=scan.has_colour,
            origin=origin,
            dropped_nonfinite=scan.dropped_nonfinite,
            warnings=scan.warnings,
            source_size=stat.st_size,
            source_mtime_ns=stat.st_mtime_ns,
        )
    except ValidationError as error:
        raise ProjectError(f"{source.name}: {describe(error)}") from None


def _scan_from_record(
    record: ScanRecord, source: Path, xyz: np.ndarray, rgb: np.ndarray, offset: np.ndarray
) -> Scan:
    origin = None if record.origin is None else np.asarray(record.origin, np.float64) - offset
    return Scan(
        name=record.name,
        path=source,
        xyz=xyz,
        rgb=rgb,
        has_colour=record.has_colour,
        origin=origin,
        dropped_nonfinite=record.dropped_nonfinite,
        warnings=list(record.warnings),
    )


def _relative(path: Path, folder: Path) -> str:
    """`path` relative to `folder` when it lies inside it (portable projects), else absolute."""
    resolved, base = Path(path).resolve(), Path(folder).resolve()
    try:
        return resolved.relative_to(base).as_posix()
    except ValueError:
        return os.fspath(resolved)


def _point(values: np.ndarray) -> tuple[float, float, float]:
    """A (3,) array as the plain triple a record stores."""
    x, y, z = (float(value) for value in values)
    return x, y, z
