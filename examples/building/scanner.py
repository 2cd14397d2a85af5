"""A simulated terrestrial laser scanner: rays on a regular angular grid from each station, cast with
Open3D's ray-casting scene, with the faults of real scans.

Density falls with distance because the grid is angular; occlusion shadows come from the ray casting itself;
range noise is Gaussian along the ray (more on the tiles, with outliers); grazing returns are lost. Colour is
the surface albedo under uneven light (ceiling lamps), times each station's exposure and white balance, with a
flash highlight on glossy surfaces where the beam meets them head on.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import open3d as o3d

from examples.building.scene import Surface

RAY_CHUNK = 2_000_000


class Site(Protocol):
    """What the scanner needs of a scene besides its surfaces (a corridor `Layout`, a `House`)."""

    stations: np.ndarray
    """(k, 3) scanner positions, world metres."""
    station_yaw: np.ndarray
    """(k,) radians."""

    def light(self, points: np.ndarray) -> np.ndarray:
        """Illumination factor (n,) at world points (n, 3)."""
        ...


@dataclass(frozen=True)
class StationScan:
    position: np.ndarray
    """(3,) world metres."""
    pose: np.ndarray
    """(4, 4) scanner frame → world."""
    points: np.ndarray
    """(n, 3) float32, scanner frame."""
    colours: np.ndarray
    """(n, 3) uint8."""


def station_scans(site: Site, surfaces: list[Surface], seed: int, angular_step_deg: float) -> Iterator[StationScan]:
    """Scan `surfaces` from each of the site's stations in turn, yielding each station's scan as it is made (so
    a writer holds one station's points at a time, whatever the number of stations)."""
    scene = o3d.t.geometry.RaycastingScene()
    for surface in surfaces:
        scene.add_triangles(o3d.core.Tensor.from_numpy(surface.vertices.astype(np.float32)),
                            o3d.core.Tensor.from_numpy(surface.triangles.astype(np.uint32)))
    directions = _ray_grid(angular_step_deg)
    rng = np.random.default_rng(seed + 2000)
    for k in range(len(site.stations)):
        yield _scan_one(scene, surfaces, site, directions, k, rng)


def _ray_grid(step_deg: float) -> np.ndarray:
    """Unit directions in the scanner frame: full turn in azimuth, −60° to +90° in elevation."""
    azimuth = np.deg2rad(np.arange(0.0, 360.0, step_deg))
    elevation = np.deg2rad(np.arange(-60.0, 90.0, step_deg))
    az, el = np.meshgrid(azimuth, elevation, indexing="ij")
    return np.column_stack([(np.cos(el) * np.cos(az)).ravel(), (np.cos(el) * np.sin(az)).ravel(),
                            np.sin(el).ravel()]).astype(np.float32)


def _scan_one(scene: o3d.t.geometry.RaycastingScene, surfaces: list[Surface], site: Site,
              local_directions: np.ndarray, k: int, rng: np.random.Generator) -> StationScan:
    position = site.stations[k]
    yaw = site.station_yaw[k]
    rotation = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = rotation, position
    exposure = rng.uniform(0.75, 1.2)
    white_balance = rng.uniform(0.88, 1.12, 3)
    points, colours = [], []
    for start in range(0, len(local_directions), RAY_CHUNK):
        local = local_directions[start : start + RAY_CHUNK]
        world = local @ rotation.T.astype(np.float32)
        rays = np.hstack([np.broadcast_to(position.astype(np.float32), world.shape), world])
        hit = scene.cast_rays(o3d.core.Tensor.from_numpy(rays))
        distance = hit["t_hit"].numpy()
        geometry = hit["geometry_ids"].numpy()
        normal = hit["primitive_normals"].numpy()
        cosine = np.abs(np.einsum("ij,ij->i", normal, world))
        keep = np.isfinite(distance) & (distance < 40.0) & (cosine > 0.06)
        distance, geometry, cosine, local, world = (a[keep] for a in (distance, geometry, cosine, local, world))
        noisy = distance.astype(np.float64) + _range_error(surfaces, geometry, distance, rng)
        hit_world = position + world.astype(np.float64) * distance[:, None]
        colour = _shade(surfaces, geometry, hit_world, cosine, site, exposure, white_balance, rng)
        points.append((local.astype(np.float64) * noisy[:, None]).astype(np.float32))
        colours.append(colour)
    return StationScan(position, pose, np.concatenate(points), np.concatenate(colours))


def _range_error(surfaces: list[Surface], geometry: np.ndarray, distance: np.ndarray,
                 rng: np.random.Generator) -> np.ndarray:
    sigma = np.array([s.range_noise_m for s in surfaces])[geometry] + 0.0002 * distance
    error = rng.normal(0.0, 1.0, len(distance)) * sigma
    outlier_rate = np.array([s.outlier_rate for s in surfaces])[geometry]
    outliers = rng.random(len(distance)) < outlier_rate
    error[outliers] += rng.uniform(-0.15, 0.3, int(outliers.sum()))
    return error


def _shade(surfaces: list[Surface], geometry: np.ndarray, points: np.ndarray, cosine: np.ndarray,
           site: Site, exposure: float, white_balance: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    albedo = np.empty((len(points), 3), np.float64)
    order = np.argsort(geometry, kind="stable")
    bounds = np.searchsorted(geometry[order], np.arange(len(surfaces) + 1))
    for g, surface in enumerate(surfaces):
        rows = order[bounds[g] : bounds[g + 1]]
        if len(rows):
            albedo[rows] = surface.albedo(points[rows])
    light = site.light(points)
    colour = albedo * light[:, None] * exposure * white_balance
    glossy = np.array([s.glossy for s in surfaces])[geometry]
    flash = np.where(glossy, np.clip((cosine - 0.95) / 0.05, 0.0, 1.0) ** 2, 0.0)
    colour = colour * (1 - flash[:, None]) + 252.0 * flash[:, None]
    colour += rng.normal(0.0, 2.0, colour.shape)
    return np.clip(np.rint(colour), 0, 255).astype(np.uint8)
