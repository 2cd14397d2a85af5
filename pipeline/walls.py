"""Structural segmentation (DESIGN.md §3.1): floor, ceiling and walls with their frames.

Method: normals on a random subsample split it into horizontal and vertical surface points. Floor and ceiling
are the lowest and highest strong peaks of the horizontal points' heights. Walls come from sequential RANSAC
(Open3D `segment_plane`) on the vertical points; each plane is then refitted by least squares on *all*
points of the cloud near it (RANSAC on millions of points is slow; one numpy refit is not), coplanar pieces
are merged, and a plane is cut where it has a long gap without points. A wall must be at least
`min_width_m` wide and reach up to near the ceiling, which rules out doors, cabinets and radiators. Its
normal points toward the scanners that saw it (a vote over its points' stations), so its frame shows the
wall as a person in the room sees it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pipeline.geometry import WallFrame
from pipeline.io import Scan
from pipeline.models import WallParams, WallRecord
from pipeline.progress import Progress

if TYPE_CHECKING:
    import open3d as o3d

    from pipeline.box_read import BoxRead
    from pipeline.building import Room, Storey
    from pipeline.distributed import Cluster, Connection

Z = np.array([0.0, 0.0, 1.0])
_HEIGHT_MARGIN_M = 0.05
"""Points this close to floor or ceiling are left out of wall fits (corners)."""


@dataclass
class Wall:
    """A wall in the project's local frame."""

    origin: np.ndarray
    """(3,) bottom-left corner seen from the room."""
    normal: np.ndarray
    """(3,) horizontal, into the room."""
    width: float
    height: float
    inliers: int
    rms_m: float
    id: str = ""
    storey: str | None = None
    room: str | None = None
    thickness: float | None = None
    """Metres, when the face on the wall's other side was seen (`partner`)."""
    partner: str | None = None
    building: str | None = None
    """Of a survey of several buildings (`pipeline.building.regions`), else None."""

    @property
    def frame(self) -> WallFrame:
        """The wall's frame in the local frame (`u = Z × normal`, `v = Z`)."""
        return WallFrame.vertical(self.origin, self.normal)

    @property
    def u(self) -> np.ndarray:
        """(3,) along the wall, to the right seen from the room."""
        return self.frame.u

    @property
    def offset(self) -> float:
        """Plane equation: normal · p = offset."""
        return float(self.normal @ self.origin)

    def record(self, world_offset: np.ndarray) -> WallRecord:
        return WallRecord(
            id=self.id,
            origin=_triple(self.origin + world_offset),
            u=_triple(self.u),
            normal=_triple(self.normal),
            width=round(self.width, 4),
            height=round(self.height, 4),
            inliers=self.inliers,
            rms_mm=round(self.rms_m * 1000, 2),
            storey=self.storey,
            room=self.room,
            building=self.building,
            thickness=None if self.thickness is None else round(self.thickness, 4),
            partner=self.partner,
        )


def _triple(vector: np.ndarray) -> tuple[float, float, float]:
    return float(vector[0]), float(vector[1]), float(vector[2])


@dataclass
class Segmentation:
    floor_z: float | None
    """Local metres; in a building of several rooms, the lowest storey's floor (each wall has its own)."""
    ceiling_z: float | None
    """Local metres; in a building, the highest storey's ceiling."""
    walls: list[Wall]
    warnings: list[str] = field(default_factory=list)
    storeys: list[Storey] = field(default_factory=list)
    """Empty for a single room (then `floor_z`, `ceiling_z` bound every wall)."""
    rooms: list[Room] = field(default_factory=list)


@dataclass(frozen=True)
class _Line:
    """A vertical plane seen from above: unit normal (nx, ny) and offset, n · (x, y) = c."""

    normal: np.ndarray
    offset: float
    centre: np.ndarray
    """(2,) mean of the points that support it: where coplanarity is judged."""
    support: int


def merged_cloud(scans: list[Scan]) -> tuple[np.ndarray, np.ndarray]:
    """All points (N, 3) float32 and the index of the scan each came from (N,) uint16."""
    xyz = np.concatenate([np.asarray(s.xyz) for s in scans]) if scans else np.zeros((0, 3), np.float32)
    station = np.repeat(np.arange(len(scans), dtype=np.uint16), [s.n_points for s in scans])
    return xyz, station


