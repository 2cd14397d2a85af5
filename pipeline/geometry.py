"""Small wall-frame geometry shared by evaluation, review and Scan-vs-BIM: offsets measured along a wall's
face (a body's centre stands off the face, a detection's lies on it, so the normal component is dropped)."""

from __future__ import annotations

import numpy as np


def in_plane(offset: np.ndarray, wall: dict | None) -> np.ndarray:
    """`offset` (world metres) without its component along the wall's normal; unchanged without a wall."""
    offset = np.asarray(offset, float)
    if wall is None:
        return offset
    normal = np.asarray(wall["normal"], float)
    return offset - (offset @ normal) * normal


def in_plane_distance(a: np.ndarray, b: np.ndarray, wall: dict | None) -> float:
    """Distance between two points along the wall's face, metres."""
    return float(np.linalg.norm(in_plane(np.subtract(a, b), wall)))
