"""E57 reader via pye57: every scan of the file, its pose applied and its scanner origin kept.

E57 scans are stored in their scanner's frame with a pose to the file's world frame, so the scanner sits at
the pose's translation. Cartesian or spherical coordinates; points flagged invalid are dropped and counted.
Colour channels are scaled by the file's colour limits (8 or 16 bit).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pye57

from pipeline.errors import ScanError
from pipeline.io.cloud import CHUNK_POINTS, Chunk, ScanSource, colour_to_uint8

_COLOURS = ("colorRed", "colorGreen", "colorBlue")
_CARTESIAN = {"cartesianX", "cartesianY", "cartesianZ"}
_SPHERICAL = {"sphericalRange", "sphericalAzimuth", "sphericalElevation"}


def open_e57(path: Path) -> list[ScanSource]:
    try:
        e57 = pye57.E57(str(path))
        count = e57.scan_count
    except Exception as error:  # libe57 raises its own exception types, not exported for matching
        raise ScanError(path, f"not a readable E57 file: {_first_line(error)}") from None
    if count == 0:
        raise ScanError(path, "E57 file holds no scans")
    return [_source(path, e57, index, count) for index in range(count)]


def _source(path: Path, e57: pye57.E57, index: int, count: int) -> ScanSource:
    header = e57.get_header(index)
    fields = set(header.point_fields)
    name = path.name if count == 1 else f"{path.name}#{index}"
    if not (_CARTESIAN <= fields or _SPHERICAL <= fields):
        raise ScanError(path, f"scan {index} has neither cartesian nor spherical coordinates")
    has_colour = set(_COLOURS) <= fields
    pose = None
    if header.has_pose():
        pose = np.eye(4)
        pose[:3, :3] = header.rotation_matrix
        pose[:3, 3] = header.translation
    return ScanSource(
        name=name,
        path=path,
        expected_points=header.point_count,
        has_colour=has_colour,
        chunks=_chunks(path, e57, index, has_colour),
        pose=pose,
        origin=None if pose is not None else np.zeros(3),
    )


def _chunks(path: Path, e57: pye57.E57, index: int, has_colour: bool) -> Iterator[Chunk]:
    try:
        data = e57.read_scan_raw(index, ignore_unsupported_fields=True)
    except Exception as error:  # truncated compressed vectors surface as libe57 errors
        raise ScanError(path, f"scan {index} cannot be read: {_first_line(error)}") from None
    if _CARTESIAN <= set(data):
        x, y, z = data["cartesianX"], data["cartesianY"], data["cartesianZ"]
        invalid = data.get("cartesianInvalidState")
    else:  # E57 spherical: azimuth about +Z from +X, elevation from the XY plane
        r, azimuth, elevation = data["sphericalRange"], data["sphericalAzimuth"], data["sphericalElevation"]
        x = r * np.cos(elevation) * np.cos(azimuth)
        y = r * np.cos(elevation) * np.sin(azimuth)
        z = r * np.sin(elevation)
        invalid = data.get("sphericalInvalidState")
    if invalid is not None and invalid.any():
        # Points flagged invalid carry no coordinates; they are dropped and counted like NaN ones.
        x = np.where(invalid != 0, np.nan, x)
    channels = None
    if has_colour:
        scale = _colour_scale(e57, index)
        channels = tuple(colour_to_uint8(data[c], scale) for c in _COLOURS)
    for start in range(0, len(x), CHUNK_POINTS):
        rows = slice(start, start + CHUNK_POINTS)
        yield Chunk(x[rows], y[rows], z[rows], None if channels is None else tuple(c[rows] for c in channels))


def _colour_scale(e57: pye57.E57, index: int) -> float:
    try:
        limits = e57.get_header(index)["colorLimits"]
        return float(limits["colorRedMaximum"].value()) or 255.0
    except Exception:  # colorLimits is optional in the standard; 8-bit is the common case
        return 255.0


def _first_line(error: Exception) -> str:
    return (str(error).strip().splitlines() or [type(error).__name__])[0]


def write_e57(path: Path, scans: list[tuple[np.ndarray, np.ndarray | None, np.ndarray | None]]) -> None:
    """Write (xyz in scanner frame, rgb uint8, 4×4 pose or None) scans; for round-trip tests and benchmarks."""
    from scipy.spatial.transform import Rotation

    with pye57.E57(str(path), mode="w") as e57:
        for xyz, rgb, pose in scans:
            data = {"cartesianX": xyz[:, 0], "cartesianY": xyz[:, 1], "cartesianZ": xyz[:, 2]}
            if rgb is not None:
                data |= {c: rgb[:, k].astype(np.uint8) for k, c in enumerate(_COLOURS)}
            kwargs = {}
            if pose is not None:
                x, y, z, w = Rotation.from_matrix(pose[:3, :3]).as_quat()
                kwargs = {"rotation": np.array([w, x, y, z]), "translation": pose[:3, 3]}
            e57.write_scan_raw(data, **kwargs)
