"""Project folders: `project.json`, a cache of the scans in the local frame, and (later) walls and reviews.

Layout:
    project.json            ProjectFile (scans, world offset, library)
    cache/scans/NNN.xyz.npy float32 local coordinates of scan NNN
    cache/scans/NNN.rgb.npy uint8 colours of scan NNN

Scans are read once at `asis init` and cached as .npy (memory-mapped on load), so serving and detection do
not parse the source formats again; a changed source file is re-read.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydantic import ValidationError

from pipeline import atomic
from pipeline.errors import ProjectError, describe
from pipeline.io import Scan, ScanSet, read_scans
from pipeline.models import ProjectFile, ScanRecord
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
        if xyz.shape != (record.points, 3) or rgb.shape != (record.points, 3):
            return None
        return _scan_from_record(record, source, xyz, rgb, self.offset)

    def _recache(self, k: int, record: ScanRecord) -> Scan:
        source = self.scan_path(record)
        if not source.is_file():
            raise ProjectError(f"{PROJECT_FILE}: scan {record.name!r} refers to {source}, which does not exist")
        read = read_scans([source], offset=self.offset)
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
) -> tuple[Project, ScanSet]:
    """Read the scans, cache them and write `project.json`; an existing project is refused, not merged."""
    folder = Path(folder)
    if (folder / PROJECT_FILE).exists():
        raise ProjectError(f"{folder}: already holds a project ({PROJECT_FILE}); choose another folder")
    if library is not None and not (Path(library) / "library.json").is_file():
        raise ProjectError(f"{library}: not an object library (no library.json)")
    scan_set = read_scans(scan_paths, skip_bad=skip_bad, progress=progress)
    folder.mkdir(parents=True, exist_ok=True)
    records = []
    paths = {Path(p).name: Path(p) for p in scan_paths}
    for k, scan in enumerate(scan_set.scans):
        _write_cache(_cache_paths(folder, k), scan)
        records.append(_record_for(scan, paths.get(scan.path.name, scan.path), folder, scan_set.offset))
    record = ProjectFile(
        name=folder.resolve().name,
        offset=tuple(float(x) for x in scan_set.offset),
        scans=records,
        library=None if library is None else _relative(Path(library), folder),
    )
    project = Project(folder, record)
    save_project(project)
    return project, scan_set


def add_scans(project: Project, scan_paths: Sequence[Path], progress: Progress | None = None) -> list[Scan]:
    """Read more scans into an existing project, in its frame; `project.json` is rewritten only once every new
    scan has been read and cached, so a bad file leaves the project as it was."""
    scan_set = read_scans(scan_paths, offset=project.offset, progress=progress)
    taken = {s.name for s in project.record.scans}
    clashes = sorted(taken & {s.name for s in scan_set.scans})
    if clashes:
        raise ProjectError(f"{', '.join(clashes)}: the project already has a scan of that name")
    paths = {Path(p).name: Path(p) for p in scan_paths}
    records = list(project.record.scans)
    for scan in scan_set.scans:
        _write_cache(_cache_paths(project.folder, len(records)), scan)
        records.append(_record_for(scan, paths.get(scan.path.name, scan.path), project.folder, project.offset))
    project.record = project.record.model_copy(update={"scans": records})
    save_project(project)
    return scan_set.scans


def open_project(folder: Path) -> Project:
    path = Path(folder) / PROJECT_FILE
    if not path.is_file():
        raise ProjectError(f"{folder}: not a project folder (no {PROJECT_FILE}); create one with `asis init`")
    try:
        record = ProjectFile.model_validate(json.loads(path.read_text(encoding="utf-8")))
    except json.JSONDecodeError as error:
        raise ProjectError(f"{path}: not valid JSON ({error})") from None
    except ValidationError as error:
        raise ProjectError(f"{path}: {describe(error)}") from None
    return Project(Path(folder), record)


def save_project(project: Project) -> None:
    atomic.write_text(project.folder / PROJECT_FILE, project.record.model_dump_json(indent=2) + "\n")


def is_project(path: Path) -> bool:
    return (Path(path) / PROJECT_FILE).is_file()


def _cache_paths(folder: Path, k: int) -> tuple[Path, Path]:
    cache = folder / "cache" / "scans"
    return cache / f"{k:03d}.xyz.npy", cache / f"{k:03d}.rgb.npy"


def _write_cache(paths: tuple[Path, Path], scan: Scan) -> None:
    atomic.save_npy(paths[0], scan.xyz)
    atomic.save_npy(paths[1], scan.rgb)


def _record_for(scan: Scan, source: Path, folder: Path, offset: np.ndarray) -> ScanRecord:
    stat = source.stat()
    index = int(scan.name.rsplit("#", 1)[1]) if "#" in scan.name else 0
    origin = None if scan.origin is None else tuple(float(x) for x in scan.origin + offset)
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

