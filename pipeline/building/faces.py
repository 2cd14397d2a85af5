"""Wall faces of each room, and the two faces of one partition (issue 11).

A face is the part of a wall surface one room sees. Its points are those its room's stations saw in a thin
ring just outside the room's free floor, between the room's floor and ceiling: furniture stands inside the
ring and makes no face, and the far side of a partition is outside it. Planes come from sequential RANSAC on
those points (as in `pipeline.walls`, refitted by least squares, on all points when a read of full-density
points is given); extents are judged on the band just below the ceiling (20 cm), which a face must fill over
at least half its width, so a cabinet that hides a wall's lower part neither cuts the face in two nor
shortens it, and a cupboard's front is no face. Faces of two rooms that are parallel, face away
from each other, lie a partition's thickness apart and overlap along their length are one wall's two sides.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from pipeline.box_read import BoxRead
from pipeline.building.rooms import Room
from pipeline.models import BuildingParams
from pipeline.walls import (
    Wall,
    Z,
    _coverage,
    _distance,
    _extent,
    _Line,
    _merge,
    _pieces,
    _ransac_lines,
    _refit,
    _snap_corners,
)

_RANSAC_POINTS = 30_000
"""A room's ring points are thinned to this many for RANSAC; every plane is then refitted on all of them."""
_MARGIN_M = 0.05
"""Points this close to the room's floor or ceiling are left out of face fits (corners)."""


def ring_points(points: np.ndarray, station: np.ndarray, room: Room, params: BuildingParams) -> np.ndarray:
    """(n, 3) as `points` (float32, half of what a room's task would carry in float64): the points of the sample
    `points` its room's stations saw in the ring just outside its free floor, between its floor and ceiling (none
    when either is unknown): what its faces are fitted on."""
    floor_z, ceiling_z = room.floor_z, room.ceiling_z
    if floor_z is None or ceiling_z is None:
        return np.zeros((0, 3), points.dtype)
    ring_cells = max(1, int(np.ceil(params.ring_m / room.grid.cell_m)))
    square = ndimage.generate_binary_structure(2, 2)  # square corners: the ring holds the room's corners too
    ring = ndimage.binary_dilation(room.mask, square, iterations=ring_cells) & ~room.mask
    chosen = (points[:, 2] > floor_z + _MARGIN_M) & (points[:, 2] < ceiling_z - _MARGIN_M)
    if room.stations:
        chosen &= np.isin(station, room.stations)
    chosen[chosen] = room.grid.lookup(ring, points[chosen])
    return points[chosen]


@dataclass(frozen=True)
class RoomTask:
    """One room's faces as a task: its ring points (`ring_points`), and where full-density points are read (a
    `StoreBoxes` on a cluster)."""

    near: np.ndarray
    room: Room
    params: BuildingParams
    read: BoxRead | None


def faces_of_room(task: RoomTask) -> list[Wall]:
    """`faces_in_ring` of a task: what a worker runs."""
    return faces_in_ring(task.near, task.room, task.params, task.read)


def faces_in_ring(near: np.ndarray, room: Room, params: BuildingParams, read: BoxRead | None = None) -> list[Wall]:
    """The faces of one room (ids unset) from its ring points `near`, refitted on `read`'s points when given,
    their heights from the room's own floor and ceiling."""
    wall_params = params.walls
    if len(near) < 200:
        return []
    near = near.astype(np.float64)
    take = np.linspace(0, len(near) - 1, min(len(near), _RANSAC_POINTS)).astype(np.int64)
    lines, _ = _ransac_lines(near[take], wall_params, len(take))
    xy = (np.ascontiguousarray(near[:, 0]), np.ascontiguousarray(near[:, 1]))
    lines = _merge([_refit(xy, line, wall_params.ransac_distance_m) for line in _merge(lines, wall_params)],
                   wall_params)
    faces = []
    unclaimed = np.ones(len(near), bool)
    for line in sorted(lines, key=lambda candidate: -candidate.support):
        faces.extend(_faces_on(line, near, xy, unclaimed, room, params))
    if read is not None:
        faces = [_refit_full(face, room, read, params) for face in faces]
    for face in faces:
        face.storey, face.room = room.storey, room.id
    return _snap_corners(_reach_hidden_corners(faces, room))


_HIDDEN_REACH_M = 2.5
"""How far a face end is carried to the crossing face of its room over a stretch the scans never saw."""
_SNAP_M = 0.1
"""A face meeting an end within this makes it a corner already (`_snap_corners` moves it onto the line)."""


