"""Free-standing objects (issue 15, part 3), after the semantic-mapping seeds: the floor and the walls are
removed, what remains is clustered, and each cluster is boxed and recognised among the library's entries
marked `free_standing`.

Per storey, in pieces of at most `PIECE_M` a side (each read with a margin that holds whole any object centred in
it), points from its floor up to `top_m` are thinned to a voxel grid fixed in the frame (Open3D), the points on and
just behind every wall face are dropped, and the rest is clustered with Open3D's DBSCAN. A cluster is an object
when it stands on the floor, is larger than `min_size_m` and stands near a wall face. Its box is upright, its
height from the floor to its top, its footprint a rectangle of its plan points along an edge of their convex hull
(OpenCV): the one that leaves the points on its sides, since the minimum area is ambiguous for the L a scanner sees
of a front and one side; each side where a surface ends, not at a few stray returns past it. A long footprint
stands before the wall along its long side. A side no scanner saw (the back of a cabinet against a wall) leaves the
measured depth short, so once the cluster is recognised its depth is the entry's wherever the measured one is
shorter, grown toward the wall behind it (never through it). Recognition weighs the fit of the box to each entry's
size (width and height both ways, depth only when measured longer than the entry's) and the cluster's colour
against the entry's views (a library entry may have several: whichever side faced the scanners).
"""

from __future__ import annotations

import hashlib
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import open3d as o3d
from scipy.spatial import cKDTree

from pipeline import distributed
from pipeline.box_read import BoxRead, StoreBoxes
from pipeline.library import Library
from pipeline.models import Alternative, Detection, FreeStandingParams, LibraryEntry, OrientedBox
from pipeline.progress import Progress
from pipeline.project import Project
from pipeline.tiles import project_store
from pipeline.wallimages import WallSet
from pipeline.walls import Wall

PROGRESS_STAGE = "free-standing objects"

TOP_QUANTILE = 0.999
"""An object's top is this quantile of its heights, not the highest point: a few stray returns strung above a
desk (measured: 8 of 15,000 voxels) made it 4 cm taller."""

SURFACE_SHARE = 0.05
SURFACE_VOXELS = 2
"""A slice `SURFACE_VOXELS` voxels thick across one of a cluster's axes is a surface's when it holds this share
of the median occupied slice's points (strays fill one or two voxels of a slice that faces fill by the
hundred)."""

ELONGATED = 1.5
"""A footprint this many times longer than wide stands with its long side to a wall (cabinets, shelves, desks,
radiators): its back is hidden and measured short, so the wall its end is near may be nearer."""

Workers = distributed.Cluster | distributed.Connection | None
"""Where the storeys' pieces run: a Dask cluster to open, an open one, or None for this process (this module's
own `Cluster` is an object's points)."""

Doors = Mapping[str, Sequence[tuple[float, float]]]
"""Face id → the (u0, u1) spans of its door openings, metres along the face (`WallRecord.openings`)."""

@dataclass(frozen=True)
class Cluster:
    """One object standing on the floor, as the scans show it (the project's local frame)."""

    center: np.ndarray
    """(3,) metres: the box's centre."""
    size: np.ndarray
    """(3,) metres along the box's x (along the wall behind it), its y (toward that wall) and Z."""
    yaw_deg: float
    """The box's x axis from +X about +Z, degrees in (-180, 180]."""
    colour: np.ndarray
    """(3,) float median RGB of its points."""
    points: int
    """Voxels it holds."""
    wall: Wall
    """The wall face it stands against (the nearest)."""

    @property
    def axes(self) -> tuple[np.ndarray, np.ndarray]:
        """The box's x and y axes in plan, (2,) unit each."""
        yaw = math.radians(self.yaw_deg)
        return np.array([math.cos(yaw), math.sin(yaw)]), np.array([-math.sin(yaw), math.cos(yaw)])


@dataclass
class FreeStandingRun:
    detections: list[Detection] = field(default_factory=list)
    unrecognised: list[Cluster] = field(default_factory=list)
    """Objects standing on the floor near a wall that fit no free-standing entry of the library."""
    seconds: float = 0.0


