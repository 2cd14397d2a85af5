"""Local crops: the full-resolution points of one wall (the browser gets a decimated preview of the whole
project, DESIGN.md §6, so detail is shown per wall on request)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.io import Scan


@dataclass
class Crop:
    xyz: np.ndarray
    """(N, 3) float32, local frame."""
    rgb: np.ndarray
    """(N, 3) uint8."""
    available: int
    """Points in the crop region before the budget was applied."""


def wall_crop(scans: list[Scan], wall: dict, offset: np.ndarray, *, depth_m: float = 0.3, margin_m: float = 0.1,
              budget: int = 1_500_000, seed: int = 0) -> Crop:
    """Points within `depth_m` of the wall plane (either side) and inside its rectangle grown by `margin_m`,
    every one of them up to `budget` (a uniform sample beyond it). `wall` is in world coordinates (the
    contract's frame), scans in the local frame `world - offset`."""
    origin = np.asarray(wall["origin"], float) - np.asarray(offset, float)
    axes = np.array([wall["u"], wall["v"], wall["normal"]], np.float32)
    low = np.array([-margin_m, -margin_m, -depth_m])
    high = np.array([wall["width"] + margin_m, wall["height"] + margin_m, depth_m])
    parts_xyz, parts_rgb = [], []
    for scan in scans:
        if not scan.n_points:
            continue
        local = (np.asarray(scan.xyz, np.float32) - origin.astype(np.float32)) @ axes.T
        keep = np.all((local >= low) & (local <= high), axis=1)
        parts_xyz.append(np.asarray(scan.xyz)[keep])
        parts_rgb.append(np.asarray(scan.rgb)[keep])
    xyz = np.concatenate(parts_xyz) if parts_xyz else np.zeros((0, 3), np.float32)
    rgb = np.concatenate(parts_rgb) if parts_rgb else np.zeros((0, 3), np.uint8)
    available = len(xyz)
    if available > budget:
        take = np.sort(np.random.default_rng(seed).choice(available, size=budget, replace=False))
        xyz, rgb = xyz[take], rgb[take]
    return Crop(xyz.astype(np.float32), rgb.astype(np.uint8), available)
