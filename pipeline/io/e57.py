"""E57 reader via pye57 (libE57): every scan of the file, its pose applied and its scanner origin kept.

libE57 is C++ and trusts the file's XML: a corrupt file can crash it, and a recordCount above the stored points
makes pye57 return uninitialised memory for the rest (inf bounds, or 6 GB for a lie of 4×10^8). So the whole
read runs in a child process (`pipeline.contained`) that streams each scan in chunks of `CHUNK_POINTS`, counts
what it really read against recordCount, and spills the points to a scratch file for the parent: nothing is
allocated for points that are not there.

E57 scans are stored in their scanner's frame with a pose to the file's world frame, so the scanner sits at
the pose's translation. Cartesian or spherical coordinates; points flagged invalid are dropped and counted.
Colour channels are scaled by the file's colour limits (8 or 16 bit).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pye57

from pipeline import contained
from pipeline.errors import ScanError, first_line
from pipeline.io.cloud import CHUNK_POINTS, Chunk, ReadContext, ScanSource, colour_to_uint8
from pipeline.io.e57_sections import stored_records
from pipeline.io.spill import Spill, Spilled, spilled_chunks
from pipeline.progress import Progress

_COLOURS = ("colorRed", "colorGreen", "colorBlue")
_CARTESIAN = ("cartesianX", "cartesianY", "cartesianZ")
_SPHERICAL = ("sphericalRange", "sphericalAzimuth", "sphericalElevation")


@dataclass(frozen=True)
class _ReadScan:
    """One scan as the child read it."""

    name: str
    pose: np.ndarray | None
    spilled: Spilled


def open_e57(path: Path, context: ReadContext) -> list[ScanSource]:
    contained.preload("pipeline.io")  # its imports once in the forkserver, not in every child
    scans = contained.run_contained(_read_file, path, context.scratch, path=path, reader="libE57",
                                    progress=context.progress)
    return [
        ScanSource(
            name=scan.name,
            path=path,
            expected_points=scan.spilled.count,
            has_colour=scan.spilled.has_colour,
            chunks=spilled_chunks(scan.spilled),
            pose=scan.pose,
            origin=None if scan.pose is not None else np.zeros(3),
        )
        for scan in scans
    ]


def _read_file(path: Path, scratch: Path, *, progress: Progress | None = None) -> list[_ReadScan]:
    """In the contained child: every scan of the file, streamed into spill files."""
    try:
        e57 = pye57.E57(os.fsencode(path))  # bytes: a name that is not UTF-8 still opens
        count = e57.scan_count
    except Exception as error:  # libe57 raises its own exception types, not exported for matching
        raise ScanError(path, f"not a readable E57 file: {first_line(error)}") from None
    if count == 0:
        raise ScanError(path, "E57 file holds no scans")
    with e57:
        return [_read_scan(path, e57, index, count, scratch, progress) for index in range(count)]


def _read_scan(path: Path, e57: pye57.E57, index: int, count: int, scratch: Path,
               progress: Progress | None) -> _ReadScan:
    name = path.name if count == 1 else f"{path.name}#{index}"
    try:
        header = e57.get_header(index)
        fields = set(header.point_fields)
        declared = int(header.point_count)
        pose = None
        if header.has_pose():
            pose = np.eye(4)
            pose[:3, :3] = header.rotation_matrix
            pose[:3, 3] = header.translation
    except Exception as error:  # a scan node missing what the standard requires
        raise ScanError(path, f"scan {index} has a corrupt header: {first_line(error)}") from None
    coordinates = _CARTESIAN if set(_CARTESIAN) <= fields else _SPHERICAL if set(_SPHERICAL) <= fields else None
    if coordinates is None:
        raise ScanError(path, f"scan {index} has neither cartesian nor spherical coordinates")
    if pose is not None and not np.isfinite(pose).all():
        raise ScanError(path, f"scan {index} has a pose with NaN or infinite values")
    invalid = "cartesianInvalidState" if coordinates == _CARTESIAN else "sphericalInvalidState"
    names = [*coordinates, *([invalid] if invalid in fields else []),
             *(_COLOURS if set(_COLOURS) <= fields else [])]
    stored = _stored_records(path, index)
    if stored is not None and stored > declared:
        raise ScanError(path, f"scan {index}: recordCount is {declared:,} but the file stores at least {stored:,} "
                              "points: header and data disagree")
    with Spill(scratch / f"scan{index}.points") as spill:
        read = _stream(path, e57, header, index, names, spill, declared, progress)
        if read < declared:
            raise ScanError(path, f"scan {index}: file ends after {read:,} of {declared:,} points")
        return _ReadScan(name, pose, spill.close())


def _stored_records(path: Path, index: int) -> int | None:
    try:
        return stored_records(path, index)
    except Exception:  # noqa: BLE001 - a layout this check cannot follow: libE57 has parsed it, read as it says
        return None


def _stream(path: Path, e57: pye57.E57, header: pye57.ScanHeader, index: int, names: list[str], spill: Spill,
            declared: int, progress: Progress | None) -> int:
    """Read chunk by chunk until the data ends; the count read, whatever recordCount said."""
    scale = _colour_scale(e57, index)
    read = 0
    try:
        data, buffers = e57.make_buffers(names, max(1, min(CHUNK_POINTS, declared)))
        reader = header.points.reader(buffers)
    except Exception as error:  # libe57 refuses a prototype it cannot read into these buffers
        raise ScanError(path, f"scan {index} cannot be read: {first_line(error)}") from None
    try:
        while read < declared and (rows := reader.read()) > 0:
            spill.append(_chunk({name: column[:rows] for name, column in data.items()}, scale))
            read += rows
            if progress is not None:
                progress.update(f"decoding {path.name}", read / declared)
    except Exception as error:  # truncated or corrupt compressed vectors surface as libe57 errors
        raise ScanError(path, f"scan {index} breaks after {read:,} of {declared:,} points: "
                              f"{first_line(error)}") from None
    finally:
        reader.close()
    return read


def _chunk(data: dict[str, np.ndarray], scale: float) -> Chunk:
    if "cartesianX" in data:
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
    if "colorRed" in data:
        channels = tuple(colour_to_uint8(data[c], scale) for c in _COLOURS)
    return Chunk(x, y, z, channels)


def _colour_scale(e57: pye57.E57, index: int) -> float:
    try:
        limits = e57.get_header(index)["colorLimits"]
        return float(limits["colorRedMaximum"].value()) or 255.0
    except Exception:  # colorLimits is optional in the standard; 8-bit is the common case
        return 255.0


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