def find_objects(xyz: np.ndarray, rgb: np.ndarray, *, floor_z: float, faces: Sequence[Wall],
                 params: FreeStandingParams | None = None, doors: Doors | None = None) -> list[Cluster]:
    """The objects standing on one storey's floor near its wall faces.

    Args:
        xyz: (N, 3) points, metres (any frame shared with `faces` and `floor_z`).
        rgb: (N, 3) uint8 colours of the points.
        floor_z: the storey's floor height, metres.
        faces: the storey's wall faces (their planes and extents are removed, they say what is "near a wall").
        params: thresholds (default `FreeStandingParams()`).
        doors: the faces' door openings (none: every thin cluster is taken for a door leaf).

    Returns the clusters that stand on the floor (lowest point within `standing_m`), are larger than
    `min_size_m`, not longer than `max_size_m`, within `near_wall_m` of a face, and either at least
    `min_thickness_m` thick or, thinner (a shelf seen only from its front), away from every door opening by
    `door_reach_m` (a door leaf is hinged at its opening's edge); each with its upright box as measured (no
    library size applied).
    """
    params = params or FreeStandingParams()
    if len(xyz) != len(rgb):
        raise ValueError(f"xyz and rgb must be as long ({len(xyz)} and {len(rgb)} points)")
    low, high = floor_z + params.floor_band_m, floor_z + params.top_m
    inside = (xyz[:, 2] > low) & (xyz[:, 2] < high)
    if not inside.any():
        return []
    cloud = voxels(xyz, rgb, params.voxel_m) if inside.all() else voxels(xyz[inside], rgb[inside], params.voxel_m)
    points = np.asarray(cloud.points)
    keep = ~_on_walls(points, faces, params)
    cloud = cloud.select_by_index(np.flatnonzero(keep).tolist())
    points, colours = np.asarray(cloud.points), np.asarray(cloud.colors) * 255.0
    if len(points) == 0:
        return []
    labels = np.asarray(cloud.cluster_dbscan(eps=params.cluster_eps_m, min_points=params.cluster_min_points))
    found = []
    for label in range(int(labels.max()) + 1):
        rows = np.flatnonzero(labels == label)
        if len(rows) < params.min_points or points[rows, 2].min() > low + params.standing_m:
            continue
        cluster = _boxed(points[rows], colours[rows], floor_z, faces, params, doors or {})
        if cluster is not None:
            found.append(cluster)
    return found


VOXEL_CHUNK_POINTS = 1_000_000
"""Points thinned at a time: Open3D's thinning takes about 110 bytes a point besides its input (4 M points of one
piece of a terrace's storey: 440 MB at once), and the grid being fixed, chunks of whole voxel columns thin as the
whole does."""


def voxels(xyz: np.ndarray, rgb: np.ndarray, voxel_m: float) -> o3d.geometry.PointCloud:
    """The points thinned to the mean of each voxel of one grid fixed in the frame (edges at (k + ½)·`voxel_m`),
    so that a storey read in pieces is thinned as read whole, voxel for voxel; in chunks of whole columns of
    voxels along x (`VOXEL_CHUNK_POINTS`)."""
    column = np.floor(np.asarray(xyz[:, 0], np.float64) / voxel_m + 0.5)
    chunks = max(1, math.ceil(len(xyz) / VOXEL_CHUNK_POINTS))
    cuts = np.unique(np.quantile(column, np.linspace(0, 1, chunks + 1)[1:-1])) if chunks > 1 else np.zeros(0)
    chunk = np.searchsorted(cuts, column, side="right")
    thinned = o3d.geometry.PointCloud()
    for k in range(len(cuts) + 1):
        rows = np.flatnonzero(chunk == k)
        if len(rows):
            thinned += _voxel_chunk(xyz[rows], rgb[rows], voxel_m)
    return thinned


