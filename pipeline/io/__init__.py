"""Reading registered scans of every format our users have into one local frame (DESIGN.md §4.2)."""

from __future__ import annotations

import os
import stat
import tempfile
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TypeVar

import numpy as np

from pipeline.contained import NativeCrash
from pipeline.errors import AsisError, ScanError, ScratchError, os_cause
from pipeline.io.cloud import LocalChunk, ReadContext, Scan, ScanReading, ScanSource, WorldOffset, whole_scan
from pipeline.io.e57 import open_e57
from pipeline.io.las import open_las
from pipeline.io.pcd import open_pcd
from pipeline.io.ply import open_ply
from pipeline.io.poses import read_poses
from pipeline.io.text import open_text
from pipeline.progress import Progress

T = TypeVar("T")

__all__ = ["SUPPORTED_SUFFIXES", "LocalChunk", "Scan", "ScanReading", "ScanSet", "WorldOffset", "nothing_read",
           "read_scans", "stream_file"]

_OPENERS: dict[str, Callable[[Path, ReadContext], list[ScanSource]]] = {
    ".ply": open_ply,
    ".pcd": open_pcd,
    ".e57": open_e57,
    ".las": open_las,
    ".laz": open_las,
    ".xyz": open_text,
    ".xyzrgb": open_text,
    ".pts": open_text,
    ".txt": open_text,
    ".csv": open_text,
}
SUPPORTED_SUFFIXES = tuple(_OPENERS)


@dataclass
class ScanSet:
    """Scans read into one local frame, and the files that could not be read."""

    scans: list[Scan]
    offset: np.ndarray
    """(3,) float64: world = local + offset."""
    skipped: list[ScanError] = field(default_factory=list)


def read_scans(
    paths: Sequence[Path],
    *,
    offset: np.ndarray | None = None,
    frame: np.ndarray | None = None,
    skip_bad: bool = False,
    progress: Progress | None = None,
    scratch: Path | None = None,
) -> ScanSet:
    """Read every scan of `paths`, registered by the file's own pose and any `poses.json` beside it.

    With `skip_bad`, a file that cannot be read is listed in `skipped` instead of stopping the others.
    E57, LAZ and PCD points pass through a spill file (~27 bytes per point, removed once read) in a folder
    made in `scratch`, by default the system temporary folder (TMPDIR): where /tmp is a tmpfs that spill costs
    RAM, and TMPDIR or `scratch` moves it to a disk. A scratch folder that cannot be made or filled raises
    `ScratchError`, never skipped as a bad scan. `frame` (4 × 4, a project's alignment to its design) moves
    every scan after its own registration.
    """
    world_offset = WorldOffset(None if offset is None else np.asarray(offset, np.float64))
    scans: list[Scan] = []
    skipped: list[ScanError] = []
    for path in map(Path, paths):
        try:
            scans.extend(stream_file(path, whole_scan, offset=world_offset, frame=frame, progress=progress,
                                     scratch=scratch))
        except ScanError as error:
            if not skip_bad:
                raise
            skipped.append(error)
    if not scans:
        raise nothing_read(skipped)
    assert world_offset.value is not None
    return ScanSet(scans=scans, offset=world_offset.value, skipped=skipped)


def nothing_read(skipped: Sequence[ScanError]) -> ScanError:
    """The error when no scan could be read: the first file's own problem, or that none was given."""
    if skipped:
        return ScanError(skipped[0].path, f"{skipped[0].problem} (and no other scan could be read)")
    return ScanError(Path("."), "no scan files given")


def stream_file(
    path: Path,
    use: Callable[[ScanReading], T],
    *,
    offset: WorldOffset,
    frame: np.ndarray | None = None,
    progress: Progress | None = None,
    scratch: Path | None = None,
) -> list[T]:
    """Hand every scan of `path` to `use` as a `ScanReading` (its chunks in the local frame of `offset`).

    The one path from a scan file to points: `read_scans` assembles each reading into a `Scan`, the tile store
    writes its chunks away as they come. `use` may skip a scan by not iterating its chunks. Read failures
    (including a reader crashing) become `ScanError`s naming the file; errors of `use` itself pass unchanged.
    """
    opener = _OPENERS.get(path.suffix.lower())
    if opener is None:
        raise ScanError(path, f"unknown scan format {path.suffix!r}; supported: {', '.join(SUPPORTED_SUFFIXES)}")
    _check_readable(path)
    registration = read_poses(path.parent).get(path.name)
    pose = None if registration is None else registration.matrix()
    origin = None if registration is None else registration.origin_array()
    if frame is not None:
        pose = frame if pose is None else frame @ pose
        origin = None if origin is None else frame[:3, :3] @ origin + frame[:3, 3]
    with _scratch_folder(scratch) as folder:
        try:
            sources = opener(path, ReadContext(folder, progress))
            return [use(ScanReading(source, offset, pose, origin, progress)) for source in sources]
        except NativeCrash as crash:  # a scan error like any other, so --skip-bad goes on with the other files
            raise ScanError(path, f"{crash.reader} crashed reading this file ({crash.how}): the file is corrupt"
                            ) from None
        except AsisError:
            raise  # a scan error, or the consumer's own (a tile it cannot write is not the file's fault)
        except MemoryError:
            raise ScanError(path, "not enough memory to read this file") from None
        except OSError as error:  # the file changed under us, or a library's own open failed
            raise ScanError(path, f"cannot read this file: {os_cause(error)}") from None


@contextmanager
def _scratch_folder(scratch: Path | None) -> Iterator[Path]:
    """A fresh folder in `scratch` (default: the system temporary folder) for one file's spill, then removed."""
    parent = scratch
    try:
        parent = Path(scratch) if scratch is not None else Path(tempfile.gettempdir())  # no usable one: OSError
        made = tempfile.TemporaryDirectory(prefix="asis-read-", dir=parent, ignore_cleanup_errors=True)
    except OSError as error:
        hint = "" if scratch is not None else "; set TMPDIR to a folder with room"
        raise ScratchError(parent or "TMPDIR", f"cannot make a folder for reading scans ({os_cause(error)}){hint}"
                           ) from None
    with made as folder:
        yield Path(folder)


def _check_readable(path: Path) -> None:
    """A regular, non-empty file this process may open; anything else is one line naming why not."""
    try:
        status = path.stat()
        if stat.S_ISDIR(status.st_mode):
            raise ScanError(path, "is a folder, not a scan file")
        if not stat.S_ISREG(status.st_mode):
            raise ScanError(path, "not a regular file")
        os.close(os.open(path, os.O_RDONLY))
    except FileNotFoundError:
        raise ScanError(path, "no such file") from None
    except OSError as error:
        raise ScanError(path, f"cannot read this file: {os_cause(error)}") from None
    if status.st_size == 0:
        raise ScanError(path, "empty file")