def segment_walls(scans: list[Scan], params: WallParams | None = None, progress: Progress | None = None, *,
                  cloud: tuple[np.ndarray, np.ndarray] | None = None) -> Segmentation:
    """Floor, ceiling and walls of the scans; problems are returned as warnings, not raised.

    Args:
        scans: registered scans, local frame (float32 `xyz`, metres); scanner origins orient the walls.
        params: RANSAC, merging and wall-size thresholds (default: `WallParams()`).
        progress: told each stage with the fraction done.
        cloud: `merged_cloud(scans)` when the caller has made it (it images the walls from it too).

    Returns:
        Floor and ceiling heights (local metres, None when not found), the walls (local frame, ids W1… in
        a fixed order) and warnings.
    """
    import open3d as o3d

    from pipeline.box_read import scans_boxes

    params = params or WallParams()
    xyz, station = merged_cloud(scans) if cloud is None else cloud
    if len(xyz) < 1000:
        return Segmentation(None, None, [], [f"too few points to find walls ({len(xyz):,})"])
    origins = np.array([np.full(3, np.nan) if s.origin is None else s.origin for s in scans])
    take = np.random.default_rng(params.seed).choice(len(xyz), min(len(xyz), RAW_SAMPLE_POINTS), replace=False)
    take.sort()

    building = segment_as_building(np.take(xyz, take, axis=0), station[take], origins, params, progress,
                                   scans_boxes(scans))
    if building is not None:
        return building
    rng = np.random.default_rng(params.seed)
    sample = np.sort(rng.choice(len(xyz), size=min(len(xyz), params.sample_points), replace=False))
    sub = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(xyz[sample].astype(np.float64)))
    sub.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(16))
    normals = np.asarray(sub.normals)
    points = np.asarray(sub.points)
    _report(progress, "floor and ceiling", 0.2)
    floor_z, ceiling_z = _floor_and_ceiling(xyz, points[np.abs(normals[:, 2]) > np.cos(np.deg2rad(10))])
    warnings = []
    if floor_z is None:
        warnings.append("no floor found: wall heights come from the wall points alone")
    if ceiling_z is None:
        warnings.append("no ceiling found: wall heights come from the wall points alone")
    low = (floor_z if floor_z is not None else points[:, 2].min()) + _HEIGHT_MARGIN_M
    high = (ceiling_z if ceiling_z is not None else points[:, 2].max()) - _HEIGHT_MARGIN_M
    vertical = (np.abs(normals[:, 2]) < np.sin(np.deg2rad(45))) & (  # steep: walls and planes to report
        points[:, 2] > low) & (points[:, 2] < high)
    _report(progress, "wall planes", 0.4)
    lines, tilted = _ransac_lines(points[vertical], params, len(sample))
    if tilted:
        warnings.append(f"{tilted} large plane(s) more than {params.max_tilt_deg:g}° from vertical were not "
                        "taken as walls")
    # Only points between floor and ceiling support walls: the passes over the cloud below skip the rest.
    in_height = np.flatnonzero((xyz[:, 2] > low) & (xyz[:, 2] < high))
    between, seen_by = np.take(xyz, in_height, axis=0), station[in_height]  # np.take: ~2× a fancy index
    xy = (np.ascontiguousarray(between[:, 0]), np.ascontiguousarray(between[:, 1]))
    lines = [_refit(xy, line, params.ransac_distance_m) for line in _merge(lines, params)]
    lines = _merge(lines, params)
    _report(progress, "wall extents", 0.7)
    walls = []
    unclaimed = np.ones(len(between), bool)  # each point supports one wall: the best supported plane near it
    for line in sorted(lines, key=lambda candidate: -candidate.support):
        walls.extend(_walls_on(line, between, xy, unclaimed, seen_by, origins, floor_z, ceiling_z, params,
                               cloud=xyz))
    walls = _name(_snap_corners(walls))
    if not walls:
        warnings.append("no wall found: no vertical plane is wide enough and reaches the ceiling")
    _report(progress, "walls found", 1.0)
    return Segmentation(floor_z, ceiling_z, walls, warnings)


