"""LAS / LAZ reader via laspy (lazrs backend for LAZ), chunked.

LAS stores colour as 16 bit, but many writers put 0–255 values in it; a file whose first chunk never exceeds
255 is taken as 8-bit.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import laspy
import numpy as np

from pipeline.errors import ScanError
from pipeline.io.cloud import CHUNK_POINTS, Chunk, ScanSource, Truncated, colour_to_uint8


def open_las(path: Path) -> list[ScanSource]:
    try:
        reader = laspy.open(path)
    except (laspy.errors.LaspyException, ValueError, OSError) as error:
        raise ScanError(path, f"not a readable LAS/LAZ file: {error}") from None
    header = reader.header
    has_colour = "red" in header.point_format.dimension_names
    return [
        ScanSource(
            name=path.name,
            path=path,
            expected_points=int(header.point_count),
            has_colour=has_colour,
            chunks=_chunks(reader, has_colour),
        )
    ]


def _chunks(reader: laspy.LasReader, has_colour: bool) -> Iterator[Chunk]:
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
                read += len(points)
                yield Chunk(np.asarray(points.x), np.asarray(points.y), np.asarray(points.z), channels)
        except (laspy.errors.LaspyException, ValueError, OSError, RuntimeError):
            raise Truncated(read) from None
    if read < reader.header.point_count:
        raise Truncated(read)
