"""LAS / LAZ reader via laspy (lazrs backend for LAZ), chunked.

The fixed header is checked against the file's size before laspy reads anything: laspy would loop over a VLR
count of 2^31 for minutes, and an uncompressed file's point count must match its data exactly (a smaller count
would silently drop the rest). LAZ decompression is lazrs (Rust), which panics on some corrupt bodies, so it runs
in a child process (`pipeline.contained`) that spills the points to a scratch file; its chunk table must agree
with the declared count.

LAS stores colour as 16 bit, but many writers put 0–255 values in it; a file whose first chunk never exceeds
255 is taken as 8-bit.
"""

from __future__ import annotations

import io
import math
import os
import struct
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import laspy
import numpy as np

from pipeline import contained
from pipeline.errors import ScanError, first_line
from pipeline.io.cloud import (
    CHUNK_POINTS,
    Chunk,
    ReadContext,
    ScanSource,
    Truncated,
    before_done,
    colour_to_uint8,
)
from pipeline.io.spill import Spill, Spilled, spilled_chunks
from pipeline.progress import Progress

_RECORD_BYTES = (20, 28, 26, 34, 57, 63, 30, 36, 38, 59, 67)
"""Smallest record of point formats 0–10."""
_HEADER_BYTES = {0: 227, 1: 227, 2: 227, 3: 235, 4: 375}
"""Fixed header size of LAS 1.0–1.4."""
_VLR_HEADER_BYTES = 54
_EVLR_HEADER_BYTES = 60
_LAYERED_CHUNKED = 3
"""LASzip's compressor id for LAS 1.4's layered point formats 6–10."""


@dataclass(frozen=True)
class LasLayout:
    """What the fixed header says, every field checked against the file."""

    points: int
    compressed: bool
    point_start: int
    point_end: int
    """Where the point records must end: the first EVLR, internal waveform data, or the end of the file."""
    record_bytes: int


def open_las(path: Path, context: ReadContext) -> list[ScanSource]:
    layout = read_layout(path)
    if layout.compressed:
        contained.preload("pipeline.io")  # its imports once in the forkserver, not in every child
        spilled = contained.run_contained(
            _decompress, path, layout.points, context.scratch / "laz.points",
            path=path, reader="lazrs", progress=context.progress,
        )
        return [ScanSource(path.name, path, spilled.count, spilled.has_colour, spilled_chunks(spilled))]
    reader = _open(path)
    has_colour = "red" in reader.header.point_format.dimension_names
    return [ScanSource(path.name, path, layout.points, has_colour, _chunks(reader, has_colour))]


def read_layout(path: Path) -> LasLayout:
    """The fixed header, refused where it lies about the file (sizes, counts, version) before laspy reads it."""
    size = os.path.getsize(path)
    with open(path, "rb") as stream:
        head = stream.read(375)
    if head[:4] != b"LASF":
        raise ScanError(path, "not a LAS/LAZ file: it does not start with 'LASF'")
    if len(head) < _HEADER_BYTES[0]:
        raise ScanError(path, "not a readable LAS/LAZ file: the header is cut short")
    major, minor = head[24], head[25]
    if major != 1 or minor not in _HEADER_BYTES:
        raise ScanError(path, f"unsupported LAS version {major}.{minor} (1.0 to 1.4 are read)")
    header_bytes, point_start, vlrs, point_format, record_bytes = struct.unpack_from("<HIIBH", head, 94)
    if not _HEADER_BYTES[minor] <= header_bytes <= point_start <= size or len(head) < _HEADER_BYTES[minor]:
        raise ScanError(path, f"LAS header says its points start at byte {point_start:,} of {size:,}: header "
                              "and file disagree")
    if vlrs * _VLR_HEADER_BYTES > point_start - header_bytes:
        raise ScanError(path, f"LAS header declares {vlrs:,} VLRs, which cannot fit in the "
                              f"{point_start - header_bytes:,} bytes before the points")
    format_id = point_format & 0x3F
    if format_id >= len(_RECORD_BYTES) or record_bytes < _RECORD_BYTES[format_id]:
        raise ScanError(path, f"unsupported LAS point format {format_id} with {record_bytes}-byte records")
    points, by_return = _counts(head, minor)
    if by_return > points:
        raise ScanError(path, f"LAS header declares {points:,} points but {by_return:,} by return number: "
                              "header and data disagree")
    layout = LasLayout(points, bool(point_format & 0xC0), point_start,
                       _point_end(path, head, minor, point_start, size), record_bytes)
    if not layout.compressed:
        _check_uncompressed(path, layout)
    return layout