RAW_SAMPLE_POINTS = 2_000_000
"""Points drawn at random from scans in memory (scan files, a room segmented in memory) for storeys and rooms: a
tile store's sample is its even overview instead (`building_sample_points`)."""


def building_sample_points(params: WallParams) -> int:
    """Points of a tile store's sample (its overview) storeys and rooms are found on."""
    from pipeline.building import building_params

    return building_params(params).plan_points


def segment_as_building(sample: np.ndarray, seen_by: np.ndarray, origins: np.ndarray, params: WallParams,
                        progress: Progress | None, read: BoxRead, *, always: bool = False,
                        cluster: Cluster | Connection | None = None, reads: Sequence[Path] = ()
                        ) -> Segmentation | None:
    """The faces of each room (`pipeline.building`) when the scans hold more than one storey or room, else None.

    Storeys and rooms are found on `sample` (points and the station of each); each face is refitted on the
    full-density points `read(low, high)` gives of its box, so the caller decides where those come from (the
    cloud in memory, or a tile store). `always`: a single room too (too large to segment in memory). `cluster`,
    `reads`: each room's faces as a task there (`segment_building`).
    """
    from pipeline.building import building_params, find_layout, segment_building

    settings = building_params(params)
    layout = find_layout(sample, seen_by, origins, settings)
    if layout.single_room and not always:
        return None
    found = segment_building(sample, seen_by, origins, settings, progress, read=read, layout=layout,
                             cluster=cluster, reads=reads)
    floors = [s.floor_z for s in found.storeys]
    ceilings = [s.ceiling_z for s in found.storeys if s.ceiling_z is not None]
    return Segmentation(min(floors), max(ceilings) if ceilings else None, found.walls, found.warnings,
                        found.storeys, found.rooms)


def _report(progress: Progress | None, stage: str, fraction: float) -> None:
    if progress is not None:
        progress.update(stage, fraction)


def _floor_and_ceiling(xyz: np.ndarray, horizontal: np.ndarray) -> tuple[float | None, float | None]:
    """Lowest and highest height holding at least 10 % of the horizontal points, refined on the full cloud."""
    if len(horizontal) < 100:
        return None, None
    z = horizontal[:, 2]
    bins = np.arange(z.min() - 0.01, z.max() + 0.02, 0.01)
    counts, edges = np.histogram(z, bins)
    strong = np.flatnonzero(counts >= 0.1 * counts.sum())
    if len(strong) == 0:
        return None, None
    refine = []
    for k in (strong[0], strong[-1]):
        centre = (edges[k] + edges[k + 1]) / 2
        near = horizontal[np.abs(z - centre) < 0.02, 2]
        refine.append(float(np.median(near)))
    floor_z, ceiling_z = refine
    if ceiling_z - floor_z < 1.5:  # one horizontal surface only: floor if scanners stand above it
        return floor_z, None
    return floor_z, ceiling_z


_RANSAC_SCORED = 20_000
"""Plane hypotheses are scored on at most this many of the remaining points (every k-th: the same every run);
the plane found then takes its inliers among all of them and is polished there (`_polished`), so only the
search is thinned, not the fit."""


