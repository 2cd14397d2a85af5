"""Atomic file writes: a reader (or a crash) sees the old file or the new one, never half of one.

Each output is built in a temporary sibling (same file system, so the final `os.replace` is a rename), made
durable (fsync of the data, then of the directory that names it) and given the mode a plain `open()` would
give it. When anything fails — a full disk, a read-only mount, a permission — the temporary is removed and
`WriteError` names the output and the cause; what was there before is untouched.
"""

from __future__ import annotations

import errno
import io
import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from pipeline.errors import AsisError, os_cause


class WriteError(AsisError, OSError):
    """An output that could not be written: `path: cannot write: <cause>` (still an OSError, errno kept)."""

    def __init__(self, path: Path | str, error: OSError) -> None:
        super().__init__(error.errno, error.strerror)
        self.path = Path(path)
        self.message = f"{self.path}: cannot write: {os_cause(error)}"

    def __str__(self) -> str:
        return self.message

    def __reduce__(self) -> tuple[type[WriteError], tuple[Path, OSError]]:
        return type(self), (self.path, OSError(self.errno, self.strerror))


@contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """Yield a path in a temporary folder beside `path`; on success it replaces `path`, on error the folder
    (with whatever a library wrote beside the file, such as IfcOpenShell's `.tmp`) is removed."""
    path = Path(path)
    work = _temporary_folder(path)
    try:
        with _naming(path):
            yield work / path.name
        with _naming(path):
            temporary = work / path.name
            _fsync(temporary)
            os.chmod(temporary, _mode_for(path))
            os.replace(temporary, path)
            _fsync(path.parent)
    finally:
        shutil.rmtree(work, ignore_errors=True)


@contextmanager
def atomic_folder(path: Path) -> Iterator[Path]:
    """Yield a temporary folder beside `path` to build a folder of outputs in; on success its files move into
    `path` (the whole folder is renamed when `path` is missing or empty; files of an existing folder that were
    not rebuilt are kept), on error it is removed and `path` is as it was."""
    path = Path(path)
    work = _temporary_folder(path)
    try:
        with _naming(path):
            os.chmod(work, _mode_for(path, folder=True))
        with _naming(path, work):
            yield work
        with _naming(path):
            _move_into(work, path)
            _fsync(path.parent)
    finally:
        shutil.rmtree(work, ignore_errors=True)


def write_bytes(path: Path, data: bytes) -> None:
    with atomic_path(path) as temporary:
        with _naming(path), open(temporary, "wb") as stream:
            stream.write(data)


def write_text(path: Path, text: str) -> None:
    write_bytes(path, text.encode("utf-8"))


def save_npy(path: Path, array: np.ndarray) -> None:
    buffer = io.BytesIO()
    np.save(buffer, np.ascontiguousarray(array), allow_pickle=False)
    write_bytes(path, buffer.getvalue())


@contextmanager
def _naming(path: Path, work: Path | None = None) -> Iterator[None]:
    """Turn an OS error into a `WriteError` naming the output the user asked for, not our temporary (a file
    written into the temporary folder `work` is named where it was going to be in `path`)."""
    try:
        yield
    except WriteError as error:
        if work is None or not error.path.is_relative_to(work):
            raise
        raise WriteError(path / error.path.relative_to(work), error) from error
    except OSError as error:
        raise WriteError(path, error) from error


def _temporary_folder(path: Path) -> Path:
    """A new private folder beside `path`: same file system, so moving out of it is a rename."""
    with _naming(path):
        path.parent.mkdir(parents=True, exist_ok=True)
        return Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}.", suffix=".part"))


def _move_into(work: Path, path: Path) -> None:
    if not path.exists() or (path.is_dir() and not any(path.iterdir())):  # rename(2) replaces an empty folder
        for entry in work.rglob("*"):
            if not entry.is_symlink():
                _fsync(entry)  # files and the folders naming them
        os.replace(work, path)
        return
    if not path.is_dir():
        raise NotADirectoryError(errno.ENOTDIR, os.strerror(errno.ENOTDIR), str(path))
    for entry in sorted(work.rglob("*")):  # parents before their children
        target = path / entry.relative_to(work)
        if entry.is_dir() and not entry.is_symlink():
            target.mkdir(exist_ok=True)
            continue
        _fsync(entry)
        os.replace(entry, target)
        _fsync(target.parent)


def _fsync(path: Path) -> None:
    """Flush a file's data, or a folder's entries, to the disk (`os.replace` alone may lose them on power
    loss); folders on file systems that cannot sync them (some network mounts) are let be."""
    folder = path.is_dir()
    descriptor = os.open(path, os.O_RDONLY | (os.O_DIRECTORY if folder else 0))
    try:
        os.fsync(descriptor)
    except OSError as error:
        if not folder or error.errno not in (errno.EINVAL, errno.ENOTSUP, errno.EBADF):
            raise
    finally:
        os.close(descriptor)


def _mode_for(path: Path, *, folder: bool = False) -> int:
    """The mode `open()` (or `mkdir()`) would leave: an existing file's own, else 0o666 (0o777) less umask."""
    try:
        return path.stat().st_mode & 0o7777
    except OSError:
        return (0o777 if folder else 0o666) & ~_umask()


def _umask() -> int:
    """The process umask, read without changing it (os.umask sets it, a race with other threads)."""
    try:
        with open("/proc/self/status", encoding="ascii") as status:
            for line in status:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask
