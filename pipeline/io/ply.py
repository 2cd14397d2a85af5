"""PLY reader (binary little/big endian and ASCII; float or double; uchar, ushort or float colours) via plyfile.

Binary files are memory-mapped and converted chunk by chunk, so a 20 M-point file never sits in memory twice.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO

import numpy as np
import plyfile

from pipeline.errors import ScanError
from pipeline.io.cloud import CHUNK_POINTS, Chunk, ReadContext, ScanSource, colour_to_uint8, count_lines

_COLOUR_NAMES = (("red", "green", "blue"), ("r", "g", "b"), ("diffuse_red", "diffuse_green", "diffuse_blue"))


def open_ply(path: Path, context: ReadContext) -> list[ScanSource]:
    with open(path, "rb") as stream:
        _check_counts(path, _header(path, stream), stream.tell())
        stream.seek(0)
        try:
            ply = plyfile.PlyData.read(stream, mmap="r")
        except plyfile.PlyElementParseError as error:
            if error.message == "early end-of-file" and error.element is not None:
                raise ScanError(
                    path, f"file ends after {error.row or 0:,} of {error.element.count:,} points"
                ) from None
            raise ScanError(path, f"corrupt data: {error}") from None
        except plyfile.PlyHeaderParseError as error:
            raise ScanError(path, f"not a valid PLY header: {error}") from None
        except (ValueError, UnicodeDecodeError, OverflowError) as error:
            raise ScanError(path, f"corrupt data: {error}") from None
        data_end = None if stream.closed else stream.tell()  # plyfile closes ASCII streams
    if "vertex" not in ply:
        raise ScanError(path, "no 'vertex' element")
    vertex = ply["vertex"]
    names = {p.name for p in vertex.properties}
    if not {"x", "y", "z"} <= names:
        raise ScanError(path, "vertex element has no x, y, z properties")
    if not ply.text and data_end is not None:
        extra = os.path.getsize(path) - data_end
        if extra > 0:
            raise ScanError(
                path,
                f"header declares {vertex.count:,} points but the file holds {extra:,} bytes more: "
                "header and data disagree",
            )
    colour = next((c for c in _COLOUR_NAMES if set(c) <= names), None)
    _check_scalar(path, vertex, ("x", "y", "z", *(colour or ())))
    return [
        ScanSource(
            name=path.name,
            path=path,
            expected_points=vertex.count,
            has_colour=colour is not None,
            chunks=_chunks(vertex.data, colour),
        )
    ]


def _header(path: Path, stream: BinaryIO) -> plyfile.PlyData:
    """The header alone, so its counts can be checked against the file before plyfile allocates for them."""
    try:
        return plyfile.PlyData._parse_header(stream)  # plyfile's own parser; read() would also load the data
    except plyfile.PlyHeaderParseError as error:
        raise ScanError(path, f"not a valid PLY header: {error}") from None
    except (ValueError, UnicodeDecodeError) as error:
        raise ScanError(path, f"not a valid PLY header: {error}") from None


def _check_counts(path: Path, header: plyfile.PlyData, data_start: int) -> None:
    """Refuse counts the file cannot hold (truncation, or a header lie of 2^63) and data the header leaves out."""
    for element in header.elements:
        if element.count < 0:
            raise ScanError(path, f"not a valid PLY header: element {element.name!r} has {element.count} rows")
    vertices = header["vertex"].count if "vertex" in header else 0
    if header.text:
        lines = count_lines(path, data_start)
        expected = sum(element.count for element in header.elements)
        if lines < expected:
            raise ScanError(path, f"file ends after {min(lines, vertices):,} of {vertices:,} points")
        if lines > expected:
            raise ScanError(path, f"header declares {vertices:,} points but the file holds {lines - expected:,} "
                                  "lines more: header and data disagree")
        return
    available = os.path.getsize(path) - data_start
    needed = sum(element.count * _smallest_row(element) for element in header.elements)
    if needed > available and "vertex" in header:
        row = _smallest_row(header["vertex"])
        raise ScanError(path, f"file ends after {min(vertices, available // max(row, 1)):,} of {vertices:,} points")


def _check_scalar(path: Path, vertex: plyfile.PlyElement, used: tuple[str, ...]) -> None:
    """Coordinates and colours are one number per point: a list property would reach numpy as objects."""
    for prop in vertex.properties:
        if prop.name in used and isinstance(prop, plyfile.PlyListProperty):
            kind = "coordinates" if prop.name in ("x", "y", "z") else "colours"
            raise ScanError(path, f"property {prop.name} is a list; {kind} must be scalar numbers")


def _smallest_row(element: plyfile.PlyElement) -> int:
    """Bytes of one binary row, its lists taken as empty."""
    size = 0
    for prop in element.properties:
        if isinstance(prop, plyfile.PlyListProperty):
            size += np.dtype(prop.len_dtype).itemsize
        else:
            size += np.dtype(prop.val_dtype).itemsize
    return size


def _chunks(data: np.ndarray, colour: tuple[str, str, str] | None) -> Iterator[Chunk]:
    full_scale = None
    if colour is not None and np.issubdtype(data.dtype[colour[0]], np.floating):
        # Float colours are 0–1 or 0–255 for the whole file; decide once, not per chunk.
        full_scale = 1.0 if max(float(np.nanmax(data[c])) for c in colour) <= 1.0 else 255.0
    for start in range(0, len(data), CHUNK_POINTS):
        block = data[start : start + CHUNK_POINTS]
        channels = None
        if colour is not None:
            channels = tuple(colour_to_uint8(np.asarray(block[c]), full_scale) for c in colour)
        yield Chunk(np.asarray(block["x"]), np.asarray(block["y"]), np.asarray(block["z"]), channels)


def write_ply(path: Path, xyz: np.ndarray, rgb: np.ndarray | None = None, *, text: bool = False) -> None:
    """Write points (and uchar colours) as PLY; used by the example building and round-trip tests."""
    fields = [("x", xyz.dtype.str), ("y", xyz.dtype.str), ("z", xyz.dtype.str)]
    if rgb is not None:
        fields += [("red", rgb.dtype.str), ("green", rgb.dtype.str), ("blue", rgb.dtype.str)]
    rows = np.empty(len(xyz), dtype=fields)
    rows["x"], rows["y"], rows["z"] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    if rgb is not None:
        rows["red"], rows["green"], rows["blue"] = rgb[:, 0], rgb[:, 1], rgb[:, 2]
    element = plyfile.PlyElement.describe(rows, "vertex")
    plyfile.PlyData([element], text=text).write(str(path))
