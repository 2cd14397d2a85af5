"""How many records an E57 scan's binary section really stores, from its packet sizes (ASTM E2807 §9–10).

libE57 reads exactly `recordCount` records and stops, so a count smaller than the data silently drops the rest.
The data packets say how many bytes each field's bytestream holds; with the field's bits per record (from the
prototype in the XML) that bounds the records stored. Only sizes are read here, never point values.
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import BinaryIO
from xml.etree import ElementTree

_NAMESPACE = "{http://www.astm.org/COMMIT/E57/2010-e57-v1.0}"
_DATA_PACKET = 1
_MAX_PACKETS = 1 << 22
"""A packet holds at most 64 KiB: more packets than this would be a file of hundreds of GB."""


class _Pages:
    """Logical bytes of an E57 file: each physical page ends with a 4-byte checksum the logical view skips."""

    def __init__(self, stream: BinaryIO, page: int) -> None:
        self.stream, self.page, self.payload = stream, page, page - 4

    def logical(self, physical: int) -> int:
        return (physical // self.page) * self.payload + physical % self.page

    def read(self, logical: int, size: int) -> bytes:
        out = bytearray()
        while len(out) < size:
            page, within = divmod(logical + len(out), self.payload)
            self.stream.seek(page * self.page + within)
            block = self.stream.read(min(self.payload - within, size - len(out)))
            if not block:
                raise EOFError("section runs past the end of the file")
            out += block
        return bytes(out)


def stored_records(path: Path, index: int) -> int | None:
    """A lower bound on the records scan `index` stores, or None where its layout gives no bound."""
    with open(path, "rb") as stream:
        _, _, _, _, xml_physical, xml_length, page = struct.unpack("<8sIIQQQQ", stream.read(48))
        pages = _Pages(stream, page)
        root = ElementTree.fromstring(pages.read(pages.logical(xml_physical), xml_length))
        scans = root.findall(f"{_NAMESPACE}data3D/{_NAMESPACE}vectorChild")
        points = scans[index].find(f"{_NAMESPACE}points")
        prototype = None if points is None else points.find(f"{_NAMESPACE}prototype")
        if points is None or prototype is None:
            raise ValueError("scan without points or prototype")
        layouts = [_layout(field) for field in prototype]
        totals = _bytestream_bytes(pages, pages.logical(int(points.get("fileOffset", "-1"))), len(layouts))
    bounds = [_least_records(8 * size, width, word)
              for size, (width, word) in zip(totals, layouts, strict=True) if width]
    return max(bounds, default=None)


def _least_records(bits: int, width: int, word: int) -> int:
    """The fewest records of `width` bits whose stream, flushed in whole `word`s, can be `bits` long.

    The last word holds at most `word - 1` bits of padding, so records × width ≥ bits − (word − 1).
    """
    return max(0, -(-(bits - (word - 1)) // width))


def _layout(field: ElementTree.Element) -> tuple[int, int]:
    """(bits per record, bits of the word the stream is flushed in) for a field; (0, 0) where unknown.

    libE57's bit-pack encoder keeps integers in the smallest of 8/16/32/64-bit registers that holds the field
    and writes whole registers at the end of the stream; floats are whole 32/64-bit values, never padded.
    """
    width = _bits(field)
    if field.get("type") == "Float":
        return width, width
    if not 0 < width <= 64:  # a constant, a string, or a range no E57 integer has
        return 0, 0
    return width, next(word for word in (8, 16, 32, 64) if width <= word)


def _bits(field: ElementTree.Element) -> int:
    """Bits one record takes in this field's bytestream; 0 where it cannot be told (strings, constants)."""
    kind = field.get("type")
    if kind == "Float":
        return 32 if field.get("precision") == "single" else 64
    if kind in ("Integer", "ScaledInteger"):
        span = int(field.get("maximum", "0")) - int(field.get("minimum", "0"))
        return max(0, span).bit_length()
    return 0


def _bytestream_bytes(pages: _Pages, section: int, streams: int) -> list[int]:
    """Bytes each field's bytestream holds over the data packets of the compressed-vector section."""
    section_id, length, data_physical = struct.unpack("<B7xQQ", pages.read(section, 24))
    if section_id != 1:
        raise ValueError("not a compressed-vector section")
    at, end = pages.logical(data_physical), section + length
    totals = [0] * streams
    for _ in range(_MAX_PACKETS):
        if at >= end:
            return totals
        kind, _, size_less_one, count = struct.unpack("<BBHH", pages.read(at, 6))
        if kind == _DATA_PACKET:
            if count != streams:
                raise ValueError("data packet and prototype disagree on the fields")
            for k, size in enumerate(struct.unpack(f"<{count}H", pages.read(at + 6, 2 * count))):
                totals[k] += size
        at += size_less_one + 1
    raise ValueError("too many packets")
