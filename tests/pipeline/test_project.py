"""Project folders: created once, cached scans reused, stale or malformed state reported."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from pipeline.errors import AsisError, ProjectError
from pipeline.io.ply import write_ply
from pipeline.project import add_scans, create_project, open_project


def _scan(tmp_path: Path, name: str = "s.ply", n: int = 200) -> Path:
    rng = np.random.default_rng(len(name))
    path = tmp_path / name
    write_ply(path, rng.uniform(0, 2, (n, 3)).astype(np.float32), rng.integers(0, 255, (n, 3)).astype(np.uint8))
    return path


def test_project_round_trip_uses_the_cache(tmp_path: Path) -> None:
    scan = _scan(tmp_path)
    project, _ = create_project(tmp_path / "p", [scan])
    reopened = open_project(tmp_path / "p")
    assert reopened.record == project.record
    (loaded,) = reopened.load_scans()
    assert isinstance(loaded.xyz, np.memmap), "cached scans are memory-mapped, not parsed again"
    assert loaded.n_points == 200


def test_changed_source_is_read_again(tmp_path: Path) -> None:
    scan = _scan(tmp_path)
    create_project(tmp_path / "p", [scan])
    project = open_project(tmp_path / "p")
    before = np.array(project.load_scans()[0].xyz)
    write_ply(scan, before[::-1].copy())
    os.utime(scan, ns=(1, 1))
    project.record.scans[0].source_mtime_ns = 0
    (after,) = project.load_scans()
    np.testing.assert_array_equal(np.asarray(after.xyz), before[::-1])


def test_existing_project_is_not_overwritten(tmp_path: Path) -> None:
    scan = _scan(tmp_path)
    create_project(tmp_path / "p", [scan])
    with pytest.raises(ProjectError, match="already holds a project"):
        create_project(tmp_path / "p", [scan])


def test_malformed_project_file(tmp_path: Path) -> None:
    (tmp_path / "project.json").write_text('{"schema_version": 7, "name": "x"}')
    with pytest.raises(ProjectError, match="schema_version"):
        open_project(tmp_path)
    (tmp_path / "project.json").write_text("{not json")
    with pytest.raises(ProjectError, match="not valid JSON"):
        open_project(tmp_path)


def test_not_a_project(tmp_path: Path) -> None:
    with pytest.raises(ProjectError, match="not a project folder"):
        open_project(tmp_path)


def test_added_scan_joins_the_project_in_its_frame(tmp_path: Path) -> None:
    project, _ = create_project(tmp_path / "p", [_scan(tmp_path)])
    added = add_scans(project, [_scan(tmp_path, "more.ply", 50)])
    assert [s.name for s in added] == ["more.ply"]
    reopened = open_project(tmp_path / "p")
    assert [s.name for s in reopened.record.scans] == ["s.ply", "more.ply"]
    assert [s.n_points for s in reopened.load_scans()] == [200, 50]


def test_bad_or_clashing_scan_leaves_the_project_as_it_was(tmp_path: Path) -> None:
    project, _ = create_project(tmp_path / "p", [_scan(tmp_path)])
    before = (tmp_path / "p" / "project.json").read_bytes()
    broken = tmp_path / "broken.ply"
    broken.write_bytes(_scan(tmp_path, "whole.ply").read_bytes()[:-500])
    with pytest.raises(AsisError, match="broken.ply"):
        add_scans(project, [broken])
    (tmp_path / "other").mkdir()
    with pytest.raises(ProjectError, match="already has a scan"):
        add_scans(project, [_scan(tmp_path / "other")])
    assert (tmp_path / "p" / "project.json").read_bytes() == before
    assert len(open_project(tmp_path / "p").record.scans) == 1


def test_the_same_scan_twice_is_refused(tmp_path: Path) -> None:
    scan = _scan(tmp_path)
    (tmp_path / "c").mkdir()
    for twice in ([scan, scan], [scan, tmp_path / "c" / ".." / "s.ply"]):
        with pytest.raises(ProjectError, match=r"^s\.ply is given twice$"):
            create_project(tmp_path / "p", twice)
        assert not (tmp_path / "p" / "project.json").exists()
    project, _ = create_project(tmp_path / "p", [scan])
    with pytest.raises(ProjectError, match=r"^s\.ply is already in the project$"):
        add_scans(project, [tmp_path / "c" / ".." / "s.ply"])
    assert [s.n_points for s in open_project(tmp_path / "p").load_scans()] == [200]


def test_a_non_utf8_scan_name_is_refused_and_leaves_nothing(tmp_path: Path) -> None:
    good = _scan(tmp_path)
    odd = Path(os.fsdecode(os.fsencode(tmp_path) + b"/caf\xe9.ply"))
    good.rename(odd)
    folder = tmp_path / "p"
    with pytest.raises(ProjectError) as raised:
        create_project(folder, [odd])
    assert str(raised.value) == (f"{tmp_path}/caf\\xe9.ply: the file name is not UTF-8 text; rename it "
                                 "(project files are UTF-8)")
    assert not folder.exists()


def test_a_failed_save_removes_the_cache_it_wrote(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import pipeline.project

    def full_disk(*_: object) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(pipeline.project.atomic, "write_text", full_disk)
    folder = tmp_path / "p"
    folder.mkdir()
    (folder / "notes.txt").write_text("mine")
    with pytest.raises(OSError):
        create_project(folder, [_scan(tmp_path)])
    assert sorted(p.name for p in folder.iterdir()) == ["notes.txt"]
