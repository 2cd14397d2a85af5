"""The rigid transform from a project's scans to an as-designed model (issue 13 item 4).

Surveys are registered to themselves; the design lives in a site frame (offsets of metres to kilometres, any
yaw). `align_to_design` finds the transform without picked points: a coarse hypothesise-and-verify search of
the scanned walls against the design's vertical wall faces (`pipeline.bim.align_coarse`: yaw histogram, plan
offsets voted per wall direction, wall bottoms for height, scored by the wall area landing on design faces),
a least-squares fit of the matched walls to their faces' planes, the walls' bottoms put on the design's floors,
then point-to-plane ICP of the scan points on the design's walls, slabs and ceilings (`pipeline.bim.align_icp`,
Open3D with a Tukey kernel). It measures how well each scanned wall then lies on the design
(`measure_alignment`) and refuses, with one line, a transform that leaves too little of the scanned wall area on
designed walls or too large a residual — the scans of another building, or walls that do not fix a placement.
`alignment_from_pairs` is the fallback from three or more picked point pairs (Kabsch/Umeyama via scipy's
`Rotation.align_vectors`, or its yaw-only closed form).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field
from scipy.spatial.transform import Rotation

from pipeline.bim.align_coarse import coarse_alignment
from pipeline.bim.align_icp import level_fit, refine_by_icp
from pipeline.bim.face_match import ScanFaces, overlaps
from pipeline.bim.surfaces import DesignSurfaces, PlanarFaces
from pipeline.errors import AsisError
from pipeline.progress import Progress

PARALLEL_DEG = 20.0
"""Scanned walls whose directions all lie within this of one another (modulo a half turn) are parallel."""
PLANE_ROUNDS = 4
PLANE_FINAL_M = 0.03
"""The walls' plane fit narrows its tolerance to this (as-built walls further off the design get no say)."""
COPLANAR_M = 0.01
FLOOR_REACH_M = 0.35
"""How far above or below a scanned wall's bottom its floor in the design may be found."""
FLOOR_SHARE = 0.3
"""Share of the scanned walls' width that must find a floor for the floors to set the height."""
FLOOR_COSINE = 0.98
ICP_LOSS = 0.05
"""ICP that leaves this much less of the wall area on the design than the walls' own fit is not taken."""


