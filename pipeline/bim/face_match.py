"""Which design wall faces a scan's walls lie on under a rigid transform, and how much of each.

Both sides are vertical rectangles: a scanned wall (DESIGN.md §3 frame: `origin` bottom-left seen from the room,
`u` along, `normal` into the room) and a design wall face (`pipeline.bim.surfaces.PlanarFaces`: plane, extent
along `u = Z × normal` and in height; its normal points out of the wall's solid, so into the room too). A wall
lies on a face when their normals agree, its ends are within a distance of the face's plane, and their extents
overlap; the area it covers there is the overlap of the two rectangles. Computed for all walls × faces at once
(numpy broadcasting), so scoring a transform costs a few milliseconds for hundreds of faces.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from pipeline.bim.surfaces import PlanarFaces
from pipeline.geometry import WallFrame

VERTICAL_SINE = np.sin(np.deg2rad(5.0))
"""A scanned wall whose normal is further than 5° from horizontal is no wall to align."""
CHUNK_PAIRS = 2_000_000
"""Walls × faces computed at once (a federated site of 10,000s of faces is done in slices of walls)."""


@dataclass(frozen=True)
class ScanFaces:
    """A project's scanned walls as arrays (scan frame, metres); walls that are not vertical are kept, flagged."""

    ids: tuple[str, ...]
    origin: np.ndarray
    """(W, 3) bottom-left corner seen from the room."""
    u: np.ndarray
    """(W, 3) unit, along the wall to the right seen from the room."""
    v: np.ndarray
    """(W, 3) unit, up the wall."""
    normal: np.ndarray
    """(W, 3) unit, into the room."""
    width: np.ndarray
    """(W,) metres."""
    height: np.ndarray
    """(W,) metres."""

    @classmethod
    def of(cls, walls: Sequence[Mapping[str, Any] | Any]) -> ScanFaces:
        """From detections-file wall dicts (DESIGN.md §4.4) or `WallRecord`s; a wall without an id gets `W<k>`."""
        frames = [WallFrame.from_wall(wall) for wall in walls]

        def field(wall: Mapping[str, Any] | Any, name: str) -> Any:
            return wall.get(name) if isinstance(wall, Mapping) else getattr(wall, name, None)

        ids = tuple(str(field(wall, "id") or f"W{k + 1}") for k, wall in enumerate(walls))
        def stack(values: list[np.ndarray]) -> np.ndarray:
            return np.array(values, float).reshape(-1, 3)

        return cls(ids, stack([f.origin for f in frames]), stack([f.u for f in frames]),
                   stack([f.v for f in frames]), stack([f.normal for f in frames]),
                   np.array([float(field(wall, "width")) for wall in walls], float).reshape(-1),
                   np.array([float(field(wall, "height")) for wall in walls], float).reshape(-1))

    @property
    def area(self) -> np.ndarray:
        """(W,) m²."""
        return self.width * self.height

    @property
    def vertical(self) -> np.ndarray:
        """(W,) bool: the walls that take part in alignment."""
        return np.abs(self.normal[:, 2]) < VERTICAL_SINE

    def __len__(self) -> int:
        return len(self.ids)

    def subset(self, index: np.ndarray) -> ScanFaces:
        """The walls at `index` (an integer array), in that order."""
        return ScanFaces(tuple(self.ids[k] for k in index), self.origin[index], self.u[index], self.v[index],
                         self.normal[index], self.width[index], self.height[index])

    def samples(self, along: int = 9, up: int = 3) -> np.ndarray:
        """(W, along·up, 3) points on each wall's face, a grid inset half a step from its edges, scan frame."""
        s = (np.arange(along) + 0.5) / along
        t = (np.arange(up) + 0.5) / up
        grid_s, grid_t = (a.ravel() for a in np.meshgrid(s, t))
        return (self.origin[:, None] + (grid_s[None, :, None] * self.width[:, None, None]) * self.u[:, None]
                + (grid_t[None, :, None] * self.height[:, None, None]) * self.v[:, None])


