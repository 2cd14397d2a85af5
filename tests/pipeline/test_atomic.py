"""Atomic writes: the mode a plain open() gives, durable renames, and faults that leave the disk as it was."""

from __future__ import annotations

import os
import pickle
import stat
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from pipeline import atomic
from pipeline.atomic import WriteError
from tests.disks import contents, fill, tmpfs


@pytest.fixture
def umask() -> Iterator[None]:
    old = os.umask(0o022)
    yield
    os.umask(old)


@pytest.mark.parametrize(("mask", "expected"), [(0o022, 0o644), (0o002, 0o664), (0o077, 0o600)])
def test_new_file_gets_the_mode_open_gives(tmp_path: Path, umask: None, mask: int, expected: int) -> None:
    os.umask(mask)
    atomic.write_text(tmp_path / "a.json", "{}")
    with open(tmp_path / "b.json", "w") as plain:
        plain.write("{}")
    assert stat.S_IMODE((tmp_path / "a.json").stat().st_mode) == expected
    assert stat.S_IMODE((tmp_path / "a.json").stat().st_mode) == stat.S_IMODE((tmp_path / "b.json").stat().st_mode)


def test_replaced_file_keeps_its_mode(tmp_path: Path, umask: None) -> None:
    target = tmp_path / "a.json"
    target.write_text("old")
    target.chmod(0o640)
    atomic.write_text(target, "new")
    assert target.read_text() == "new" and stat.S_IMODE(target.stat().st_mode) == 0o640


def test_new_folder_gets_the_mode_mkdir_gives(tmp_path: Path, umask: None) -> None:
    with atomic.atomic_folder(tmp_path / "report") as work:
        atomic.write_text(work / "a.md", "x")
    assert stat.S_IMODE((tmp_path / "report").stat().st_mode) == 0o755


def test_data_then_the_folder_is_synced(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    synced: list[tuple[bool, bool]] = []  # (a folder?, target already in place?)
    fsync = os.fsync

    def spy(descriptor: int) -> None:
        synced.append((stat.S_ISDIR(os.fstat(descriptor).st_mode), (tmp_path / "a.npy").exists()))
        fsync(descriptor)

    monkeypatch.setattr(os, "fsync", spy)
    atomic.save_npy(tmp_path / "a.npy", np.arange(3))
    assert synced == [(False, False), (True, True)]  # the file before the rename, its folder after
    assert np.load(tmp_path / "a.npy").tolist() == [0, 1, 2]


def test_a_failed_write_leaves_nothing(tmp_path: Path) -> None:
    with pytest.raises(RuntimeError), atomic.atomic_path(tmp_path / "a.ifc") as temporary:
        temporary.write_text("half")
        Path(f"{temporary}.tmp").write_text("a library's own temporary")
        raise RuntimeError("the writer failed")
    assert list(tmp_path.iterdir()) == []


def test_full_disk_names_the_file_and_the_cause(tmp_path: Path) -> None:
    with tmpfs(tmp_path / "disk", size_kb=256) as disk:
        (disk / "old.bin").write_bytes(b"old")
        fill(disk, leave_kb=16)
        with pytest.raises(WriteError) as caught:
            atomic.write_bytes(disk / "old.bin", b"x" * 100_000)
        assert str(caught.value) == f"{disk / 'old.bin'}: cannot write: no space left on device"
        assert caught.value.errno == 28 and isinstance(caught.value, OSError)
        assert str(pickle.loads(pickle.dumps(caught.value))) == str(caught.value)  # crosses to a worker
        assert (disk / "old.bin").read_bytes() == b"old" and contents(disk) == ["old.bin"]


def test_full_disk_while_building_a_folder_leaves_the_old_one(tmp_path: Path) -> None:
    with tmpfs(tmp_path / "disk", size_kb=256) as disk:
        with atomic.atomic_folder(disk / "report") as work:
            atomic.write_text(work / "report.md", "old report")
        fill(disk, leave_kb=16)
        with pytest.raises(WriteError) as caught, atomic.atomic_folder(disk / "report") as work:
            atomic.write_text(work / "report.md", "new report")
            atomic.write_bytes(work / "W1.png", b"x" * 100_000)
        assert str(caught.value) == f"{disk / 'report' / 'W1.png'}: cannot write: no space left on device"
        assert (disk / "report" / "report.md").read_text() == "old report"
        assert contents(disk) == ["report", "report/report.md"]


def test_read_only_disk(tmp_path: Path) -> None:
    with tmpfs(tmp_path / "disk", read_only=True) as disk:
        for write in (lambda: atomic.write_text(disk / "a.json", "{}"),
                      lambda: atomic.write_text(disk / "new" / "a.json", "{}")):
            with pytest.raises(WriteError, match=r": cannot write: read-only file system$"):
                write()
        assert contents(disk) == []
