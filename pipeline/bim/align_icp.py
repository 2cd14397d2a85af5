"""Refining a scans → design transform: point-to-plane ICP of the scan points on the design's surfaces.

Open3D's `registration_icp` with `TransformationEstimationPointToPlane` and a Tukey kernel (furniture and
clutter in front of the walls get no weight) registers a voxel-downsampled sample of the scan points to points
sampled on the design's triangles (walls, slabs, ceilings, columns) with their normals, at coarse-to-fine
correspondence distances (Rusinkiewicz & Levoy 2001, "Efficient variants of the ICP algorithm"; Zhang 1994).

Scans are levelled, so by default only yaw and translation may change (4 degrees of freedom). Open3D estimates
all six; after each stage its answer is projected onto the level transforms: the correspondences Open3D finds
at the levelled pose (`evaluate_registration`) are fitted by the same point-to-plane objective with the rotation
restricted to Z — a 4-unknown weighted least-squares (`level_fit`, Gauss-Newton with Tukey weights, as Open3D's
own estimation but with the tilt columns of its Jacobian left out). Z is left as it was when the
correspondences' normals do not fix it (a design without slabs or ceilings).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import open3d as o3d
from scipy.spatial import cKDTree

from pipeline.bim.surfaces import DesignSurfaces
from pipeline.progress import Progress

MIN_VERTICAL_SHARE = 0.02
"""Z is fitted only when horizontal surfaces carry at least this share of the correspondences' weight."""
SOURCE_SAMPLE = 1_000_000
"""Scan points taken (at random) before voxel downsampling: ICP uses tens of thousands of voxels, so more only
costs time (it would even the density out a little more)."""
EXTENT_SAMPLE = 100_000
"""Scan points the scans' centre and extent are taken from."""
MARGIN_M = 1.0
"""Design surfaces further than this outside the moved scans' bounding box are not sampled."""
LEVEL_ITERATIONS = 6
ICP_ITERATIONS = 20


@dataclass(frozen=True)
class IcpResult:
    matrix: np.ndarray
    """(4, 4) scans → design."""
    correspondences: int
    """Scan sample points matched to the design in the last stage."""
    point_rms_m: float | None
    """RMS point-to-plane distance of those correspondences (Tukey-weighted inliers), None without any."""


def refine_by_icp(points: np.ndarray, surfaces: DesignSurfaces, matrix: np.ndarray, *, voxel_m: float,
                  distances_m: tuple[float, ...], max_points: int, spacing_m: float, max_design_points: int,
                  allow_tilt: bool, seed: int, points_offset: np.ndarray | None = None,
                  progress: Progress | None = None) -> IcpResult:
    """`matrix` (scans → design) refined on the scan `points` (N, 3), scan frame, metres.

    Args:
        points: the scan points (any float dtype), N ≥ 0; with too few (< 100) `matrix` comes back unchanged.
        points_offset: (3,) float64 added to `points` (a float32 local cloud and its world offset), or None.
        surfaces: the design; its triangles near the moved scans are sampled every `spacing_m`, at most
            `max_design_points` points.
        matrix: the starting transform, within the first distance of the answer.
        voxel_m: voxel size of the scan sample; at most `max_points` voxels are used (at random).
        distances_m: correspondence distances of the stages, coarse to fine.
        allow_tilt: fit all six degrees of freedom (else yaw and translation only).
        seed: for the random samples (the result is reproducible).
        progress: told of each stage ("aligning: ICP"); its Cancel stops between stages.
    """
    rng = np.random.default_rng(seed)
    if len(points) < 100:
        return IcpResult(matrix, 0, None)
    picked = points if len(points) <= SOURCE_SAMPLE else points[rng.integers(0, len(points), SOURCE_SAMPLE)]
    shift = matrix[:3, 3] + (0.0 if points_offset is None else matrix[:3, :3] @ np.asarray(points_offset, float))
    moved = np.asarray(picked, float) @ matrix[:3, :3].T + shift
    few = moved[rng.integers(0, len(moved), min(len(moved), EXTENT_SAMPLE))]
    centre = np.median(few, axis=0)
    source = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(moved - centre)).voxel_down_sample(voxel_m)
    if len(source.points) > max_points:
        keep = np.sort(rng.choice(len(source.points), max_points, replace=False))
        source = source.select_by_index(keep.tolist())
    # the box of the scans, stray points (through windows, reflections) left out
    low, high = np.percentile(few, 0.1, axis=0) - MARGIN_M, np.percentile(few, 99.9, axis=0) + MARGIN_M
    target = _design_sample(surfaces, centre, low, high, spacing_m, max_design_points, seed)
    if target is None:
        return IcpResult(matrix, 0, None)
    target_points, target_normals = np.asarray(target.points), np.asarray(target.normals)
    tree = cKDTree(target_points)
    source_points = np.asarray(source.points)
    current = np.eye(4)  # in the frame centred on `centre`, design axes
    registration = o3d.pipelines.registration
    for stage, distance in enumerate(distances_m):
        if progress is not None:
            progress.update("aligning: ICP", stage / len(distances_m))
        estimation = registration.TransformationEstimationPointToPlane(registration.TukeyLoss(k=distance))
        criteria = registration.ICPConvergenceCriteria(relative_fitness=1e-6, relative_rmse=1e-6,
                                                       max_iteration=ICP_ITERATIONS)
        result = registration.registration_icp(source, target, distance, current, estimation, criteria)
        if allow_tilt:
            current = np.asarray(result.transformation)
            continue
        height = current[2, 3]
        current = _levelled(np.asarray(result.transformation))
        # correspondences at the levelled pose, then the level fit of them (twice in the last stage: its
        # correspondences are the answer's)
        for _ in range(2 if stage == len(distances_m) - 1 else 1):
            moved_source, index = _pairs(tree, source_points, current, distance)
            if not len(index):
                break
            normals = target_normals[index]
            if not _fixes_z(moved_source - target_points[index], normals, distance):
                current[2, 3] = height  # Open3D's Z is unconstrained here: where it drifted means nothing
            current = level_fit(moved_source, target_points[index], normals, kernel_m=distance) @ current
    moved_source, index = _pairs(tree, source_points, current, distances_m[-1])
    rms = None
    if len(index):
        residual = np.einsum("ij,ij->i", moved_source - target_points[index], target_normals[index])
        weight = _tukey(residual, distances_m[-1])
        rms = float(np.sqrt(np.sum(weight * residual**2) / max(np.sum(weight), 1e-12)))
    to_centre, back = np.eye(4), np.eye(4)
    to_centre[:3, 3], back[:3, 3] = -centre, centre
    if progress is not None:
        progress.update("aligning: ICP", 1.0)
    return IcpResult(back @ current @ to_centre @ matrix, len(index), rms)