def _reach_hidden_corners(faces: list[Wall], room: Room, inset_m: float = 0.3) -> list[Wall]:
    """Carry each face end to the crossing face it would meet, when the wall evidently runs on up to there.

    Something standing against a wall up to the ceiling (a solid flight of stairs, a built-in cupboard) hides its
    end from every station, so the points stop short of the corner; the wall still runs on to the crossing wall.
    An end goes to the nearest face of the room (at any angle) whose plane its line meets within
    `_HIDDEN_REACH_M` and which itself reaches to within that of the meeting point, and only when that face
    crosses it at ≥ 60° (not a chamfer), no face already meets the end itself, and the room lies in front of the
    stretch (a strip `inset_m`, twice or five times that inside holds some of its floor) and not behind it (the
    strip `inset_m` outside holds none): a face that really ends, at a reflex corner of an L-shaped room, keeps
    its end. Ends are judged as they were found, so carrying one end never carries another further.
    """
    ends = [(float(face.u @ face.origin), float(face.u @ face.origin) + face.width) for face in faces]
    carried = []
    for k, face in enumerate(faces):
        start, stop = ends[k]
        meetings = []  # (distance beyond the end, which end, where, square to the face)
        for j, other in enumerate(faces):
            crossing = float(other.normal @ face.u)
            if j == k or abs(crossing) < np.sin(np.deg2rad(20)):
                continue
            t = (other.offset - face.offset * float(other.normal @ face.normal)) / crossing
            if not _reaches(other, ends[j], face.normal * face.offset + face.u * t):
                continue
            square = abs(crossing) >= np.sin(np.deg2rad(60))
            meetings += [(start - t, "start", t, square), (t - stop, "stop", t, square)]
        new = {"start": start, "stop": stop}
        for end in ("start", "stop"):
            near = [m for m in meetings if m[1] == end and -_SNAP_M <= m[0] <= _HIDDEN_REACH_M]
            if not near:
                continue
            beyond, _, t, square = min(near)
            low, high = (t, start) if end == "start" else (stop, t)
            if beyond > _SNAP_M and square and _runs_on(face, room, low, high, inset_m):
                new[end] = t
        carried.append((new["start"], new["stop"]))
    for face, (start, stop) in zip(faces, carried):
        face.origin = face.normal * face.offset + face.u * start + Z * face.origin[2]
        face.width = stop - start
    return faces


def _reaches(face: Wall, ends: tuple[float, float], corner: np.ndarray) -> bool:
    """Whether `face` (spanning `ends` along its u) comes within `_HIDDEN_REACH_M` of the point `corner`."""
    along = float(face.u @ corner)
    return ends[0] - _HIDDEN_REACH_M <= along <= ends[1] + _HIDDEN_REACH_M


def _runs_on(face: Wall, room: Room, low: float, high: float, inset_m: float) -> bool:
    """Whether the room lies in front of the stretch [low, high] along `face` and not behind it."""
    t = np.linspace(low, high, max(2, int(np.ceil((high - low) / room.grid.cell_m))))
    line = t[:, None] * face.u[None, :2] + (face.normal * face.offset)[None, :2]
    front = max(room.grid.lookup(room.mask, line + depth * face.normal[None, :2]).mean()
                for depth in (inset_m, 2 * inset_m, 5 * inset_m))  # what hides the end may stand 1.5 m deep
    behind = room.grid.lookup(room.mask, line - inset_m * face.normal[None, :2]).mean()
    return bool(front >= 0.25 and behind == 0)


def _faces_on(line: _Line, near: np.ndarray, xy: tuple[np.ndarray, np.ndarray], unclaimed: np.ndarray, room: Room,
              params: BuildingParams) -> list[Wall]:
    """The faces along one plane of the room (one per stretch without long gaps); claims their points."""
    assert room.floor_z is not None and room.ceiling_z is not None
    wall_params = params.walls
    distance = _distance(xy, line)
    on_plane = np.flatnonzero(unclaimed & (np.abs(distance) < wall_params.ransac_distance_m / 2))
    if len(on_plane) < 100:
        return []
    normal = np.array([line.normal[0], line.normal[1], 0.0])
    along = np.cross(Z, normal)
    u = near[on_plane, :2] @ along[:2]
    faces = []
    for piece in _pieces(u, wall_params.max_gap_m):
        members = on_plane[piece]
        z = near[members, 2]
        top = z > room.ceiling_z - params.face_top_m
        if top.sum() < 20:
            continue  # furniture, a stair, a railing, a cupboard: it does not reach the ceiling
        start, stop = _extent(u[piece][top])
        if stop - start < wall_params.min_width_m or _columns(u[piece][top], start, stop) < 0.5:
            continue
        inside = (u[piece] >= start) & (u[piece] <= stop)
        if _coverage(u[piece][inside], z[inside], start, stop) < params.face_coverage:
            continue
        sign = _into_room(line, start, stop, along, room)
        if sign == 0:
            continue  # the room is on neither side: a plane crossing the ring
        wall_normal, wall_along = normal * sign, along * sign
        left = start if sign > 0 else -stop
        origin = wall_normal * (line.offset * sign) + wall_along * left + Z * room.floor_z
        unclaimed[members] = False
        residual = distance[members].astype(np.float64)
        faces.append(Wall(origin, wall_normal, stop - start, float(room.ceiling_z - room.floor_z), len(members),
                          float(np.sqrt(np.mean(residual**2)))))
    return faces


