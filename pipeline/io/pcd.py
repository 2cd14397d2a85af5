"""PCD reader (ASCII, binary, binary_compressed) via Open3D's tensor reader, run where its crash is contained.

Open3D trusts the header: a renamed field segfaults it, a truncated ASCII file leaves uninitialised points, an
unknown DATA kind reads zeros, and a bad file is reported only as a warning and an empty cloud. So the header is
checked here in full first — FIELDS, SIZE, TYPE and COUNT agree, sizes and types are legal, WIDTH × HEIGHT is
POINTS, and the data (binary bytes, compressed sizes, ASCII rows) holds exactly POINTS points, each ASCII row
exactly the header's values, each a number of its TYPE — and Open3D then
runs in a child process (`pipeline.contained`), its points spilled to a scratch file and read back in chunks.
"""

from __future__ import annotations

import io
import os
import re
import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
import pandas as pd

from pipeline import contained
from pipeline.errors import ScanError
from pipeline.io.cloud import CHUNK_POINTS, Chunk, ReadContext, ScanSource, colour_to_uint8, count_lines
from pipeline.io.spill import Spill, Spilled, spilled_chunks
from pipeline.io.text import NAN_WORDS
from pipeline.progress import Progress

_HEADER_KEYS = ("VERSION", "FIELDS", "SIZE", "TYPE", "COUNT", "WIDTH", "HEIGHT", "VIEWPOINT", "POINTS", "DATA")
_REQUIRED = ("FIELDS", "SIZE", "TYPE", "WIDTH", "DATA")
_DEFAULT_VIEWPOINT = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
_SIZES = {"I": (1, 2, 4, 8), "U": (1, 2, 4, 8), "F": (4, 8)}
_DATA_KINDS = ("ascii", "binary", "binary_compressed")
_MAX_HEADER_LINES = 64
_MAX_COUNT = 4096
"""Values per field: PCL's largest descriptors have a few hundred (FPFH 33, VFH 308)."""
_LZF_MAX_RATIO = 90
"""LZF writes at most 264 bytes for a 3-byte back reference: an upper bound on a compressed block's growth."""
_ASCII_BLOCK = 1 << 22
"""Bytes of ASCII data checked at once: its numpy and pandas copies stay a few tens of MB."""



@dataclass(frozen=True)
class PcdHeader:
    fields: list[str]
    sizes: list[int]
    types: list[str]
    counts: list[int]
    points: int
    data: str
    data_start: int
    viewpoint: tuple[float, ...]

    @property
    def record_bytes(self) -> int:
        return sum(size * count for size, count in zip(self.sizes, self.counts, strict=True))


def open_pcd(path: Path, context: ReadContext) -> list[ScanSource]:
    header = read_header(path)
    _check_data(path, header)
    spilled = None
    if header.points > 0:
        contained.preload("pipeline.io", "open3d")  # 2 s of imports: once in the forkserver, not per child
        spilled = contained.run_contained(
            _read_with_open3d, path, header.points, context.scratch / "pcd.points",
            path=path, reader="Open3D", progress=context.progress,
        )
    origin = None if header.viewpoint == _DEFAULT_VIEWPOINT else np.asarray(header.viewpoint[:3], np.float64)
    return [
        ScanSource(
            name=path.name,
            path=path,
            expected_points=header.points,
            has_colour=spilled is not None and spilled.has_colour,
            chunks=iter(()) if spilled is None else spilled_chunks(spilled),
            origin=origin,
        )
    ]