def _pairs(tree: cKDTree, points: np.ndarray, matrix: np.ndarray,
           distance: float) -> tuple[np.ndarray, np.ndarray]:
    """The points moved by `matrix` that have a design point within `distance`, and that point's index."""
    moved = points @ matrix[:3, :3].T + matrix[:3, 3]
    gap, index = tree.query(moved, distance_upper_bound=distance, workers=-1)
    found = np.isfinite(gap)
    return moved[found], index[found]


def level_fit(points: np.ndarray, targets: np.ndarray, normals: np.ndarray, *, kernel_m: float,
              fit_z: bool | None = None) -> np.ndarray:
    """(4, 4) the turn about Z and translation that best put `points` (n, 3) on the planes through `targets`
    (n, 3) with unit `normals` (n, 3): point-to-plane least squares with Tukey weights (`kernel_m`), Gauss-Newton.

    `fit_z`: None fits Z only when the normals fix it (horizontal surfaces carry enough weight); False never.
    """
    total = np.eye(4)
    current = np.asarray(points, float)
    pivot = current.mean(axis=0)
    for _ in range(LEVEL_ITERATIONS):
        residual = np.einsum("ij,ij->i", current - targets, normals)
        weight = _tukey(residual, kernel_m)
        if weight.sum() <= 0:
            break
        arm = current - pivot
        turn = normals[:, 1] * arm[:, 0] - normals[:, 0] * arm[:, 1]  # d(residual)/d(yaw): n · (Z × arm)
        jacobian = np.column_stack([turn, normals])
        solve_z = fit_z if fit_z is not None else _fixes_z(current - targets, normals, kernel_m)
        if not solve_z:
            jacobian = jacobian[:, :3]
        weighted = jacobian * weight[:, None]
        step, *_ = np.linalg.lstsq(weighted.T @ jacobian, -(weighted.T @ residual), rcond=None)
        yaw, shift = step[0], np.append(step[1:], 0.0)[:3]
        delta = np.eye(4)
        c, s = np.cos(yaw), np.sin(yaw)
        delta[:2, :2] = [[c, -s], [s, c]]
        delta[:3, 3] = pivot - delta[:3, :3] @ pivot + shift
        current = current @ delta[:3, :3].T + delta[:3, 3]
        total = delta @ total
        if abs(yaw) < 1e-9 and np.linalg.norm(shift) < 1e-7:
            break
    return total


def _fixes_z(offsets: np.ndarray, normals: np.ndarray, kernel_m: float) -> bool:
    """Whether correspondences (point − target offsets and target normals, (n, 3)) fix Z: horizontal surfaces
    carry `MIN_VERTICAL_SHARE` of their Tukey weight."""
    weight = _tukey(np.einsum("ij,ij->i", offsets, normals), kernel_m)
    return bool(np.sum(weight * normals[:, 2] ** 2) >= MIN_VERTICAL_SHARE * np.sum(weight))


def _levelled(matrix: np.ndarray) -> np.ndarray:
    """The level transform nearest `matrix`: its yaw (the rotation's turn about Z) and its translation."""
    yaw = np.arctan2(matrix[1, 0] - matrix[0, 1], matrix[0, 0] + matrix[1, 1])
    level = np.eye(4)
    level[:2, :2] = [[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]]
    level[:3, 3] = matrix[:3, 3]
    return level


def _tukey(residual: np.ndarray, kernel_m: float) -> np.ndarray:
    """Tukey's biweight, as Open3D's `TukeyLoss(k)`: (1 − (r/k)²)² inside ±k, 0 outside."""
    ratio = np.clip(np.abs(residual) / kernel_m, 0.0, 1.0)
    return (1 - ratio**2) ** 2


def _design_sample(surfaces: DesignSurfaces, centre: np.ndarray, low: np.ndarray, high: np.ndarray,
                   spacing_m: float, max_points: int, seed: int) -> o3d.geometry.PointCloud | None:
    """Points with normals on the design's triangles whose centroid lies in [low, high], centred on `centre`."""
    corners = surfaces.vertices[surfaces.triangles]
    centroid = corners.mean(axis=1)
    inside = np.all((centroid >= low) & (centroid <= high), axis=1) & (surfaces.triangle_areas > 1e-8)
    if not inside.any():
        return None
    triangles = surfaces.triangles[inside]
    used, local = np.unique(triangles, return_inverse=True)
    mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(surfaces.vertices[used] - centre),
                                     o3d.utility.Vector3iVector(local.reshape(-1, 3).astype(np.int32)))
    count = int(min(max_points, max(1000, surfaces.triangle_areas[inside].sum() / spacing_m**2)))
    o3d.utility.random.seed(seed)
    return mesh.sample_points_uniformly(number_of_points=count, use_triangle_normal=True)
