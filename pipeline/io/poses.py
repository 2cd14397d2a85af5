"""`poses.json` next to scan files: registration given outside the files (DESIGN.md §4.2).

`{"scans": {"<file name>": {"pose": 4×4 row-major list, "origin": [x, y, z]}}}` — `pose` maps the file's
coordinates to the world frame, `origin` is the scanner position in the world frame; both optional.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, field_validator

from pipeline.errors import ScanError
from pipeline.models import read_json_model

POSES_FILE = "poses.json"


class ScanPose(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    pose: list[list[float]] | None = None
    """4×4 row-major, file frame → world."""
    origin: list[float] | None = None
    """Scanner position, world metres."""

    @field_validator("pose")
    @classmethod
    def _rigid(cls, pose: list[list[float]] | None) -> list[list[float]] | None:
        if pose is None:
            return None
        if len(pose) != 4 or any(len(row) != 4 for row in pose):
            raise ValueError(f"pose must be 4×4, got rows of {', '.join(str(len(row)) for row in pose) or 'none'}")
        matrix = np.asarray(pose, np.float64)
        if not np.isfinite(matrix).all():
            raise ValueError("pose holds NaN or infinite values")
        if not np.allclose(matrix[3], [0, 0, 0, 1]) or not np.allclose(
            matrix[:3, :3] @ matrix[:3, :3].T, np.eye(3), atol=1e-4
        ):
            raise ValueError("pose must be a rigid transform (orthonormal rotation, last row 0 0 0 1)")
        return pose

    @field_validator("origin")
    @classmethod
    def _point(cls, origin: list[float] | None) -> list[float] | None:
        if origin is not None and (len(origin) != 3 or not np.isfinite(origin).all()):
            raise ValueError("origin must be three finite numbers")
        return origin

    def matrix(self) -> np.ndarray | None:
        return None if self.pose is None else np.asarray(self.pose, np.float64)

    def origin_array(self) -> np.ndarray | None:
        return None if self.origin is None else np.asarray(self.origin, np.float64)


class PosesFile(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    scans: dict[str, ScanPose]


def read_poses(folder: Path) -> dict[str, ScanPose]:
    """The poses listed in `folder/poses.json`, keyed by file name; empty when there is no such file."""
    path = folder / POSES_FILE
    if not path.is_file():
        return {}
    return read_json_model(path, PosesFile, "poses file", refuse=ScanError).scans
