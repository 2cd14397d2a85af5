"""What comes in through the browser, checked like command-line input: typed paths stay inside the project
folder, uploads are size-limited, and every file is validated before anything of the project changes.

viser has no authentication (the README explains the reverse proxy), so a browser is not trusted with the
server's file system: it can name files of the project only, and uploaded files land in the project's
`uploads/` folder under their base name.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path, PurePath

from pydantic import ValidationError

from pipeline import atomic
from pipeline.errors import AsisError, describe
from pipeline.evaluate import TruthFile
from pipeline.io import SUPPORTED_SUFFIXES

MAX_TRUTH_BYTES = 20 * 2**20
MAX_IMAGE_BYTES = 10 * 2**20
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".svg")
MAX_SCAN_BYTES = 1024 * 2**20
"""Browsers send uploads in memory; larger scans belong on the command line (`asis init`)."""


def inside_project(folder: Path, typed: str) -> Path:
    """The file a user typed, relative to the project folder; refused when it resolves outside it."""
    if not typed.strip():
        raise AsisError("no file given")
    base = Path(folder).resolve()
    path = (base / typed.strip()).resolve()
    if not path.is_relative_to(base):
        raise AsisError(f"{typed}: outside the project folder; only files in {base} can be opened")
    return path


def parse_truth(name: str, content: bytes) -> TruthFile:
    """A truth file's bytes as a TruthFile; one error naming the file otherwise."""
    if len(content) > MAX_TRUTH_BYTES:
        raise AsisError(f"{name}: {len(content) / 2**20:.1f} MB is more than the {MAX_TRUTH_BYTES // 2**20} MB "
                        "allowed for a truth file")
    try:
        raw = json.loads(content.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise AsisError(f"{name}: not valid JSON ({error})") from None
    try:
        return TruthFile.model_validate(raw)
    except ValidationError as error:
        raise AsisError(f"{name}: not a truth file: {describe(error)}") from None


def uploads_folder(folder: Path) -> Path:
    """The project's `uploads/` folder, created if needed; refused when it is a symlink or resolves anywhere
    but inside the project (an upload must never land outside it)."""
    target = Path(folder) / "uploads"
    if target.is_symlink():
        raise AsisError(f"{target}: is a symbolic link; uploads are written only into the project folder")
    target.mkdir(exist_ok=True)
    if target.is_symlink() or target.resolve() != Path(folder).resolve() / "uploads":
        raise AsisError(f"{target}: resolves outside the project folder; uploads are refused")
    return target


def _base_name(name: str) -> str:
    base_name = PurePath(name.replace("\\", "/")).name
    if base_name in ("", ".", "..") or not base_name.isprintable() or len(base_name) > 255:
        raise AsisError(f"{name[:80]!r}: not a usable file name")
    return base_name


def _write_new(target: Path, content: bytes) -> None:
    """Write `target` whole or not at all, and only if nothing (not even a dangling symlink) has that name:
    a temporary file (O_EXCL, beside it) is hard-linked into place, which fails on any existing entry and
    follows no link."""
    descriptor, temporary = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".part")
    try:
        with os.fdopen(descriptor, "wb") as stream:
            stream.write(content)
            stream.flush()
            os.fsync(stream.fileno())
        try:
            os.link(temporary, target, follow_symlinks=False)
        except FileExistsError:
            raise AsisError(f"{target.name}: the project already has an uploaded file of that name") from None
    finally:
        os.unlink(temporary)


def store_image_upload(folder: Path, name: str, content: bytes) -> Path:
    """Write an uploaded library image into `uploads/` (replacing an earlier one of that name); reading it is
    the library's validation."""
    base_name = _base_name(name)
    if PurePath(base_name).suffix.lower() not in IMAGE_SUFFIXES:
        raise AsisError(f"{base_name}: not a PNG, JPEG or SVG image")
    if len(content) > MAX_IMAGE_BYTES:
        raise AsisError(f"{base_name}: {len(content) / 2**20:.1f} MB is more than the {MAX_IMAGE_BYTES // 2**20} MB "
                        "allowed for a library image")
    target = uploads_folder(folder) / base_name
    if target.is_symlink() or (target.exists() and not target.is_file()):
        raise AsisError(f"{base_name}: the project's uploads hold a link or folder of that name; not replaced")
    atomic.write_bytes(target, content)  # a rename: replaces the entry itself, follows no link
    return target


def store_scan_upload(folder: Path, name: str, content: bytes) -> Path:
    """Write an uploaded scan into `uploads/` (whole, under its base name, never over an existing entry);
    reading it is the caller's validation."""
    base_name = _base_name(name)
    suffix = PurePath(base_name).suffix.lower()
    if suffix not in SUPPORTED_SUFFIXES:
        raise AsisError(f"{base_name}: not a scan format asis reads ({', '.join(SUPPORTED_SUFFIXES)})")
    if len(content) > MAX_SCAN_BYTES:
        raise AsisError(f"{base_name}: {len(content) / 2**20:.0f} MB is more than the "
                        f"{MAX_SCAN_BYTES // 2**20} MB allowed for an upload; add it with `asis init` instead")
    target = uploads_folder(folder) / base_name
    _write_new(target, content)
    return target