def _ransac_lines(points: np.ndarray, params: WallParams, sampled: int) -> tuple[list[_Line], int]:
    """Sequential RANSAC: the largest plane, its inliers removed, again, until only clutter remains."""
    import open3d as o3d

    o3d.utility.random.seed(params.seed)
    remaining = points
    lines, tilted = [], 0
    minimum = max(200, int(params.min_inlier_fraction * sampled))
    for _ in range(40):
        if len(remaining) < minimum:
            break
        step = max(1, -(-len(remaining) // _RANSAC_SCORED))
        scored = remaining[::step]
        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(scored))
        plane, found = _largest_plane(cloud, len(scored), params.ransac_distance_m, params.ransac_iterations)
        if len(found) * step < minimum:
            break
        near = np.flatnonzero(np.abs(remaining @ plane[:3] + plane[3]) < params.ransac_distance_m)
        normal, inliers = _polished(remaining, np.asarray(plane[:3]), near, params.ransac_distance_m)
        if abs(normal[2]) > np.sin(np.deg2rad(params.max_tilt_deg)):
            tilted += len(inliers) > 20 * minimum
        else:
            flat = normal[:2] / np.linalg.norm(normal[:2])
            chosen = remaining[inliers, :2]
            centre = chosen.mean(axis=0)
            lines.append(_Line(flat, float(np.median(chosen @ flat)), centre, len(inliers)))
        keep = np.ones(len(remaining), bool)
        keep[inliers] = False
        remaining = remaining[keep]
    return lines, tilted


_RANSAC_ROUND = 100
"""Plane hypotheses tried in one `segment_plane` call before the stopping rule is checked."""
_RANSAC_CONFIDENCE = 0.99999999
"""Chance of having drawn one all-inlier sample of the best plane when the search stops (Open3D's default)."""


def _largest_plane(cloud: o3d.geometry.PointCloud, n_points: int, distance_m: float, iterations: int
                   ) -> tuple[np.ndarray, list[int]]:
    """Open3D's RANSAC plane with its adaptive stop taken between rounds of full searches.

    `segment_plane` stops early by the same rule, but checks it while its threads race, so how many hypotheses
    it tries, and the plane it returns, change from run to run with the same seed (a 1.8 m face of the
    example building came and went). Each round here tries all its hypotheses (`probability=1`: the same
    plane for the same seed), and rounds stop once the best plane's inlier share w makes a miss in the
    hypotheses tried unlikely: (1 − w³)^tried < 1 − confidence.
    """
    best: tuple[np.ndarray, list[int]] | None = None
    tried = 0
    while tried < iterations:
        hypotheses = min(_RANSAC_ROUND, iterations - tried)
        plane, inliers = cloud.segment_plane(distance_m, 3, hypotheses, probability=1.0)
        tried += hypotheses
        if best is None or len(inliers) > len(best[1]):
            best = (np.asarray(plane), inliers)
        share = len(best[1]) / n_points
        if share >= 1 or tried * np.log1p(-share**3) <= np.log1p(-_RANSAC_CONFIDENCE):
            break
    assert best is not None
    return best


def _polished(points: np.ndarray, normal: np.ndarray, inliers: list[int] | np.ndarray, distance_m: float,
              rounds: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """A RANSAC plane refitted to its inliers and its inliers taken again, a few times (locally optimised
    RANSAC): the best of three-point hypotheses on a short wall can lean a few degrees and hold only part of it
    (a 1.8 m face was found as two planes 2.4° either way of it, and then lost)."""
    chosen = np.asarray(inliers)
    for _ in range(rounds):
        inlying = points[chosen]
        centre = inlying.mean(axis=0)
        fitted = np.linalg.svd(inlying - centre, full_matrices=False)[2][-1]
        normal = fitted if fitted @ normal >= 0 else -fitted
        widened = np.flatnonzero(np.abs((points - centre) @ normal) < distance_m)
        if len(widened) <= len(chosen):
            break
        chosen = widened
    return normal / np.linalg.norm(normal), chosen


_REFIT_POINTS = 250_000
"""At most this many of a plane's near points are fitted: an evenly spaced selection of them (every k-th in the
cloud's order, so the same every run). A wall's 2 mm range noise averages to 0.01 mm over as many: the example
corridor's walls moved under 0.1 mm and 1e-5 in their normals, the example buildings' faces were found as before,
and fitting the other million points of a corridor wall had cost 0.2 s of CPU a plane."""


def _refit(xy: tuple[np.ndarray, np.ndarray], line: _Line, distance_m: float) -> _Line:
    """Least-squares (PCA) line through the points `xy` near the plane, tightened twice to shed clutter.

    One pass over the points picks those near the RANSAC plane; the tighter passes work on at most
    `_REFIT_POINTS` of those. `support` counts all the points within the tightest band (scaled back up).
    """
    distance = _distance(xy, line)
    near = np.flatnonzero(np.abs(distance, out=distance) < distance_m)
    step = max(1, -(-len(near) // _REFIT_POINTS))
    near = near[::step]
    points = np.column_stack([xy[0][near], xy[1][near]]).astype(np.float64)
    for threshold in (distance_m, distance_m / 2, distance_m / 4):
        points = np.compress(np.abs(points @ line.normal - line.offset) < threshold, points, axis=0)  # ~3× a mask
        if len(points) < 100:
            return line
        centre = points.mean(axis=0)
        _, vectors = np.linalg.eigh(np.cov((points - centre).T))
        normal = vectors[:, 0] * (1 if vectors[:, 0] @ line.normal >= 0 else -1)
        line = _Line(normal, float(normal @ centre), centre, len(points) * step)
    return line


def _distance(xy: tuple[np.ndarray, np.ndarray], line: _Line) -> np.ndarray:
    """Signed distance of every point to a vertical plane, in float32 (cloud coordinates are float32)."""
    nx, ny = np.float32(line.normal[0]), np.float32(line.normal[1])
    distance = xy[0] * nx
    distance += xy[1] * ny  # in place: the same sums, a pass over millions of points without two temporaries
    distance -= np.float32(line.offset)
    return distance


def _merge(lines: list[_Line], params: WallParams) -> list[_Line]:
    """Coplanar pieces (the same wall seen again, or split by a door) become one plane: the best supported."""
    merged: list[_Line] = []
    cos_limit = np.cos(np.deg2rad(params.merge_angle_deg))
    for line in sorted(lines, key=lambda candidate: -candidate.support):
        if not any(abs(line.normal @ kept.normal) >= cos_limit
                   and abs(kept.normal @ line.centre - kept.offset) < params.merge_offset_m
                   and abs(line.normal @ kept.centre - line.offset) < params.merge_offset_m for kept in merged):
            merged.append(line)
    return merged


def _walls_on(line: _Line, xyz: np.ndarray, xy: tuple[np.ndarray, np.ndarray], unclaimed: np.ndarray,
              station: np.ndarray, origins: np.ndarray, floor_z: float | None, ceiling_z: float | None,
              params: WallParams, *, cloud: np.ndarray) -> list[Wall]:
    """The walls along one plane (one per stretch without long gaps) among the points `xyz` (`xy` their
    columns, `station` theirs) not yet claimed; claims the points they use. `cloud`: every point, to orient
    a wall when no scanner position is known."""
    normal = np.array([line.normal[0], line.normal[1], 0.0])
    distance = _distance(xy, line)
    on_plane = np.abs(distance) < params.ransac_distance_m / 2
    near = np.flatnonzero(unclaimed & on_plane)
    if len(near) < 100:
        return []
    along = np.cross(Z, normal)
    u = xy[0][near] * along[0] + xy[1][near] * along[1]
    walls = []
    for piece in _pieces(u, params.max_gap_m):
        members = near[piece]
        start, stop = _extent(u[piece])
        if stop - start < params.min_width_m:
            continue
        z = xyz[members, 2]
        top = float(np.percentile(z, 99.5))
        if ceiling_z is not None and top < ceiling_z - params.ceiling_reach_m:
            continue
        if _coverage(u[piece], z, start, stop) < params.min_coverage:
            continue  # a patch (radiator, cabinet front) joined to the walls it touches by thin corner strips
        sign = _facing(xyz, station, members, origins, normal, cloud)
        wall_normal = normal * sign
        wall_along = along * sign  # flipping the normal flips u: the left end becomes the right one
        left = start if sign > 0 else -stop
        bottom = floor_z if floor_z is not None else float(np.percentile(z, 0.5))
        ceiling = ceiling_z if ceiling_z is not None else top
        origin = wall_normal * (line.offset * sign) + wall_along * left + Z * bottom
        unclaimed[members] = False
        residual = distance[members].astype(np.float64)
        walls.append(Wall(origin, wall_normal, stop - start, float(ceiling - bottom), len(members),
                          float(np.sqrt(np.mean(residual**2)))))
    return walls


def _snap_corners(walls: list[Wall], reach_m: float = 0.1) -> list[Wall]:
    """Move each wall end found within `reach_m` of a crossing wall to the exact line where the planes meet.

    Point-based ends scatter by the range noise; the intersection of two fitted planes is sub-millimetre.
    """
    for wall in walls:
        start = float(wall.u @ wall.origin)
        stop = start + wall.width
        for other in walls:
            if other is wall or abs(other.normal @ wall.normal) > np.cos(np.deg2rad(30)):
                continue
            # point on wall's line at u = t:  wall.offset * n + t * u;  on other's plane: n_o · p = offset_o
            t = (other.offset - wall.offset * float(other.normal @ wall.normal)) / float(other.normal @ wall.u)
            if abs(t - start) < reach_m:
                start = t
            elif abs(t - stop) < reach_m:
                stop = t
        wall.origin = wall.normal * wall.offset + wall.u * start + Z * wall.origin[2]
        wall.width = stop - start
    return walls


def _extent(u: np.ndarray) -> tuple[float, float]:
    """Ends of the wall: outermost 1 cm columns holding at least a tenth of a typical column's points."""
    edges = np.arange(u.min(), u.max() + 0.02, 0.01)
    counts, _ = np.histogram(u, edges)
    solid = np.flatnonzero(counts >= 0.1 * np.median(counts[counts > 0]))
    first, last = solid[0], solid[-1]
    start = float(u[(u >= edges[first]) & (u < edges[first + 1])].min())
    stop = float(u[(u >= edges[last]) & (u < edges[last + 1])].max())
    return start, stop


def _coverage(u: np.ndarray, z: np.ndarray, start: float, stop: float) -> float:
    """Fraction of 10 cm cells of the wall's span that hold points: high for a wall, low for a patch."""
    cells = 0.1
    columns = max(1, int(np.ceil((stop - start) / cells)))
    rows = max(1, int(np.ceil(np.ptp(z) / cells)))
    col = np.clip(((u - start) / cells).astype(int), 0, columns - 1)
    row = np.clip(((z - z.min()) / cells).astype(int), 0, rows - 1)
    return np.count_nonzero(np.bincount(row * columns + col, minlength=rows * columns)) / (rows * columns)


def _pieces(u: np.ndarray, max_gap: float) -> list[np.ndarray]:
    """Indices of `u` (ascending) split where consecutive sorted values leave a gap wider than `max_gap`.

    Without sorting (a plane holds millions of points): in bins `max_gap` wide no two neighbours are further
    apart than that, so a gap that wide lies between the last point of one occupied bin and the first of the
    next occupied one.
    """
    if len(u) == 0:
        return []
    low = float(u.min())
    bins = np.minimum(((u - low) / max_gap).astype(np.int64), int((float(u.max()) - low) / max_gap))
    first = np.full(int(bins.max()) + 1, np.inf)
    last = np.full(len(first), -np.inf)
    np.minimum.at(first, bins, u)
    np.maximum.at(last, bins, u)
    occupied = np.flatnonzero(np.isfinite(first))
    split = np.zeros(len(first), np.int64)
    split[occupied[1:]] = first[occupied[1:]] - last[occupied[:-1]] > max_gap
    piece = np.cumsum(split)[bins]
    return [np.flatnonzero(piece == k) for k in range(int(piece.max()) + 1)]


def _facing(xyz: np.ndarray, station: np.ndarray, members: np.ndarray, origins: np.ndarray, normal: np.ndarray,
            cloud: np.ndarray) -> float:
    """+1 if `normal` points toward the scanners that saw the points `members` of `xyz` (majority), else −1.

    A vote of 5,000 of them, evenly spaced, gathered alone (not the million points of a wall first)."""
    take = members[np.linspace(0, len(members) - 1, min(len(members), 5000)).astype(int)]
    points = np.take(xyz, take, axis=0)
    seen_from = origins[station[take]]
    known = np.isfinite(seen_from).all(axis=1)
    if known.any():
        votes = np.einsum("ij,j->i", seen_from[known] - points[known], normal)
        return 1.0 if np.sum(np.sign(votes)) >= 0 else -1.0
    centre = cloud[:: max(1, len(cloud) // 100_000)].mean(axis=0)
    return 1.0 if (centre - points.mean(axis=0)) @ normal >= 0 else -1.0


def _name(walls: list[Wall]) -> list[Wall]:
    """Ids W1… in a fixed order: by the direction the wall faces, then by its position along its normal."""
    def key(wall: Wall) -> tuple[int, float, float]:
        azimuth = int(round(np.degrees(np.arctan2(wall.normal[1], wall.normal[0])))) % 360
        return azimuth, round(wall.offset, 2), round(float(wall.u @ wall.origin), 2)

    ordered = sorted(walls, key=key)
    for k, wall in enumerate(ordered):
        wall.id = f"W{k + 1}"
    return ordered