def _voxel_chunk(xyz: np.ndarray, rgb: np.ndarray, voxel_m: float) -> o3d.geometry.PointCloud:
    """Open3D's thinning on the fixed grid: its grid starts half a voxel below the cloud's lowest corner, so a
    point added a voxel below that corner, on a multiple of `voxel_m`, fixes it, and its voxel (it alone) is
    dropped."""
    anchor = (np.floor(np.asarray(xyz, np.float64).min(axis=0) / voxel_m) - 1) * voxel_m
    buffer = np.empty((len(xyz) + 1, 3))  # Open3D takes float64: one buffer, for the points then the colours
    buffer[0], buffer[1:] = anchor, xyz
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(buffer))
    buffer[0], buffer[1:] = 0.0, rgb
    buffer /= 255.0
    cloud.colors = o3d.utility.Vector3dVector(buffer)
    del buffer
    thinned = cloud.voxel_down_sample(voxel_m)
    return thinned.select_by_index(np.flatnonzero(~(np.asarray(thinned.points) == anchor).all(axis=1)).tolist())


def recognise(cluster: Cluster, entries: Sequence[LibraryEntry], colours: dict[str, list[np.ndarray]],
              params: FreeStandingParams | None = None) -> list[tuple[LibraryEntry, float]]:
    """The free-standing entries that fit the cluster, best first, each with its score in [0, 1].

    Args:
        cluster: a measured object (`find_objects`).
        entries: the library's free-standing entries.
        colours: entry name → the mean RGB (3,) of each of its views (none: the colour is not weighed).
        params: `size_tolerance`, `colour_scale`, `min_score`.

    The size cue is 1 at the entry's size and falls as a Gaussian (σ = `size_tolerance`) of the worst relative
    error (width and height either way; depth only beyond the entry's, since a hidden back shortens it), 0 past
    `size_tolerance`; the
    colour cue is exp(−distance / `colour_scale`) to the nearest view, distances taken on brightness-normalised
    colour (light and exposure change brightness more than hue) plus a share of the brightness ratio.
    """
    params = params or FreeStandingParams()
    scored = []
    for entry in entries:
        size = _size_fit(cluster.size, np.asarray(entry.size_mm, float) / 1000.0, params.size_tolerance)
        views = colours.get(entry.name, [])
        tint = 0.5 if not views else max(math.exp(-_colour_distance(cluster.colour, v) / params.colour_scale)
                                         for v in views)
        score = size * tint
        if score >= params.min_score:
            scored.append((entry, score))
    return sorted(scored, key=lambda pair: -pair[1])


def completed(cluster: Cluster, entry: LibraryEntry) -> Cluster:
    """The cluster's box with the entry's depth where the measured one is shorter, grown toward its wall (up
    to the wall's plane): the back of an object against a wall is never seen."""
    depth = entry.size_mm[2] / 1000.0
    missing = depth - float(cluster.size[1])
    if missing <= 0:
        return cluster
    _, y_axis = cluster.axes
    normal = cluster.wall.normal[:2]
    toward = -y_axis if float(y_axis @ normal) > 0 else y_axis
    back = cluster.center[:2] + toward * cluster.size[1] / 2
    room = float(cluster.wall.frame.depth_of(np.array([back[0], back[1], cluster.center[2]])))
    grow = min(missing, max(room, 0.0) / max(abs(float(toward @ normal)), 1e-6))
    center = cluster.center.copy()
    center[:2] += toward * grow / 2
    size = cluster.size.copy()
    size[1] += grow
    return Cluster(center, size, cluster.yaw_deg, cluster.colour, cluster.points, cluster.wall)


def view_colours(library: Library) -> dict[str, list[np.ndarray]]:
    """Per free-standing entry, the mean RGB (3,) of each of its views (white margins left out)."""
    colours = {}
    for entry in library.free_standing:
        means = []
        for image in library.views(entry):
            pixels = image.reshape(-1, 3).astype(np.float64)
            solid = pixels[pixels.min(axis=1) < 250]
            means.append((solid if len(solid) else pixels).mean(axis=0))
        colours[entry.name] = means
    return colours