def _counts(head: bytes, minor: int) -> tuple[int, int]:
    """The declared point count and the sum of the per-return counts."""
    if minor >= 4:
        return struct.unpack_from("<Q", head, 247)[0], sum(struct.unpack_from("<15Q", head, 255))
    return struct.unpack_from("<I", head, 107)[0], sum(struct.unpack_from("<5I", head, 111))


def _point_end(path: Path, head: bytes, minor: int, point_start: int, size: int) -> int:
    end = size
    if minor >= 3:
        (waveform,) = struct.unpack_from("<Q", head, 227)
        internal_waveform = struct.unpack_from("<H", head, 6)[0] & 0x2
        if internal_waveform and point_start < waveform <= size:
            end = waveform
    if minor >= 4:
        evlr_start, evlrs = struct.unpack_from("<QI", head, 235)
        if evlrs:
            if not point_start <= evlr_start <= size or evlrs * _EVLR_HEADER_BYTES > size - evlr_start:
                raise ScanError(path, f"LAS header declares {evlrs:,} EVLRs at byte {evlr_start:,}, which the "
                                      f"{size:,}-byte file cannot hold")
            end = min(end, evlr_start)
    return end


def _check_uncompressed(path: Path, layout: LasLayout) -> None:
    available = layout.point_end - layout.point_start
    needed = layout.points * layout.record_bytes
    if available < needed:
        raise ScanError(path, f"file ends after {available // layout.record_bytes:,} of {layout.points:,} points")
    if available > needed:
        raise ScanError(path, f"header declares {layout.points:,} points but the file holds "
                              f"{available - needed:,} bytes more: header and data disagree")


def _open(path: Path) -> laspy.LasReader:
    try:
        return laspy.open(path)
    except Exception as error:  # laspy's header parsing raises struct, value or its own errors on corrupt files
        raise ScanError(path, f"not a readable LAS/LAZ file: {first_line(error)}") from None


def _decompress(path: Path, declared: int, scratch: Path, *, progress: Progress | None = None) -> Spilled:
    """In the contained child: every point decompressed by lazrs and spilled for the parent."""
    reader = _open(path)
    table = _check_chunk_table(path, reader, declared)
    has_colour = "red" in reader.header.point_format.dimension_names
    last = None if table is None else _LastChunk(table)
    with Spill(scratch) as spill:
        try:
            for chunk in _chunks(reader, has_colour, None if last is None else last.keep):
                spill.append(chunk)
                if progress is not None:
                    progress.update(f"decompressing {path.name}", before_done(spill.count, declared))
        except Truncated as end:
            raise ScanError(path, f"compressed data ends or breaks after {end.points_read:,} of "
                                  f"{declared:,} points") from None
        if last is not None and last.holds_more(path, reader.header.offset_to_point_data):
            raise ScanError(path, f"header declares {declared:,} points but its last compressed chunk holds more: "
                                  "header and data disagree")
        if progress is not None:
            progress.update(f"decompressing {path.name}", 1.0)
        return spill.close()


@dataclass(frozen=True)
class ChunkTable:
    """A LAZ file's chunk table, for a fixed chunk size."""

    vlr: Any
    """lazrs.LazVlr of the file."""
    entries: list[tuple[int, int]]
    """(points, bytes) of every chunk."""


class _LastChunk:
    """The raw records of a LAZ file's last chunk, to tell whether the header's count cut it short.

    LASzip's coding is deterministic: re-compressing the decoded records gives the stored bytes exactly. With
    fewer records than stored (a header count too small within the last chunk) the result is shorter and agrees
    with the stored bytes up to the coder's last few; a file from a coder that differs earlier is not judged.
    """

    def __init__(self, table: ChunkTable) -> None:
        self.table = table
        self.start = (len(table.entries) - 1) * table.vlr.chunk_size()
        self.parts: list[bytes] = []

    def keep(self, first: int, records: np.ndarray) -> None:
        if first + len(records) > self.start:
            self.parts.append(records[max(0, self.start - first) :].tobytes())

    def holds_more(self, path: Path, point_start: int) -> bool:
        import lazrs

        stored_bytes = self.table.entries[-1][1]
        with open(path, "rb") as stream:
            stream.seek(point_start + 8 + sum(size for _, size in self.table.entries[:-1]))
            stored = stream.read(stored_bytes)
        try:
            again = lazrs.compress_points(self.table.vlr, b"".join(self.parts), False)
            length = lazrs.read_chunk_table(io.BytesIO(again), self.table.vlr)[-1][1]
        except Exception:  # noqa: BLE001 - records lazrs cannot re-encode: no judgement
            return False
        coded = again[8 : 8 + length]
        return length < stored_bytes and coded[: length - 8] == stored[: length - 8]


