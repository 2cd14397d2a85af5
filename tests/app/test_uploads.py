"""Browser input is checked like command-line input: typed paths stay in the project, uploads are limited."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from app import uploads
from app.uploads import inside_project, parse_truth, store_image_upload, store_scan_upload
from pipeline.errors import AsisError


def test_typed_paths_are_confined_to_the_project(tmp_path: Path) -> None:
    project = tmp_path / "project"
    (project / "sub").mkdir(parents=True)
    assert inside_project(project, "sub/truth.json") == (project / "sub" / "truth.json").resolve()
    (tmp_path / "secret.json").write_text("{}")
    os.symlink(tmp_path / "secret.json", project / "link.json")
    for typed in ("../secret.json", str(tmp_path / "secret.json"), "/etc/passwd", "link.json", "sub/../../x"):
        with pytest.raises(AsisError, match="outside the project folder"):
            inside_project(project, typed)
    with pytest.raises(AsisError, match="no file"):
        inside_project(project, "  ")


def test_truth_uploads_are_validated(monkeypatch: pytest.MonkeyPatch) -> None:
    good = json.dumps({"objects": [{"id": "a", "type": "socket", "center": [1, 2, 3]}]}).encode()
    assert parse_truth("t.json", good).objects[0].center == (1, 2, 3)
    for content, message in ((b"{not json", "not valid JSON"), (b"\xff\xfe", "not valid JSON"),
                             (b'{"objects": [{"id": "a"}]}', "not a truth file"),
                             (b'{"objects": [{"id": "a", "type": "s", "center": [1, 2]}]}', "not a truth file")):
        with pytest.raises(AsisError, match=f"t.json: {message}"):
            parse_truth("t.json", content)
    monkeypatch.setattr(uploads, "MAX_TRUTH_BYTES", 10)
    with pytest.raises(AsisError, match="more than"):
        parse_truth("t.json", good)


def test_scan_uploads_land_in_the_project_under_their_base_name(tmp_path: Path,
                                                                monkeypatch: pytest.MonkeyPatch) -> None:
    stored = store_scan_upload(tmp_path, "../../elsewhere/scan.ply", b"ply\n")
    assert stored == tmp_path / "uploads" / "scan.ply" and stored.read_bytes() == b"ply\n"
    with pytest.raises(AsisError, match="already has"):
        store_scan_upload(tmp_path, "scan.ply", b"ply\n")
    with pytest.raises(AsisError, match="not a scan format"):
        store_scan_upload(tmp_path, "notes.exe", b"MZ")
    monkeypatch.setattr(uploads, "MAX_SCAN_BYTES", 3)
    with pytest.raises(AsisError, match="more than"):
        store_scan_upload(tmp_path, "big.ply", b"ply\n")
    assert sorted(p.name for p in (tmp_path / "uploads").iterdir()) == ["scan.ply"]


def test_image_uploads_are_images_of_bounded_size(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    assert store_image_upload(tmp_path, "C:\\signs\\exit.svg", b"<svg/>") == tmp_path / "uploads" / "exit.svg"
    with pytest.raises(AsisError, match="not a PNG, JPEG or SVG"):
        store_image_upload(tmp_path, "exit.gif", b"GIF89a")
    monkeypatch.setattr(uploads, "MAX_IMAGE_BYTES", 3)
    with pytest.raises(AsisError, match="more than"):
        store_image_upload(tmp_path, "big.png", b"\x89PNG")


def test_uploads_never_land_outside_the_project_through_symlinks(tmp_path: Path) -> None:
    project, outside = tmp_path / "project", tmp_path / "outside"
    project.mkdir()
    outside.mkdir()
    os.symlink(outside, project / "uploads")  # uploads/ pointing elsewhere
    for store, name in ((store_scan_upload, "scan.ply"), (store_image_upload, "sign.png")):
        with pytest.raises(AsisError, match="symbolic link"):
            store(project, name, b"data")
    assert list(outside.iterdir()) == []
    (project / "uploads").unlink()
    (project / "uploads").mkdir()
    os.symlink(outside / "planted.ply", project / "uploads" / "scan.ply")  # a dangling link of an upload's name
    os.symlink(outside / "planted.png", project / "uploads" / "sign.png")
    with pytest.raises(AsisError, match="already has an uploaded file"):
        store_scan_upload(project, "scan.ply", b"ply\n")
    with pytest.raises(AsisError, match="link or folder"):
        store_image_upload(project, "sign.png", b"\x89PNG")
    assert list(outside.iterdir()) == [], "nothing was written through a link"
    assert sorted(p.name for p in (project / "uploads").iterdir()) == ["scan.ply", "sign.png"]


def test_odd_upload_names_are_refused(tmp_path: Path) -> None:
    for name in ("..", "a/..", "scan\x00.ply", "scan\n.ply", "x" * 300 + ".ply"):
        with pytest.raises(AsisError, match="not a usable file name"):
            store_scan_upload(tmp_path, name, b"ply\n")