def detect_free_standing(read: BoxRead, faces: Sequence[Wall], library: Library, *, offset: np.ndarray,
                         floor_z: float | None = None, params: FreeStandingParams | None = None,
                         doors: Doors | None = None, cluster: Workers = None,
                         reads: Sequence[Path] = (), progress: Progress | None = None) -> FreeStandingRun:
    """Free-standing objects of every storey, recognised among the library's free-standing entries.

    Args:
        read: the points of a box (`pipeline.box_read`; full density: the boxes are measured to centimetres; on
            a cluster a `StoreBoxes`, which pickles).
        faces: every wall face, local frame, with its storey (faces of no storey are one storey).
        library: its entries marked `free_standing` are what is looked for (none: nothing is).
        offset: (3,) world = local + offset; detections are in world metres.
        floor_z: the floor of a single-storey project (local metres); else each storey's is the median of
            its faces' bottoms.
        params: thresholds (default `FreeStandingParams()`).
        doors: the faces' door openings (`find_objects`).
        cluster: each piece of a storey (`storey_pieces`) as a task on this Dask cluster (None: in this process,
            one after the other).
        reads: what the pieces read (the tile store's folder), checked to be seen by every worker.
        progress: told `PROGRESS_STAGE` and the pieces done.

    Returns the detections (`wall` None, `box` in world metres, status `proposed`, storey and room of the face
    each stands against) and the clusters that fit no entry.
    """
    started = time.perf_counter()
    params = params or FreeStandingParams()
    run = FreeStandingRun()
    entries = library.free_standing
    if not entries or not faces:
        return run
    colours = view_colours(library)
    storeys: dict[str | None, list[Wall]] = {}
    for face in faces:
        storeys.setdefault(face.storey, []).append(face)
    tasks = [PieceTask(read, storey, own, floor_z if floor_z is not None and len(storeys) == 1 else float(
                 np.median([f.origin[2] for f in own])), core, entries, colours, params, dict(doors or {}), offset)
             for storey, own in sorted(storeys.items(), key=lambda item: str(item[0]))
             for core in storey_pieces(own)]
    known: set[str] = set()  # a centre within float error of an edge is found by both pieces: kept once
    for found in distributed.run_tasks(piece_objects, tasks, cluster=cluster, progress=progress,
                                       what=PROGRESS_STAGE, reads=reads, priority=distributed.LONG_TASKS):
        run.detections.extend(d for d in found.detections if d.id not in known)
        known.update(d.id for d in found.detections)
        run.unrecognised.extend(found.unrecognised)
    run.seconds = time.perf_counter() - started
    return run


PIECE_M = 10.0
"""A storey's plan is looked at in pieces at most this long a side (with `piece_margin_m` around each): a storey
150 m long, read whole, took a worker to 8.4 GB."""

EXTENT_MARGIN_M = 0.3
"""How far past its faces a storey's objects are looked for, in plan."""

Core = tuple[float, float, float, float]
"""(x0, y0, x1, y1) the plan rectangle of a storey whose objects a piece answers for: those whose box centre is
in [x0, x1) × [y0, y1) (the outer edges of a storey's outer pieces are infinite)."""


def storey_pieces(faces: Sequence[Wall]) -> list[Core]:
    """The storey's plan extent (its faces' and `EXTENT_MARGIN_M` more) in pieces of at most `PIECE_M` a side: its
    x and y each split into as few equal runs as that allows."""
    lo, hi = storey_extent(faces)

    def edges(axis: int) -> list[float]:
        runs = max(1, math.ceil((hi[axis] - lo[axis]) / PIECE_M))
        inner = np.linspace(lo[axis], hi[axis], runs + 1)[1:-1].tolist()
        return [-math.inf, *inner, math.inf]

    xs, ys = edges(0), edges(1)
    return [(x0, y0, x1, y1) for y0, y1 in zip(ys[:-1], ys[1:]) for x0, x1 in zip(xs[:-1], xs[1:])]