def _check_chunk_table(path: Path, reader: laspy.LasReader, declared: int) -> ChunkTable | None:
    """LAZ chunks hold a fixed number of points (or list their counts): the table must fit the declared count.

    The table of a fixed chunk size comes back, for `_LastChunk` to check the count within the last chunk.
    """
    import lazrs

    record = next((v for v in reader.header.vlrs if isinstance(v, laspy.vlrs.known.LasZipVlr)), None)
    if record is None:
        raise ScanError(path, "LAZ file has no laszip VLR describing its compression")
    try:
        vlr = lazrs.LazVlr(record.record_data)
        with open(path, "rb") as stream:
            stream.seek(reader.header.offset_to_point_data)
            table = lazrs.read_chunk_table(stream, vlr)
    except Exception:  # noqa: BLE001 - a missing table (streamed writers) leaves decompression to find out
        return None
    if not table:
        return None
    layered = struct.unpack_from("<H", record.record_data)[0] == _LAYERED_CHUNKED
    if layered and not vlr.uses_variable_size_chunks():
        table = _layered_counts(path, reader, table)
    if layered or vlr.uses_variable_size_chunks():
        held = sum(count for count, _ in table)
        agree = held == declared
    else:
        held = len(table) * vlr.chunk_size()
        agree = len(table) == math.ceil(declared / vlr.chunk_size())
    if not agree:
        raise ScanError(path, f"header declares {declared:,} points but the file holds {len(table):,} compressed "
                              f"chunks (up to {held:,} points): header and data disagree")
    return None if layered or vlr.uses_variable_size_chunks() else ChunkTable(vlr, table)


def _layered_counts(path: Path, reader: laspy.LasReader,
                    table: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """(points, bytes) of each chunk of a layered (LAS 1.4 formats 6–10) LAZ, its points from the chunk itself.

    A layered chunk starts with its first point raw and then its point count: exact, where the table of a
    fixed chunk size only gives an upper bound and re-compressing the last chunk does not reproduce its bytes.
    """
    record = reader.header.point_format.size
    counts = []
    with open(path, "rb") as stream:
        start = reader.header.offset_to_point_data + 8
        for index, (_, size) in enumerate(table):
            stream.seek(start + record)
            raw = stream.read(4)
            if size < record + 4 or len(raw) < 4:
                raise ScanError(path, f"compressed chunk {index + 1:,} of {len(table):,} is too short to hold "
                                      "a point: header and data disagree")
            counts.append((struct.unpack("<I", raw)[0], size))
            start += size
    return counts


def _chunks(reader: laspy.LasReader, has_colour: bool,
            records: Callable[[int, np.ndarray], None] | None = None) -> Iterator[Chunk]:
    """Chunks of points; `records`, when given, also sees each chunk's raw records and its first index."""
    read = 0
    full_scale: int | None = None
    with reader:
        try:
            for points in reader.chunk_iterator(CHUNK_POINTS):
                if len(points) == 0:
                    break
                channels = None
                if has_colour:
                    raw = (np.asarray(points.red), np.asarray(points.green), np.asarray(points.blue))
                    if full_scale is None:
                        full_scale = 65535 if max(int(c.max(initial=0)) for c in raw) > 255 else 255
                    channels = tuple(colour_to_uint8(c, full_scale) for c in raw)
                if records is not None:
                    records(read, points.array)
                read += len(points)
                yield Chunk(np.asarray(points.x), np.asarray(points.y), np.asarray(points.z), channels)
        except Exception:  # laspy and lazrs raise their own, value or OS errors on data cut short or corrupt
            raise Truncated(read) from None
    if read < reader.header.point_count:
        raise Truncated(read)


