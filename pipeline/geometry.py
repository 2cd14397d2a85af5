"""The wall frame (DESIGN.md §3, §4.4) and offsets measured along a wall's face.

A wall is seen as a person in the room sees it: `s` runs along it to the right, `t` up from its bottom edge,
`depth` out of it toward the room. Every stage, the review app and the BIM writers go between those
coordinates and the world through one `WallFrame` instead of redoing `origin + u·s + v·t` on dicts.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

Z_UP = np.array([0.0, 0.0, 1.0])


class _WallLike(Protocol):
    origin: Any
    u: Any
    v: Any
    normal: Any


def _vector(value: Any) -> np.ndarray:
    vector = np.array(value, dtype=float).reshape(3)
    vector.setflags(write=False)
    return vector


@dataclass(frozen=True, eq=False)
class WallFrame:
    """An orthonormal frame on a wall plane, world metres (or the project's local frame, if built from it).

    `u × v = normal`, as the wall records are written; not checked here. Arrays are read-only float64;
    equality is identity (compare the arrays if needed).
    """

    origin: np.ndarray
    """(3,) bottom-left corner of the wall seen from the room."""
    u: np.ndarray
    """(3,) unit, horizontal, to the right seen from the room."""
    v: np.ndarray
    """(3,) unit, up the wall (Z for vertical walls)."""
    normal: np.ndarray
    """(3,) unit, out of the wall into the room."""

    def __post_init__(self) -> None:
        for name in ("origin", "u", "v", "normal"):
            object.__setattr__(self, name, _vector(getattr(self, name)))

    @classmethod
    def from_wall(cls, wall: Mapping[str, Any] | _WallLike) -> WallFrame:
        """The frame of a wall record: a detections-file wall dict (DESIGN.md §4.4) or a `WallRecord`.

        Args:
            wall: with `origin`, `u`, `normal` (world metres) and optionally `v` (default Z up).
        """
        if isinstance(wall, Mapping):
            origin, u, v, normal = wall["origin"], wall["u"], wall.get("v"), wall["normal"]
        else:
            origin, u, v, normal = wall.origin, wall.u, wall.v, wall.normal
        return cls(origin, u, Z_UP if v is None else v, normal)

    @classmethod
    def vertical(cls, origin: np.ndarray, normal: np.ndarray) -> WallFrame:
        """The frame of a vertical wall from its corner and horizontal normal: `u = Z × normal`, `v = Z`."""
        normal = _vector(normal)
        # Z × normal written out: np.cross costs ~0.5 ms, and a tile store read asks every face's frame per tile
        return cls(origin, np.array([-normal[1], normal[0], 0.0]), Z_UP, normal)

    @property
    def rotation(self) -> np.ndarray:
        """(3, 3) columns `u`, `v`, `normal`: `world = origin + rotation @ (s, t, depth)`."""
        return np.column_stack([self.u, self.v, self.normal])

    def translated(self, shift: np.ndarray) -> WallFrame:
        """The same frame with its origin moved by `shift` (3,), e.g. world → project-local: `-offset`."""
        return WallFrame(self.origin + np.asarray(shift, float), self.u, self.v, self.normal)

    def to_world(self, s: npt.ArrayLike, t: npt.ArrayLike, depth: npt.ArrayLike = 0.0) -> np.ndarray:
        """Points at wall coordinates `s`, `t`, `depth` (metres; any shapes that broadcast together).

        Returns:
            (..., 3) float64 world points, `...` the broadcast shape of the arguments.
        """
        s, t, depth = np.broadcast_arrays(np.asarray(s, float), np.asarray(t, float), np.asarray(depth, float))
        return self.origin + s[..., None] * self.u + t[..., None] * self.v + depth[..., None] * self.normal

    def to_wall(self, points: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Wall coordinates of `points` (..., 3): `s` along, `t` up, `depth` toward the room, each (...,).

        Float32 points are computed in float32 (clouds of millions of points), anything else in float64.
        """
        relative = self._relative(points)
        return relative @ self.u.astype(relative.dtype), relative @ self.v.astype(relative.dtype), \
            relative @ self.normal.astype(relative.dtype)

    def to_plane(self, points: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """`s`, `t` of `to_wall(points)` without the depth: for points whose depths are known already."""
        relative = self._relative(points)
        return relative @ self.u.astype(relative.dtype), relative @ self.v.astype(relative.dtype)

    def _relative(self, points: npt.ArrayLike) -> np.ndarray:
        """`points` − origin, in float32 for float32 points (clouds), else float64."""
        array = np.asarray(points)
        return array - self.origin.astype(np.result_type(array.dtype, np.float32))

    def depth_of(self, points: npt.ArrayLike) -> np.ndarray:
        """Signed distance (...,) of `points` (..., 3) from the wall plane, + toward the room.

        Same as `to_wall(points)[2]` without a (..., 3) temporary: for whole clouds.
        """
        array = np.asarray(points)
        dtype = np.result_type(array.dtype, np.float32)
        return array @ self.normal.astype(dtype) - dtype.type(self.normal @ self.origin)

    def to_wall_offset(self, offset: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """A displacement `offset` (..., 3) in wall axes: `(ds, dt, ddepth)`, each (...,), metres."""
        array = np.asarray(offset, float)
        return array @ self.u, array @ self.v, array @ self.normal


def in_plane(offset: np.ndarray, wall: Mapping[str, Any] | None) -> np.ndarray:
    """`offset` (world metres) without its component along the wall's normal; unchanged without a wall.

    `wall` is a detections-file wall dict (DESIGN.md §4.4) or a truth object carrying only `normal`.
    """
    offset = np.asarray(offset, float)
    if wall is None:
        return offset
    normal = np.asarray(wall["normal"], float)
    return offset - (offset @ normal) * normal


def in_plane_distance(a: np.ndarray, b: np.ndarray, wall: Mapping[str, Any] | None) -> float:
    """Distance between two points along the wall's face, metres."""
    return float(np.linalg.norm(in_plane(np.subtract(a, b), wall)))


def rows_where(points: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """`points[keep]` for points (n, 3) and a mask (n,): np.take of the mask's indices is ~3× a boolean index on
    millions of points, for the same rows."""
    return np.take(points, np.flatnonzero(keep), axis=0)