@dataclass(frozen=True)
class Overlaps:
    """Walls × faces under one transform: where each wall lies on each face."""

    on: np.ndarray
    """(W, F) bool: normals within the angle, ends within the distance, extents overlapping."""
    length: np.ndarray
    """(W, F) metres of overlap along the face."""
    height: np.ndarray
    """(W, F) metres of overlap in height (the wall's height when heights are ignored)."""
    distance: np.ndarray
    """(W, F) metres: the larger |signed distance| of the overlap's two ends from the face's plane."""
    bottom_gap: np.ndarray
    """(W, F) metres: the face's bottom minus the moved wall's bottom (what a z shift would close)."""

    @property
    def area(self) -> np.ndarray:
        """(W, F) m² of each wall on each face (zero where it is not on it)."""
        return np.where(self.on, self.length * self.height, 0.0)

    def covered(self, walls: ScanFaces) -> np.ndarray:
        """(W,) m² of each wall on some face, at most its own area (faces of one plane may overlap)."""
        return np.minimum(self.area.sum(axis=1), walls.area)


def overlaps(matrix: np.ndarray, walls: ScanFaces, faces: PlanarFaces, *, distance_m: float, angle_deg: float,
             use_height: bool = True) -> Overlaps:
    """Where the walls, moved by `matrix` (4, 4), lie on the design's faces.

    Args:
        matrix: scans → design, rigid.
        walls: the scanned walls (scan frame); walls that are not vertical lie on nothing.
        faces: the design's vertical wall faces.
        distance_m: how far a wall's ends may be from a face's plane.
        angle_deg: how far its normal may be from the face's.
        use_height: False: ignore heights (a plan-only score, before z is known); `height` is the wall's.
    """
    step = max(1, CHUNK_PAIRS // max(1, len(faces)))
    if len(walls) <= step:
        return _overlaps(matrix, walls, faces, distance_m, angle_deg, use_height)
    parts = [_overlaps(matrix, walls.subset(np.arange(k, min(k + step, len(walls)))), faces, distance_m, angle_deg,
                       use_height) for k in range(0, len(walls), step)]
    return Overlaps(*(np.concatenate([getattr(p, name) for p in parts]) for name in
                      ("on", "length", "height", "distance", "bottom_gap")))


def _overlaps(matrix: np.ndarray, walls: ScanFaces, faces: PlanarFaces, distance_m: float, angle_deg: float,
              use_height: bool) -> Overlaps:
    rotation, shift = matrix[:3, :3], matrix[:3, 3]
    origin = walls.origin @ rotation.T + shift
    u, normal = walls.u @ rotation.T, walls.normal @ rotation.T
    face_u = faces.u
    cosine = normal @ faces.normal.T
    start = origin @ face_u.T  # (W, F): the wall's ends in the face's `u` coordinate
    step = u @ face_u.T  # along-face length per metre of wall (≈ ±1 when the normals agree)
    end = start + walls.width[:, None] * step
    low, high = np.minimum(start, end), np.maximum(start, end)
    clip_low = np.maximum(low, faces.s_range[None, :, 0])
    clip_high = np.minimum(high, faces.s_range[None, :, 1])
    length = clip_high - clip_low
    # signed distance along the wall is linear in the face coordinate: evaluate it at the overlap's two ends
    at_origin = origin @ faces.normal.T - faces.offset[None]
    slope = np.divide(u @ faces.normal.T, step, out=np.zeros_like(step), where=np.abs(step) > 1e-6)
    distance = np.maximum(np.abs(at_origin + (clip_low - start) * slope),
                          np.abs(at_origin + (clip_high - start) * slope))
    bottom = origin[:, 2:3]
    if use_height:
        top = bottom + walls.height[:, None] * (walls.v @ rotation.T)[:, 2:3]
        height = np.minimum(top, faces.z_range[None, :, 1]) - np.maximum(bottom, faces.z_range[None, :, 0])
    else:
        height = np.broadcast_to(walls.height[:, None], length.shape)
    on = ((cosine >= np.cos(np.deg2rad(angle_deg))) & (length > 0) & (height > 0) & (distance <= distance_m)
          & walls.vertical[:, None])
    return Overlaps(on, length, height, distance, faces.z_range[None, :, 0] - bottom)