def read_header(path: Path) -> PcdHeader:
    """The header, every value checked, so nothing Open3D trusts is left unchecked."""
    raw, data_start = _header_lines(path)
    missing = [key for key in _REQUIRED if key not in raw]
    if missing:
        raise ScanError(path, f"not a PCD file: header has no {' or '.join(missing)} line")
    fields = raw["FIELDS"]
    if not {"x", "y", "z"} <= set(fields):
        raise ScanError(path, "PCD header has no x, y, z fields")
    sizes = [_integer(path, "SIZE", value) for value in raw["SIZE"]]
    types = [value.upper() for value in raw["TYPE"]]
    counts = [_integer(path, "COUNT", value) for value in raw.get("COUNT", ["1"] * len(fields))]
    for key, values in (("SIZE", sizes), ("TYPE", types), ("COUNT", counts)):
        if len(values) != len(fields):
            raise ScanError(path, f"PCD header lists {len(fields)} FIELDS but {len(values)} {key} values")
    for name, size, kind, count in zip(fields, sizes, types, counts, strict=True):
        if size not in _SIZES.get(kind, ()):
            raise ScanError(path, f"PCD field {name!r} has TYPE {kind} with SIZE {size}, which is not a number type")
        if not 1 <= count <= _MAX_COUNT:
            raise ScanError(path, f"PCD field {name!r} has COUNT {count}")
    width = _integer(path, "WIDTH", _single(path, raw, "WIDTH"))
    height = _integer(path, "HEIGHT", _single(path, raw, "HEIGHT")) if "HEIGHT" in raw else 1
    points = _integer(path, "POINTS", _single(path, raw, "POINTS")) if "POINTS" in raw else width * height
    if width * height != points:
        raise ScanError(path, f"PCD header says WIDTH {width} × HEIGHT {height} but POINTS {points}")
    data = _single(path, raw, "DATA")
    if data not in _DATA_KINDS:
        raise ScanError(path, f"unsupported PCD DATA {data[:20]!r}; expected one of {', '.join(_DATA_KINDS)}")
    return PcdHeader(fields, sizes, types, counts, points, data, data_start, _viewpoint(path, raw))


def _header_lines(path: Path) -> tuple[dict[str, list[str]], int]:
    header: dict[str, list[str]] = {}
    with open(path, "rb") as stream:
        for _ in range(_MAX_HEADER_LINES):
            raw = stream.readline(4096)
            if not raw:
                break
            line = raw.decode("ascii", errors="replace").strip()
            if not line or line.startswith("#"):
                continue
            key, *values = line.split()
            if key.upper() not in _HEADER_KEYS:
                raise ScanError(path, f"not a PCD file: unexpected header line {line[:40]!r}")
            header[key.upper()] = values
            if key.upper() == "DATA":
                return header, stream.tell()
    raise ScanError(path, "not a PCD file: header has no DATA line")


def _single(path: Path, header: dict[str, list[str]], key: str) -> str:
    if len(header[key]) != 1:
        raise ScanError(path, f"PCD header {key} needs one value, has {len(header[key])}")
    return header[key][0]


def _integer(path: Path, key: str, text: str) -> int:
    if not re.fullmatch(r"[0-9]{1,15}", text):
        raise ScanError(path, f"PCD header {key} {text[:20]!r} is not a whole number of at most 15 digits")
    return int(text)


def _viewpoint(path: Path, header: dict[str, list[str]]) -> tuple[float, ...]:
    values = header.get("VIEWPOINT", [str(v) for v in _DEFAULT_VIEWPOINT])
    try:
        viewpoint = tuple(float(value) for value in values)
    except ValueError:
        viewpoint = ()
    if len(viewpoint) != 7 or not np.isfinite(viewpoint).all():
        raise ScanError(path, "PCD header VIEWPOINT needs 7 finite numbers (tx ty tz qw qx qy qz)")
    return viewpoint


