"""The rigid transform from the example's (scan) coordinates to the design's site coordinates.

A design lives in its own site frame (a survey grid, tens of metres and tens of degrees away from where the
scans were registered); everything the design writer writes passes through one `SiteFrame`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

_TOLERANCE = 1e-6


@dataclass(frozen=True)
class SiteFrame:
    matrix: np.ndarray
    """(4, 4) example → design: a rotation about Z and a translation, metres."""

    @classmethod
    def checked(cls, matrix: np.ndarray | None) -> SiteFrame:
        """The frame of `matrix` (None: identity).

        Raises:
            ValueError: `matrix` is not a 4×4 rigid transform that keeps Z up (a building's walls stay
                vertical).
        """
        if matrix is None:
            return cls(np.eye(4))
        array = np.asarray(matrix, float)
        if array.shape != (4, 4) or not np.isfinite(array).all():
            raise ValueError(f"frame must be a finite 4×4 matrix, not of shape {array.shape}")
        rotation = array[:3, :3]
        rigid = np.allclose(rotation.T @ rotation, np.eye(3), atol=_TOLERANCE) and np.linalg.det(rotation) > 0
        if not rigid or not np.allclose(array[3], [0, 0, 0, 1], atol=_TOLERANCE):
            raise ValueError("frame must be a rigid transform (a rotation and a translation)")
        if abs(rotation[2, 2] - 1.0) > _TOLERANCE:
            raise ValueError("frame must keep Z up (a rotation about Z only)")
        return cls(array)

    @classmethod
    def yawed(cls, yaw_deg: float, shift: tuple[float, float, float]) -> SiteFrame:
        """A rotation by `yaw_deg` about Z, then a translation by `shift` (metres)."""
        angle = np.radians(yaw_deg)
        matrix = np.eye(4)
        matrix[:2, :2] = [[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]]
        matrix[:3, 3] = shift
        return cls(matrix)

    def point(self, points: np.ndarray) -> np.ndarray:
        """`points` (..., 3) in design coordinates."""
        return np.asarray(points, float) @ self.matrix[:3, :3].T + self.matrix[:3, 3]

    def direction(self, vectors: np.ndarray) -> np.ndarray:
        """Directions `vectors` (..., 3) in design axes."""
        return np.asarray(vectors, float) @ self.matrix[:3, :3].T

    def height(self, z: float) -> float:
        """A height (a storey's elevation) in design coordinates."""
        return float(z + self.matrix[2, 3])
