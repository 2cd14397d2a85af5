"""Local crops: the full-resolution points of one wall (the browser gets a decimated preview of the whole
project, DESIGN.md §6, so detail is shown per wall on request)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.geometry import WallFrame
from pipeline.io import Scan


@dataclass
class Crop:
    xyz: np.ndarray
    """(N, 3) float32, local frame."""
    rgb: np.ndarray
    """(N, 3) uint8."""
    available: int
    """Points in the crop region before the budget was applied."""


def wall_crop(
    scans: list[Scan],
    wall: dict,
    offset: np.ndarray,
    *,
    depth_m: float = 0.3,
    margin_m: float = 0.1,
    budget: int = 1_500_000,
    seed: int = 0,
) -> Crop:
    """The full-resolution points near one wall.

    Args:
        scans: in the project's local frame, `world - offset`.
        wall: the detections-file wall (DESIGN.md §4.4), world metres, with `width` and `height`.
        offset: (3,) the project's world offset, metres.
        depth_m: how far from the wall plane (either side) a point may be.
        margin_m: how far the wall's rectangle is grown on each side.
        budget: most points returned; beyond it a uniform sample (seeded by `seed`).
        seed: of that sample.

    Returns:
        The points (local frame) and their colours, and how many there were before the budget.
    """
    frame = WallFrame.from_wall(wall).translated(-np.asarray(offset, float))
    parts_xyz, parts_rgb = [], []
    for scan in scans:
        if not scan.n_points:
            continue
        s, t, depth = frame.to_wall(np.asarray(scan.xyz, np.float32))
        keep = ((np.abs(depth) <= depth_m) & (s >= -margin_m) & (s <= wall["width"] + margin_m)
                & (t >= -margin_m) & (t <= wall["height"] + margin_m))
        parts_xyz.append(np.asarray(scan.xyz)[keep])
        parts_rgb.append(np.asarray(scan.rgb)[keep])
    xyz = np.concatenate(parts_xyz) if parts_xyz else np.zeros((0, 3), np.float32)
    rgb = np.concatenate(parts_rgb) if parts_rgb else np.zeros((0, 3), np.uint8)
    available = len(xyz)
    if available > budget:
        take = np.sort(np.random.default_rng(seed).choice(available, size=budget, replace=False))
        xyz, rgb = xyz[take], rgb[take]
    return Crop(xyz.astype(np.float32), rgb.astype(np.uint8), available)