def storey_extent(faces: Sequence[Wall]) -> tuple[np.ndarray, np.ndarray]:
    """(2,) low and high plan corners of where a storey's objects are looked for: its faces' and
    `EXTENT_MARGIN_M` more."""
    ends = np.concatenate([[f.origin[:2], f.origin[:2] + f.u[:2] * f.width] for f in faces])
    return ends.min(axis=0) - EXTENT_MARGIN_M, ends.max(axis=0) + EXTENT_MARGIN_M


def piece_margin_m(params: FreeStandingParams) -> float:
    """How far past its core a piece reads. An object whose centre is in the core lies within half its box's
    diagonal of it (at most `max_size_m`·√2/2), and what decides its cluster within `cluster_eps_m` of that:
    such an object is read whole, as the whole storey shows it. A cluster cut by the read box's edge and still
    small enough to be an object has its centre within that half diagonal of the edge, outside the core."""
    return params.max_size_m * math.sqrt(0.5) + 2 * params.cluster_eps_m + params.voxel_m


@dataclass(frozen=True)
class PieceTask:
    """A piece of one storey's free-standing objects as a task: where its points are read and what is looked
    for."""

    read: BoxRead
    storey: str | None
    faces: list[Wall]
    """All the storey's faces (they are small; which are near is decided on the points)."""
    floor_z: float
    core: Core
    entries: list[LibraryEntry]
    colours: dict[str, list[np.ndarray]]
    params: FreeStandingParams
    doors: dict[str, Sequence[tuple[float, float]]]
    offset: np.ndarray


def piece_objects(task: PieceTask) -> FreeStandingRun:
    """The free-standing objects of one piece of a storey: the points from `floor_band_m` above its floor up to
    `top_m` over its core and `piece_margin_m` around it (within the storey's extent) clustered and boxed, the
    objects centred in the core recognised. The floor itself is not read: `find_objects` leaves it out, and it
    is a third of a storey's points."""
    found = FreeStandingRun()
    margin = piece_margin_m(task.params)
    x0, y0, x1, y1 = task.core
    low, high = storey_extent(task.faces)
    lo = np.maximum(low, [x0 - margin, y0 - margin])
    hi = np.minimum(high, [x1 + margin, y1 + margin])
    points = task.read(np.array([*lo, task.floor_z + task.params.floor_band_m]),
                       np.array([*hi, task.floor_z + task.params.top_m]))
    xyz, rgb = points.xyz, points.rgb
    del points  # its scans and rows, a third of its memory, are not needed
    for cluster in find_objects(xyz, rgb, floor_z=task.floor_z, faces=task.faces, params=task.params,
                                doors=task.doors):
        if not (x0 <= cluster.center[0] < x1 and y0 <= cluster.center[1] < y1):
            continue  # another piece's, read whole there
        fits = recognise(cluster, task.entries, task.colours, task.params)
        if not fits:
            found.unrecognised.append(cluster)
            continue
        found.detections.append(_detection(completed(cluster, fits[0][0]), fits, task.storey, task.offset))
    return found


def on_wall_set(wall_set: WallSet, read: BoxRead, library: Library, *, offset: np.ndarray,
                params: FreeStandingParams | None = None, cluster: Workers = None,
                reads: Sequence[Path] = (), progress: Progress | None = None) -> FreeStandingRun:
    """`detect_free_standing` over the faces of a wall set (its floor for a single room, its door openings)."""
    faces = [face.wall for face in wall_set.faces]
    doors = {face.wall.id: [(o.u0, o.u1) for o in face.record.openings if o.kind == "door"]
             for face in wall_set.faces}
    return detect_free_standing(read, faces, library, offset=offset, floor_z=wall_set.floor_z, params=params,
                                doors=doors, cluster=cluster, reads=reads, progress=progress)