def _columns(u: np.ndarray, start: float, stop: float, cell_m: float = 0.1) -> float:
    """Share of the 10 cm columns of [start, stop] that hold a point."""
    columns = max(1, int(np.ceil((stop - start) / cell_m)))
    return len(np.unique(np.clip(((u - start) / cell_m).astype(int), 0, columns - 1))) / columns


def _into_room(line: _Line, start: float, stop: float, along: np.ndarray, room: Room, step_m: float = 0.3
               ) -> int:
    """+1 if the room lies on the side the line's normal points to, −1 on the other, 0 if on neither."""
    t = np.linspace(start, stop, 9)[1:-1]
    foot = line.offset * line.normal[None, :] + t[:, None] * along[None, :2]
    ahead = room.grid.lookup(room.mask, foot + step_m * line.normal).sum()
    behind = room.grid.lookup(room.mask, foot - step_m * line.normal).sum()
    return 1 if ahead > behind else -1 if behind > ahead else 0


def _refit_full(face: Wall, room: Room, read: BoxRead, params: BuildingParams) -> Wall:
    """The face's plane refitted on all points its room saw near it (the plan points are a sample)."""
    assert room.floor_z is not None and room.ceiling_z is not None
    reach = params.walls.ransac_distance_m
    ends = np.array([face.origin, face.origin + face.u * face.width])
    low = np.append(ends[:, :2].min(axis=0) - reach, room.floor_z + _MARGIN_M)
    high = np.append(ends[:, :2].max(axis=0) + reach, room.ceiling_z - _MARGIN_M)
    points = read(low, high)
    s, _, depth = face.frame.to_wall(points.xyz)
    close = np.flatnonzero((np.abs(depth) < reach) & (s > 0) & (s < face.width))
    if room.stations:
        close = close[np.isin(points.station[close], room.stations)]
    xyz = points.xyz[close]
    if len(xyz) < 100:
        return face
    xy = (np.ascontiguousarray(xyz[:, 0]), np.ascontiguousarray(xyz[:, 1]))
    line = _Line(face.normal[:2], face.offset, face.origin[:2] + face.u[:2] * face.width / 2, face.inliers)
    fitted = _refit(xy, line, reach)
    normal = np.append(fitted.normal, 0.0)
    start = float(face.u @ face.origin)
    along = np.cross(Z, normal)
    residual = _distance(xy, fitted)
    used = np.abs(residual) < reach / 4
    origin = normal * fitted.offset + along * start + Z * face.origin[2]
    return Wall(origin, normal, face.width, face.height, int(used.sum()),
                float(np.sqrt(np.mean(residual[used].astype(np.float64) ** 2))) if used.any() else face.rms_m)


def pair_faces(faces: list[Wall], params: BuildingParams) -> None:
    """Set `thickness` and `partner` on the two faces of each partition (faces of one storey, ids set)."""
    thinnest, thickest = params.thickness_m
    cos_limit = np.cos(np.deg2rad(params.walls.merge_angle_deg))
    best: dict[str, tuple[float, Wall, float]] = {}
    for k, face in enumerate(faces):
        for other in faces[k + 1:]:
            if other.room == face.room or other.storey != face.storey or face.normal @ other.normal > -cos_limit:
                continue
            overlap, thickness = _overlap(face, other)
            if overlap < params.min_overlap_m or not thinnest <= thickness <= thickest:
                continue
            for one, two in ((face, other), (other, face)):
                if one.id not in best or best[one.id][0] < overlap:
                    best[one.id] = (overlap, two, thickness)
    for face in faces:
        if face.id in best:
            _, other, thickness = best[face.id]
            face.partner, face.thickness = other.id, thickness


def _overlap(face: Wall, other: Wall) -> tuple[float, float]:
    """Length along `face` that `other` (facing the other way) covers, and the distance between their planes.

    The distance is each plane's distance from the other's point in the middle of the overlap, averaged
    (planes off parallel by a fraction of a degree give the same figure from both sides).
    """
    start = float(face.u @ face.origin)
    other_ends = [float(face.u @ other.origin), float(face.u @ (other.origin + other.u * other.width))]
    low, high = max(start, min(other_ends)), min(start + face.width, max(other_ends))
    on_face = face.origin + face.u * ((low + high) / 2 - start)
    ahead = float(other.normal @ on_face - other.offset)  # negative: face's plane is behind other's
    on_other = on_face - other.normal * ahead
    thickness = (-ahead - float(face.normal @ on_other - face.offset)) / 2
    return high - low, thickness