class AlignParams(BaseModel):
    """Tolerances and sample sizes of `align_to_design`; the refusal thresholds first."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    min_overlap: float = Field(default=0.5, ge=0, le=1)
    """Share of the scanned wall area that must lie on designed walls, else the scans do not match."""
    max_rms_mm: float = Field(default=30.0, gt=0, le=1000)
    """RMS distance of the matched scanned walls from their design faces above which the scans do not match
    (as-built walls stand some millimetres to centimetres off the design, which is what a check reports)."""
    max_runner_up: float = Field(default=0.95, gt=0, le=1)
    """A clearly different placement covering this share of what the best one covers makes the answer
    ambiguous (a symmetric building, identical storeys): refused, to be aligned from point pairs."""
    match_distance_m: float = Field(default=0.10, gt=0, le=1)
    """A scanned wall lies on a design face within this distance of its plane..."""
    match_angle_deg: float = Field(default=3.0, gt=0, le=45)
    """...and this angle of its normal."""
    coarse_distance_m: float = Field(default=0.15, gt=0, le=2)
    coarse_angle_deg: float = Field(default=5.0, gt=0, le=45)
    """The same, for scoring the coarse hypotheses (their yaw is only as fine as the walls' normals)."""
    yaw_hypotheses: int = Field(default=12, ge=1, le=360)
    offset_hypotheses: int = Field(default=6, ge=1, le=100)
    """Offset peaks tried per wall direction."""
    voxel_m: float = Field(default=0.05, gt=0, le=1)
    """Voxel size of the scan sample ICP registers."""
    icp_distances_m: tuple[float, ...] = Field(default=(0.3, 0.1, 0.05), min_length=1)
    """Correspondence distances of the ICP stages, coarse to fine (the last ≥ the design sampling's gaps)."""
    icp_points: int = Field(default=50_000, ge=100, le=10_000_000)
    """Scan voxels ICP uses at most (at random)."""
    design_spacing_m: float = Field(default=0.05, gt=0, le=1)
    design_points: int = Field(default=500_000, ge=1000, le=50_000_000)
    """Points sampled on the design's surfaces near the scans: one per `design_spacing_m`², at most this many."""
    allow_tilt: bool = False
    """Fit all six degrees of freedom; by default yaw and translation only (scans are levelled)."""
    seed: int = Field(default=0, ge=0, le=2**32 - 1)


@dataclass(frozen=True)
class WallFit:
    """How one scanned wall lies on the design after the transform."""

    id: str
    residual_mm: float | None
    """Mean |signed distance| of the wall's face from the nearest design face of the same orientation, None
    when no design face lies within `match_distance_m` (or the wall is not vertical)."""
    global_id: str | None
    """The GlobalId of that face's design element."""
    covered: float
    """Share of the wall's area on design faces within `match_distance_m`."""


@dataclass(frozen=True)
class Alignment:
    """The scans → design transform and how well the scans then lie on the design."""

    matrix: np.ndarray
    """(4, 4) rigid, scans' frame (world metres) → the design's (world metres)."""
    walls: tuple[WallFit, ...]
    """Per scanned wall, in the order given."""
    rms_mm: float | None
    """RMS distance of the matched walls' faces from their design faces (area-weighted), None without any."""
    angle_deg: float | None
    """RMS angle between the matched walls' normals and their design faces' (area-weighted), degrees."""
    overlap: float
    """Share of the (vertical) scanned wall area that lies on design faces."""
    correspondences: int
    """Scan points ICP matched to the design in its last stage (0 without points)."""
    point_rms_mm: float | None = None
    """RMS point-to-plane distance of those correspondences (robust inliers), mm."""
    runner_up: float | None = None
    """Share of the scanned wall area the best clearly different coarse placement covered (None: none)."""

    @property
    def yaw_deg(self) -> float:
        """The turn about Z, degrees counter-clockwise seen from above."""
        return float(np.degrees(np.arctan2(self.matrix[1, 0], self.matrix[0, 0])))

    @property
    def translation(self) -> np.ndarray:
        """(3,) metres: where the scans' origin lands in the design's frame."""
        return self.matrix[:3, 3].copy()

    def summary(self) -> dict[str, Any]:
        """JSON-ready: the matrix row-major and the figures (what a project or a report stores)."""
        return {"matrix": self.matrix.tolist(), "yaw_deg": self.yaw_deg, "rms_mm": self.rms_mm,
                "angle_deg": self.angle_deg, "overlap": self.overlap, "correspondences": self.correspondences,
                "point_rms_mm": self.point_rms_mm, "runner_up": self.runner_up,
                "walls": [{"id": w.id, "residual_mm": w.residual_mm, "global_id": w.global_id, "covered": w.covered}
                          for w in self.walls]}


@dataclass(frozen=True)
class PairAlignment:
    """The transform of `alignment_from_pairs` and how well the pairs agree with it."""

    matrix: np.ndarray
    """(4, 4) rigid, scans → design."""
    residuals_mm: tuple[float, ...]
    """Per pair: distance between the moved scan point and its design point."""
    rms_mm: float


def align_to_design(scan_walls: Sequence[Mapping[str, Any] | Any], scan_points: np.ndarray,
                    surfaces: DesignSurfaces, *, params: AlignParams | None = None,
                    initial: np.ndarray | None = None, points_offset: np.ndarray | None = None,
                    progress: Progress | None = None) -> Alignment:
    """The rigid transform from the scans to the design, found without picked points.

    Args:
        scan_walls: the project's wall faces (detections-file dicts, DESIGN.md §4.4, or `WallRecord`s): `id`,
            `origin`, `u`, `normal` (and `v`), `width`, `height`, in the scans' world metres.
        scan_points: (N, 3) scan points, world metres, any float dtype; N may be 0 (walls only: no ICP, Z from
            the walls' bottoms on the design's floors, else on its walls' bottoms).
        surfaces: the design, from `pipeline.bim.surfaces.read_design_surfaces`.
        params: tolerances and thresholds (`AlignParams()` by default).
        initial: (4, 4) a transform to refine instead of searching (e.g. from `alignment_from_pairs`).
        points_offset: (3,) float64 world offset added to `scan_points` (a project's float32 local cloud: only
            the sample ICP uses is moved, so the whole cloud is never copied to float64).
        progress: told of the search and each ICP stage; its Cancel stops between them (`Cancelled`).

    Returns an `Alignment`: the matrix, each wall's residual, RMS, overlap and ICP correspondences.

    Raises:
        AsisError: one line, when the design has no wall faces, the scanned walls are all parallel (their
            place along them is not determined), two clearly different placements fit equally well, or the
            best transform leaves less than `min_overlap` of the scanned wall area on designed walls or an RMS
            above `max_rms_mm` (the scans do not match the design).
    """
    params = params or AlignParams()
    walls = ScanFaces.of(scan_walls)
    faces = surfaces.faces
    if not len(faces):
        raise AsisError("the design has no wall faces to align the scans to (no IfcWall with geometry)")
    if not walls.vertical.any():
        raise AsisError("no scanned wall to align to the design")
    runner_up: float | None = None
    if progress is not None:
        progress.update("aligning: search", 0.0)
    if initial is None:
        _refuse_parallel(walls)
        coarse = coarse_alignment(walls, faces, distance_m=params.coarse_distance_m,
                                  angle_deg=params.coarse_angle_deg, yaw_hypotheses=params.yaw_hypotheses,
                                  offset_hypotheses=params.offset_hypotheses)
        matrix = _onto_floors(_fit_planes(coarse.best.matrix, walls, faces, params), walls, surfaces)
        _refuse_match(measure_alignment(matrix, walls, surfaces, params=params), params)
        if coarse.runner_up is not None:
            runner_up = coarse.runner_up.covered
            if runner_up >= params.max_runner_up * coarse.best.covered:
                shares = f"{_percent(coarse.best.covered)} and {_percent(runner_up)} of the scanned wall area"
                places = f"{_placement(coarse.best.matrix)} or {_placement(coarse.runner_up.matrix)}"
                raise AsisError(f"the scans fit the design in two places about equally well ({shares}, {places}): "
                                "align them from three or more point pairs instead")
    else:
        matrix = _onto_floors(_fit_planes(np.asarray(initial, float).reshape(4, 4), walls, faces, params), walls,
                              surfaces)
    icp = refine_by_icp(np.asarray(scan_points).reshape(-1, 3), surfaces, matrix, voxel_m=params.voxel_m,
                        distances_m=params.icp_distances_m, max_points=params.icp_points,
                        spacing_m=params.design_spacing_m, max_design_points=params.design_points,
                        allow_tilt=params.allow_tilt, seed=params.seed, points_offset=points_offset,
                        progress=progress)
    result = measure_alignment(icp.matrix, walls, surfaces, params=params)
    before = measure_alignment(matrix, walls, surfaces, params=params)
    if result.overlap < before.overlap - ICP_LOSS:  # ICP slid off (clutter the design models, a sparse scan)
        result = Alignment(before.matrix, before.walls, before.rms_mm, before.angle_deg, before.overlap, 0,
                           None, runner_up)
    else:
        point_rms = None if icp.point_rms_m is None else icp.point_rms_m * 1000
        result = Alignment(result.matrix, result.walls, result.rms_mm, result.angle_deg, result.overlap,
                           icp.correspondences, point_rms, runner_up)
    _refuse_match(result, params)
    return result


def measure_alignment(matrix: np.ndarray, scan_walls: Sequence[Mapping[str, Any] | Any] | ScanFaces,
                      surfaces: DesignSurfaces, *, params: AlignParams | None = None) -> Alignment:
    """How the scanned walls lie on the design under `matrix` (4, 4), scans → design; never refuses.

    Each vertical wall's nearest design face of the same orientation (normals within `match_angle_deg`, extents
    overlapping) is the one its face samples (a 9 × 3 grid) lie closest to on average; within
    `match_distance_m` it is the wall's match and that mean |signed distance| its residual.
    """
    params = params or AlignParams()
    walls = scan_walls if isinstance(scan_walls, ScanFaces) else ScanFaces.of(scan_walls)
    faces = surfaces.faces
    matrix = np.asarray(matrix, float).reshape(4, 4)
    found = overlaps(matrix, walls, faces, distance_m=params.match_distance_m, angle_deg=params.match_angle_deg)
    samples = walls.samples() @ matrix[:3, :3].T + matrix[:3, 3]  # (W, S, 3)
    wall_index, face_index = np.nonzero(found.on)
    signed = (np.einsum("psk,pk->ps", samples[wall_index], faces.normal[face_index])
              - faces.offset[face_index, None])  # (pairs, S): each sample's signed distance from the face
    mean_abs = np.abs(signed).mean(axis=1)
    # per wall, its pair of least mean distance: sort by (wall, distance) and take each wall's first
    order = np.lexsort((mean_abs, wall_index))
    first = order[np.r_[True, wall_index[order][1:] != wall_index[order][:-1]]] if len(order) else order
    best_pair = dict(zip(wall_index[first].tolist(), first.tolist()))
    covered = found.covered(walls)
    moved_normal = walls.normal @ matrix[:3, :3].T
    fits, squares, angles, weights = [], [], [], []
    for k in range(len(walls)):
        pair = best_pair.get(k)
        if pair is None or mean_abs[pair] > params.match_distance_m:
            fits.append(WallFit(walls.ids[k], None, None, float(covered[k] / walls.area[k])))
            continue
        face = int(face_index[pair])
        fits.append(WallFit(walls.ids[k], float(mean_abs[pair] * 1000),
                            surfaces.global_ids[int(faces.element[face])], float(covered[k] / walls.area[k])))
        cosine = float(np.clip(moved_normal[k] @ faces.normal[face], -1.0, 1.0))
        squares.append(float(np.mean(signed[pair] ** 2)))
        angles.append(float(np.degrees(np.arccos(cosine))))
        weights.append(float(covered[k]))
    vertical_area = float(walls.area[walls.vertical].sum())
    overlap = float(covered[walls.vertical].sum() / vertical_area) if vertical_area > 0 else 0.0
    rms = angle = None
    if weights and sum(weights) > 0:
        rms = float(np.sqrt(np.average(squares, weights=weights)) * 1000)
        angle = float(np.sqrt(np.average(np.square(angles), weights=weights)))
    return Alignment(matrix, tuple(fits), rms, angle, overlap, 0)


def alignment_from_pairs(scan_points3: np.ndarray, design_points3: np.ndarray, *, level: bool = True,
                         max_residual_mm: float = 50.0) -> PairAlignment:
    """The rigid transform that best carries picked scan points onto their design points (least squares).

    Args:
        scan_points3: (k, 3) points picked in the scans, world metres, k ≥ 3.
        design_points3: (k, 3) the same points in the design, world metres.
        level: turn about Z only (the scans are levelled), Z shifted by the mean height difference; else all
            three rotations (Kabsch/Umeyama, scipy's `Rotation.align_vectors`).
        max_residual_mm: a pair further than this from where the others put it is refused (a wrong pick).

    Returns a `PairAlignment`: the matrix and each pair's residual.

    Raises:
        AsisError: fewer than three pairs, arrays of other shapes or not finite, points that (nearly) coincide
            or lie on one line (the turn about it is not determined), or a pair beyond `max_residual_mm`.
    """
    scan = np.asarray(scan_points3, float)
    design = np.asarray(design_points3, float)
    if scan.ndim != 2 or scan.shape[1:] != (3,) or design.shape != scan.shape:
        raise AsisError(f"point pairs need two lists of 3-D points of one length (got {scan.shape} and "
                        f"{design.shape})")
    if len(scan) < 3:
        raise AsisError(f"aligning from point pairs needs three or more pairs (got {len(scan)})")
    if not (np.isfinite(scan).all() and np.isfinite(design).all()):
        raise AsisError("point pairs must be finite numbers")
    for name, points in (("scan", scan), ("design", design)):
        spread = np.linalg.svd(points - points.mean(axis=0), compute_uv=False) / np.sqrt(len(points))
        if spread[0] < 0.05:
            raise AsisError(f"the {name} points of the pairs (nearly) coincide: pick points metres apart")
        if spread[1] < 0.01:
            raise AsisError(f"the {name} points of the pairs lie on one line ({spread[1] * 1000:.0f} mm RMS off it): "
                            "the turn about it is not determined; pick a point off that line")
    scan_centre, design_centre = scan.mean(axis=0), design.mean(axis=0)
    if level:
        a, b = scan[:, :2] - scan_centre[:2], design[:, :2] - design_centre[:2]
        # the 2-D Procrustes turn: the angle of Σ conj(a)·b (complex numbers), exact for a turn about Z
        yaw = float(np.angle(np.sum((a[:, 0] - 1j * a[:, 1]) * (b[:, 0] + 1j * b[:, 1]))))
        rotation = Rotation.from_euler("z", yaw).as_matrix()
    else:
        rotation = Rotation.align_vectors(design - design_centre, scan - scan_centre)[0].as_matrix()
    matrix = np.eye(4)
    matrix[:3, :3] = rotation
    matrix[:3, 3] = design_centre - rotation @ scan_centre
    residuals = np.linalg.norm(scan @ rotation.T + matrix[:3, 3] - design, axis=1) * 1000
    worst = int(np.argmax(residuals))
    if residuals[worst] > max_residual_mm:
        raise AsisError(f"point pair {worst + 1} lies {residuals[worst]:.0f} mm from where the other pairs put it "
                        f"(at most {max_residual_mm:.0f} mm): a point picked wrong?")
    return PairAlignment(matrix, tuple(float(r) for r in residuals), float(np.sqrt(np.mean(residuals**2))))


def _fit_planes(matrix: np.ndarray, walls: ScanFaces, faces: PlanarFaces, params: AlignParams) -> np.ndarray:
    """`matrix` refined so the matched walls' face samples lie on their design faces' planes (yaw and plan
    translation: vertical planes say nothing of Z), the tolerance narrowing from the coarse one to
    `PLANE_FINAL_M`. Each wall is fitted to its nearest faces only (those within `COPLANAR_M` of the nearest):
    a wall's other layers and a lining a few centimetres in front of it would pull it off."""
    for distance in np.geomspace(params.coarse_distance_m, PLANE_FINAL_M, PLANE_ROUNDS):
        found = overlaps(matrix, walls, faces, distance_m=float(distance), angle_deg=params.coarse_angle_deg)
        nearest = np.where(found.on, found.distance, np.inf).min(axis=1, keepdims=True)
        wall_index, face_index = np.nonzero(found.on & (found.distance <= nearest + COPLANAR_M))
        if not len(wall_index):
            break
        samples = walls.samples()[wall_index] @ matrix[:3, :3].T + matrix[:3, 3]  # (pairs, S, 3)
        normals = np.repeat(faces.normal[face_index], samples.shape[1], axis=0)
        points = samples.reshape(-1, 3)
        offsets = np.repeat(faces.offset[face_index], samples.shape[1])
        targets = points - (np.einsum("ij,ij->i", points, normals) - offsets)[:, None] * normals
        matrix = level_fit(points, targets, normals, kernel_m=float(distance), fit_z=False) @ matrix
    return matrix


def _onto_floors(matrix: np.ndarray, walls: ScanFaces, surfaces: DesignSurfaces) -> np.ndarray:
    """`matrix` moved in Z so the scanned walls' bottoms (where the scans' floors are) lie on the design's floors.

    The coarse height puts the walls' bottoms on the design walls' bottoms, but a design may model its walls
    from the slab's underside or its structural top; its floors say where the floor is. Each wall looks for the
    upward-facing slab or covering under a point just in front of its bottom's middle, within `FLOOR_REACH_M`
    of its bottom; the shift is the width-weighted median of what each wall found. Without slabs, or when too
    few walls find a floor, `matrix` is kept.
    """
    is_floor = np.array([name in ("IfcSlab", "IfcCovering") for name in surfaces.classes], bool)
    upward = (surfaces.triangle_normals[:, 2] > FLOOR_COSINE) & (surfaces.triangle_areas > 1e-4)
    triangles = surfaces.triangles[upward & (is_floor[surfaces.element] if len(is_floor) else upward)]
    index = np.flatnonzero(walls.vertical)
    if not len(triangles) or not len(index):
        return matrix
    rotation, shift = matrix[:3, :3], matrix[:3, 3]
    middle = walls.origin[index] + walls.u[index] * (walls.width[index, None] / 2) + walls.normal[index] * 0.3
    probe = middle @ rotation.T + shift  # (W, 3), at the height of the wall's bottom
    corners = surfaces.vertices[triangles]  # (T, 3, 3)
    near = np.all((corners[:, :, :2].max(axis=1) >= probe[:, :2].min(axis=0))
                  & (corners[:, :, :2].min(axis=1) <= probe[:, :2].max(axis=0)), axis=1)
    corners = corners[near]  # a site's other buildings are not looked at
    a, b, c = corners[:, 0, :2], corners[:, 1, :2], corners[:, 2, :2]
    # barycentric coordinates of each probe in each triangle (W, T)
    det = (b[:, 1] - c[:, 1]) * (a[:, 0] - c[:, 0]) + (c[:, 0] - b[:, 0]) * (a[:, 1] - c[:, 1])
    dx, dy = probe[:, None, 0] - c[None, :, 0], probe[:, None, 1] - c[None, :, 1]
    first = ((b[:, 1] - c[:, 1]) * dx + (c[:, 0] - b[:, 0]) * dy) / det
    second = ((c[:, 1] - a[:, 1]) * dx + (a[:, 0] - c[:, 0]) * dy) / det
    inside = (first >= 0) & (second >= 0) & (first + second <= 1)
    gap = corners[:, :, 2].mean(axis=1)[None, :] - probe[:, 2:3]  # (W, T)
    gap = np.where(inside & (np.abs(gap) <= FLOOR_REACH_M), gap, np.inf)
    nearest = np.take_along_axis(gap, np.argmin(np.abs(gap), axis=1)[:, None], axis=1)[:, 0]
    found = np.isfinite(nearest)
    weight = walls.width[index]
    if weight[found].sum() < FLOOR_SHARE * weight.sum():
        return matrix
    order = np.argsort(nearest[found])
    cumulative = np.cumsum(weight[found][order])
    median = float(nearest[found][order][np.searchsorted(cumulative, cumulative[-1] / 2)])
    moved = matrix.copy()
    moved[2, 3] += median
    return moved


def _refuse_parallel(walls: ScanFaces) -> None:
    directions = np.degrees(np.arctan2(walls.normal[walls.vertical, 1], walls.normal[walls.vertical, 0]))
    relative = ((directions - directions[0] + 90) % 180) - 90
    if np.ptp(relative) < PARALLEL_DEG:
        facing = float(np.mod(directions[0] + np.average(relative, weights=walls.area[walls.vertical]), 180))
        raise AsisError(f"the scanned walls are all parallel (facing {facing:.0f}° or {facing + 180:.0f}°): where "
                        "they lie along their length is not determined; align the scans from three or more point "
                        "pairs instead")


def _refuse_match(result: Alignment, params: AlignParams) -> None:
    rms = "" if result.rms_mm is None else f", RMS {result.rms_mm:.0f} mm"
    if result.overlap < params.min_overlap or result.rms_mm is None or result.rms_mm > params.max_rms_mm:
        limit = "" if result.rms_mm is None or result.rms_mm <= params.max_rms_mm else (
            f" (at most {params.max_rms_mm:.0f} mm)")
        raise AsisError(f"the scans do not match the design: {_percent(result.overlap)} of the scanned wall area "
                        f"lies on a designed wall (need {_percent(params.min_overlap)}){rms}{limit}")


def _percent(share: float) -> str:
    return f"{100 * share:.0f} %"


def _placement(matrix: np.ndarray) -> str:
    yaw = float(np.degrees(np.arctan2(matrix[1, 0], matrix[0, 0])))
    x, y, z = matrix[:3, 3]
    return f"yaw {yaw:.1f}° at ({x:.2f}, {y:.2f}, {z:.2f}) m"