def project_free_standing(project: Project, wall_set: WallSet, library: Library, *, cluster: Workers = None,
                          progress: Progress | None = None) -> FreeStandingRun:
    """`on_wall_set` on a project's tile store, each piece read where it runs (on the cluster's workers, which
    must see the store). A piece's tiles are not kept in the process's tile cache: only its margins are read
    again, by the pieces beside it, and on a terrace's storey the cache took a worker past 2 GB."""
    store = project_store(project)
    return on_wall_set(wall_set, StoreBoxes(store.folder, cached=False), library, offset=project.offset,
                       cluster=cluster, reads=[store.folder], progress=progress)


def box_record(cluster: Cluster, offset: np.ndarray) -> OrientedBox:
    """The cluster's box as a detections file holds it (world metres, yaw in degrees)."""
    center = cluster.center + np.asarray(offset, float)
    return OrientedBox(center=(round(float(center[0]), 4), round(float(center[1]), 4), round(float(center[2]), 4)),
                       size=(round(float(cluster.size[0]), 4), round(float(cluster.size[1]), 4),
                             round(float(cluster.size[2]), 4)),
                       yaw_deg=round(cluster.yaw_deg, 2))


def _detection(cluster: Cluster, fits: list[tuple[LibraryEntry, float]], storey: str | None,
               offset: np.ndarray) -> Detection:
    box = box_record(cluster, offset)
    entry, score = fits[0]
    key = f"free|{storey}|{entry.name}|{box.center[0]:.2f}|{box.center[1]:.2f}"
    return Detection(id="d-" + hashlib.sha1(key.encode()).hexdigest()[:10], type=entry.name, wall=None,
                     center=box.center, u=0.0, v=0.0, width=box.size[0], height=box.size[2], score=round(score, 4),
                     alpha=0.0, source="depth", storey=storey, room=cluster.wall.room, box=box,
                     alternatives=[Alternative(type=e.name, score=round(s, 4)) for e, s in fits[1:3]])


def _on_walls(points: np.ndarray, faces: Sequence[Wall], params: FreeStandingParams) -> np.ndarray:
    """(N,) bool: points on a face's plane within its extent, or just behind it (recesses, reveals)."""
    on = np.zeros(len(points), bool)
    if not len(points):
        return on
    reach = params.wall_band_m + max(params.wall_band_m, params.behind_wall_m)
    low, high = points[:, :2].min(axis=0) - reach, points[:, :2].max(axis=0) + reach
    for face in faces:
        ends = np.array([face.origin[:2], face.origin[:2] + face.u[:2] * face.width])
        if (ends.max(axis=0) < low).any() or (ends.min(axis=0) > high).any():
            continue  # its band is nowhere near these points (a piece of a long storey)
        s, t, depth = face.frame.to_wall(points)
        band = (depth > -params.behind_wall_m) & (depth < params.wall_band_m)
        on |= band & (s > -params.wall_band_m) & (s < face.width + params.wall_band_m)
    return on


def _boxed(points: np.ndarray, colours: np.ndarray, floor_z: float, faces: Sequence[Wall],
           params: FreeStandingParams, doors: Doors) -> Cluster | None:
    """The cluster's upright box with x along its nearest face, or None when it is no object by size or
    place."""
    (cx, cy), (w, h), angle = _footprint(points[_core(points, params), :2], SURFACE_VOXELS * params.voxel_m)
    corners = cv2.boxPoints(((cx, cy), (w, h), angle)).astype(np.float64)
    height = float(np.quantile(points[:, 2], TOP_QUANTILE) - floor_z)
    longest, thin = max(w, h), min(w, h) < params.min_thickness_m
    if max(longest, height) < params.min_size_m or longest > params.max_size_m:
        return None
    if thin and _at_door(corners, faces, doors, params.door_reach_m):
        return None
    edge = corners[1] - corners[0]
    other = corners[2] - corners[1]
    nearest = None
    if thin or longest >= ELONGATED * min(w, h):
        # a front seen alone, or a long object (its back's depth unseen), stands before the wall along its long
        # side, not before a side wall its end is nearer to; a long one of no such wall stands end-on to one
        long_side = edge if np.linalg.norm(edge) >= np.linalg.norm(other) else other
        long_side = long_side / np.linalg.norm(long_side)
        parallel = [f for f in faces if abs(float(f.u[:2] @ long_side)) > math.cos(math.radians(30))]
        nearest = _nearest_face(corners, parallel, params.near_wall_m)
    if nearest is None and not thin:
        nearest = _nearest_face(corners, faces, params.near_wall_m)
    if nearest is None:
        return None
    u = nearest.u[:2]
    along, across = (edge, other) if abs(edge @ u) * np.linalg.norm(other) >= abs(other @ u) * np.linalg.norm(
        edge) else (other, edge)
    if along @ u < 0:
        along = -along
    yaw = math.degrees(math.atan2(along[1], along[0]))
    size = np.array([np.linalg.norm(along), np.linalg.norm(across), height])
    center = np.array([cx, cy, floor_z + height / 2])
    return Cluster(center, size, yaw, np.median(colours, axis=0), len(points), nearest)