def _check_data(path: Path, header: PcdHeader) -> None:
    """The data holds exactly the declared points: checked on sizes and rows, before anything is allocated."""
    available = os.path.getsize(path) - header.data_start
    needed = header.points * header.record_bytes
    if header.data == "ascii":
        rows = count_lines(path, header.data_start)
        _compare(path, header.points, rows, "rows")
        _check_ascii(path, header)
    elif header.data == "binary":
        _compare(path, header.points, available // header.record_bytes, "bytes", available - needed)
    else:
        _check_compressed(path, header, available, needed)


def _check_compressed(path: Path, header: PcdHeader, available: int, needed: int) -> None:
    if header.points == 0:
        return
    if available < 8:
        raise ScanError(path, "file ends before its compressed data")
    with open(path, "rb") as stream:
        stream.seek(header.data_start)
        compressed, uncompressed = struct.unpack("<II", stream.read(8))
    if uncompressed != needed:
        raise ScanError(path, f"compressed data unpacks to {uncompressed:,} bytes, but {header.points:,} points "
                              f"need {needed:,}: header and data disagree")
    if compressed > available - 8:
        raise ScanError(path, f"file ends inside its compressed data ({available - 8:,} of {compressed:,} bytes)")
    if needed > compressed * _LZF_MAX_RATIO:
        raise ScanError(path, f"{compressed:,} compressed bytes cannot hold the {header.points:,} points declared")


def _check_ascii(path: Path, header: PcdHeader) -> None:
    """Every row holds exactly the header's values, each a number of its field's TYPE and SIZE.

    Open3D reads a short row from uninitialised memory, a long one into the next point and a word as 0. Checked
    in blocks of whole lines: the values per row counted with numpy, the numbers parsed by pandas' C reader.
    """
    columns = Columns(header)
    row = 0
    with open(path, "rb") as stream:
        stream.seek(header.data_start)
        for block in _line_blocks(path, stream):
            counts = _values_per_row(block)
            wrong = np.flatnonzero(counts != columns.count)
            if wrong.size:
                found = int(counts[wrong[0]])
                raise ScanError(path, f"row {row + wrong[0] + 1:,} has {found:,} value{'s' * (found != 1)}, the "
                                      f"header declares {columns.count:,}")
            columns.check(path, block, row)
            row += len(counts)


def _line_blocks(path: Path, stream: BinaryIO) -> Iterator[bytes]:
    """The data in blocks of about `_ASCII_BLOCK` bytes, each cut after a newline."""
    rest = b""
    while data := stream.read(_ASCII_BLOCK):
        block = rest + data
        cut = block.rfind(b"\n") + 1
        if cut == 0 and len(block) > _ASCII_BLOCK:
            raise ScanError(path, f"a data row is longer than {_ASCII_BLOCK >> 20} MB")
        rest = block[cut:]
        if cut:
            yield block[:cut]
    if rest:
        yield rest


def _values_per_row(block: bytes) -> np.ndarray:
    """Whitespace-separated values on each non-empty line of `block` (empty lines are no rows, as counted)."""
    data = np.frombuffer(block, np.uint8)
    newline = data == 0x0A
    blank = newline | (data == 0x20) | (data == 0x09) | (data == 0x0D) | (data == 0x0B) | (data == 0x0C)
    starts = np.flatnonzero(~blank & np.concatenate(([True], blank[:-1])))
    ends = np.flatnonzero(newline)
    if not block.endswith(b"\n"):
        ends = np.append(ends, len(data))
    counts = np.bincount(np.searchsorted(ends, starts), minlength=len(ends))
    begins = np.concatenate(([0], ends[:-1] + 1))
    carriage = (ends > begins) & (data[np.maximum(ends - 1, 0)] == 0x0D)
    empty = ends - begins - carriage == 0
    return counts[~empty]


class Columns:
    """The header's values per row, one column each, with the range a value of its TYPE and SIZE may take."""

    def __init__(self, header: PcdHeader) -> None:
        self.names = [name for name, count in zip(header.fields, header.counts, strict=True) for _ in range(count)]
        self.count = len(self.names)
        kinds = np.repeat(header.types, header.counts)
        bits = np.repeat(header.sizes, header.counts) * 8
        self.integer = kinds != "F"
        signed = kinds == "I"
        self.low = np.where(signed, -(2.0 ** (bits - 1)), 0.0)
        self.high = np.where(signed, 2.0 ** (bits - 1) - 1, 2.0**bits - 1)
        self.high[~self.integer & (bits == 32)] = float(np.finfo(np.float32).max)
        self.high[~self.integer & (bits == 64)] = np.inf
        self.low[~self.integer] = -self.high[~self.integer]
        self.kinds, self.bits = kinds, bits

    def check(self, path: Path, block: bytes, first_row: int) -> None:
        try:
            values = _parse(block, np.float64)
        except ValueError:
            text = _parse(block, str)
            bad = np.zeros(text.shape, bool)
            for k in range(self.count):
                column = text[:, k]
                bad[:, k] = pd.isna(pd.to_numeric(column, errors="coerce")) & ~np.isin(column, NAN_WORDS)
            row, k = np.argwhere(bad)[0]
            raise ScanError(path, f"row {first_row + row + 1:,} has {text[row, k][:20]!r} for field "
                                  f"{self.names[k]!r}, which is not a number") from None
        finite = np.isfinite(values)
        wrong = finite & ((values < self.low) | (values > self.high))
        wrong |= finite & self.integer & (values != np.floor(values))
        wrong |= ~finite & self.integer
        if wrong.any():
            row, k = np.argwhere(wrong)[0]
            kind = "integer" if self.integer[k] else "float"
            unsigned = "unsigned " if self.kinds[k] == "U" else ""
            raise ScanError(path, f"row {first_row + row + 1:,} has {values[row, k]:g} for field "
                                  f"{self.names[k]!r}, which is not a {self.bits[k]}-bit {unsigned}{kind}")


def _parse(block: bytes, dtype: Any) -> np.ndarray:
    frame = pd.read_csv(io.BytesIO(block), sep=r"\s+", header=None, dtype=dtype, engine="c", encoding="latin-1",
                        na_values=NAN_WORDS, keep_default_na=False)
    return frame.to_numpy()


def _compare(path: Path, declared: int, found: int, unit: str, extra_bytes: int = 0) -> None:
    if found < declared:
        raise ScanError(path, f"file ends after {found:,} of {declared:,} points")
    if found > declared or extra_bytes > 0:
        more = f"{found - declared:,} rows" if unit == "rows" else f"{extra_bytes:,} bytes"
        raise ScanError(path, f"header declares {declared:,} points but the file holds {more} more: "
                              "header and data disagree")


def _read_with_open3d(path: Path, declared: int, scratch: Path, *, progress: Progress | None = None) -> Spilled:
    """In the contained child: Open3D's read, checked and spilled for the parent."""
    import open3d as o3d

    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    if progress is not None:
        progress.update(f"parsing {path.name}", 0.0)
    try:
        cloud = o3d.t.io.read_point_cloud(path)
    except RuntimeError as error:
        raise ScanError(path, f"Open3D cannot read it: {_plain(error)}") from None
    if "positions" not in cloud.point:
        raise ScanError(path, f"Open3D could not read the {declared:,} points its header declares")
    xyz = cloud.point.positions.numpy()
    if len(xyz) != declared:
        raise ScanError(path, f"Open3D read {len(xyz):,} of the {declared:,} points its header declares")
    rgb = cloud.point.colors.numpy() if "colors" in cloud.point else None
    scale = None
    if rgb is not None and np.issubdtype(rgb.dtype, np.floating):  # 0–1 or 0–255: decided once for the file
        scale = 1.0 if np.nanmax(rgb, initial=0.0) <= 1.0 else 255.0
    with Spill(scratch) as spill:
        for start in range(0, len(xyz), CHUNK_POINTS):  # chunk by chunk: no second whole copy in the child
            rows = slice(start, start + CHUNK_POINTS)
            channels = None if rgb is None else tuple(colour_to_uint8(rgb[rows, k], scale) for k in range(3))
            spill.append(Chunk(xyz[rows, 0], xyz[rows, 1], xyz[rows, 2], channels))
        return spill.close()


def _plain(error: Exception) -> str:
    """Open3D's message without its colour codes and source location."""
    text = re.sub(r"\x1b\[[0-9;]*m", "", str(error)).strip()
    return (text.splitlines() or [type(error).__name__])[-1][:200]
