"""PLY reader (binary little/big endian and ASCII; float or double; uchar, ushort or float colours) via plyfile.

Binary files are memory-mapped and converted chunk by chunk, so a 20 M-point file never sits in memory twice.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import plyfile

from pipeline.errors import ScanError
from pipeline.io.cloud import CHUNK_POINTS, Chunk, ScanSource, colour_to_uint8

_COLOUR_NAMES = (("red", "green", "blue"), ("r", "g", "b"), ("diffuse_red", "diffuse_green", "diffuse_blue"))


def open_ply(path: Path) -> list[ScanSource]:
    with open(path, "rb") as stream:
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
        except (ValueError, UnicodeDecodeError) as error:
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
    return [
        ScanSource(
            name=path.name,
            path=path,
            expected_points=vertex.count,
            has_colour=colour is not None,
            chunks=_chunks(vertex.data, colour),
        )
    ]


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