def _core(points: np.ndarray, params: FreeStandingParams) -> np.ndarray:
    """(N,) bool: DBSCAN's core points of a cluster (at least `cluster_min_points` within `cluster_eps_m`).

    DBSCAN also joins the border points, lone returns within reach of a core point: stray points off an edge
    (a ray grazing the top of a cabinet) that stood 3.5–5 cm past the face made boxes that much too wide or
    deep. A surface's own edge points have half a disc of neighbours, so they are core points.
    """
    counts = cKDTree(points).query_ball_point(points, params.cluster_eps_m, return_length=True)
    core = np.asarray(counts) >= params.cluster_min_points  # the point itself is counted, as Open3D does
    return core if core.sum() >= 3 else np.ones(len(points), bool)


def _footprint(xy: np.ndarray, slice_m: float) -> tuple[tuple[float, float], tuple[float, float], float]:
    """The plan rectangle of (N, 2) points as `cv2.minAreaRect` gives it ((centre), (w, h), angle in degrees),
    turned to the hull edge whose rectangle has the points on its sides, its sides where surfaces are
    (`_extent`).

    The minimum-area rectangle is ambiguous for what a scanner sees of most objects: the front and one side, an
    L whose hull is a right triangle, and the rectangle along its hypotenuse has the same area as the true one
    (measured: shelves turned by 18°). Of the hull's edge directions (the calipers' candidates), the one whose
    rectangle leaves the points closest to its sides (mean distance) is the object's.
    """
    xy = np.asarray(xy, np.float32)
    hull = cv2.convexHull(xy).reshape(-1, 2).astype(np.float64)
    edges = np.roll(hull, -1, axis=0) - hull
    angles = np.unique(np.round(np.arctan2(edges[:, 1], edges[:, 0]) % (np.pi / 2), 4))
    points = xy.astype(np.float64)
    sample = points[:: max(1, len(xy) // 4000)]
    best: tuple[float, tuple[float, float], tuple[float, float], float] | None = None
    for angle in angles:
        cos, sin = math.cos(angle), math.sin(angle)
        turn = np.array([[cos, -sin], [sin, cos]])  # to coordinates along the edge and across it
        (low_x, high_x), (low_y, high_y) = (_extent(points @ turn[:, k], slice_m) for k in (0, 1))
        low, high = np.array([low_x, low_y]), np.array([high_x, high_y])
        turned = np.clip(sample @ turn, low, high)
        to_side = np.minimum(turned - low, high - turned).min(axis=1).mean()
        middle = (low + high) / 2
        centre = (float(middle[0] * cos - middle[1] * sin), float(middle[0] * sin + middle[1] * cos))
        size = (float(high[0] - low[0]), float(high[1] - low[1]))
        if best is None or to_side < best[0] - 1e-6:
            best = (float(to_side), centre, size, math.degrees(angle))
    assert best is not None
    return best[1], best[2], best[3]


def _extent(values: np.ndarray, slice_m: float) -> tuple[float, float]:
    """The low and high ends of (N,) coordinates along one axis where a surface ends: the outermost values whose
    slice `slice_m` thick inward holds at least `SURFACE_SHARE` of a typical slice's points (the median
    occupied one of a grid of such slices).

    Every surface crossing a slice puts a row of points in it (a side face all of its own), so the slices at an
    object's ends are as full as any; a few stray returns off an edge that are still DBSCAN core points (among
    dense face points: a cabinet 3.3 cm too deep) fill almost nothing of theirs. The slice is taken from each
    value inward, not from a fixed grid, whose outermost cell may hold only a sliver of the end's surface.
    """
    ordered = np.sort(values)
    grid = np.bincount(((ordered - ordered[0]) / slice_m).astype(np.int64))
    least = SURFACE_SHARE * float(np.median(grid[grid > 0]))
    index = np.arange(len(ordered))
    inward_up = np.searchsorted(ordered, ordered + slice_m, side="right") - index
    inward_down = index + 1 - np.searchsorted(ordered, ordered - slice_m, side="left")
    low = np.flatnonzero(inward_up >= least)
    high = np.flatnonzero(inward_down >= least)
    if len(low) == 0 or len(high) == 0 or ordered[high[-1]] <= ordered[low[0]]:
        return float(ordered[0]), float(ordered[-1])
    return float(ordered[low[0]]), float(ordered[high[-1]])


def _at_door(corners: np.ndarray, faces: Sequence[Wall], doors: Doors, reach: float) -> bool:
    """Whether a footprint (corners (4, 2)) comes within `reach` of a door opening of a face, in plan: where an
    open leaf stands (hinged at the opening's edge, swung into the room). A face of no known doors counts as
    all door, and so does a footprint when no doors are known at all: without openings a thin cluster is taken
    for a leaf, as before openings were weighed."""
    if not doors:
        return True
    for face in faces:
        s, _, depth = face.frame.to_wall(np.column_stack([corners, np.full(len(corners), face.origin[2])]))
        if depth.min() > reach or depth.max() < -reach:
            continue
        spans = doors.get(face.id)
        if spans is None:
            return True
        if any(s.min() < u1 + reach and s.max() > u0 - reach for u0, u1 in spans):
            return True
    return False


def _nearest_face(corners: np.ndarray, faces: Sequence[Wall], reach: float) -> Wall | None:
    """The face whose plane the footprint's corners (4, 2) come closest to in front of it, within `reach`."""
    best, best_distance = None, reach
    for face in faces:
        s, _, depth = face.frame.to_wall(np.column_stack([corners, np.full(len(corners), face.origin[2])]))
        if s.max() < -0.1 or s.min() > face.width + 0.1 or depth.min() < -0.15:
            continue
        distance = max(float(depth.min()), 0.0)
        if distance <= best_distance:
            best, best_distance = face, distance
    return best


def _size_fit(measured: np.ndarray, entry: np.ndarray, tolerance: float) -> float:
    """1 at the entry's size (width, height, depth, metres), a Gaussian of the worst relative error, 0 past
    `tolerance`; the footprint may be either way round, and a depth shorter than the entry's is no error."""
    width, height, depth = entry
    errors = []
    for along, across in ((measured[0], measured[1]), (measured[1], measured[0])):
        error = max(abs(along - width) / width, abs(measured[2] - height) / height,
                    max(across - depth, 0.0) / max(depth, 0.05))
        errors.append(error)
    worst = min(errors)
    return 0.0 if worst > tolerance else math.exp(-0.5 * (worst / tolerance) ** 2)


def _colour_distance(a: np.ndarray, b: np.ndarray) -> float:
    """RGB-scale distance of two colours on chromaticity, plus 60 per unit of log brightness ratio."""
    a, b = np.asarray(a, float) + 1.0, np.asarray(b, float) + 1.0
    chroma = np.linalg.norm(a / a.sum() - b / b.sum()) * 3 * 255
    return float(chroma + 60.0 * abs(math.log(a.sum() / b.sum())))
