"""PCD reader (ASCII, binary, binary_compressed) via Open3D's tensor reader.

Open3D reports a bad file only as a warning and an empty cloud, so the header is read here first: it gives the
declared point count (to word truncation as "ends after X of N points") and the VIEWPOINT, the sensor origin.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from pipeline.errors import ScanError
from pipeline.io.cloud import Chunk, ScanSource, colour_to_uint8

_HEADER_KEYS = ("VERSION", "FIELDS", "SIZE", "TYPE", "COUNT", "WIDTH", "HEIGHT", "VIEWPOINT", "POINTS", "DATA")
_DEFAULT_VIEWPOINT = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)


def open_pcd(path: Path) -> list[ScanSource]:
    header, data_offset = _read_header(path)
    declared = int(header.get("POINTS", ["0"])[0])
    fields = header.get("FIELDS", [])
    if not {"x", "y", "z"} <= set(fields):
        raise ScanError(path, "PCD header has no x, y, z fields")
    kind = header["DATA"][0].lower()
    if kind == "binary":
        sizes = [int(s) * int(c) for s, c in zip(header["SIZE"], header.get("COUNT", ["1"] * len(fields)))]
        available = (os.path.getsize(path) - data_offset) // max(sum(sizes), 1)
        if available < declared:
            raise ScanError(path, f"file ends after {available:,} of {declared:,} points")
    viewpoint = tuple(float(x) for x in header.get("VIEWPOINT", _DEFAULT_VIEWPOINT))
    origin = None if viewpoint == _DEFAULT_VIEWPOINT else np.asarray(viewpoint[:3], np.float64)
    has_colour = bool({"rgb", "rgba"} & set(fields))
    return [
        ScanSource(
            name=path.name,
            path=path,
            expected_points=declared,
            has_colour=has_colour,
            chunks=_chunks(path, declared, has_colour),
            origin=origin,
        )
    ]


def _read_header(path: Path) -> tuple[dict[str, list[str]], int]:
    header: dict[str, list[str]] = {}
    with open(path, "rb") as stream:
        for _ in range(64):
            raw = stream.readline()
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


def _chunks(path: Path, declared: int, has_colour: bool) -> Iterator[Chunk]:
    import open3d as o3d  # heavy to import; only PCD files need it

    cloud = o3d.t.io.read_point_cloud(str(path))
    if "positions" not in cloud.point:
        raise ScanError(path, f"Open3D could not read the {declared:,} points its header declares")
    xyz = cloud.point.positions.numpy()
    if len(xyz) < declared:
        raise ScanError(path, f"file ends after {len(xyz):,} of {declared:,} points")
    channels = None
    if has_colour and "colors" in cloud.point:
        rgb = cloud.point.colors.numpy()
        channels = tuple(colour_to_uint8(rgb[:, k]) for k in range(3))
    yield Chunk(xyz[:, 0], xyz[:, 1], xyz[:, 2], channels)
