"""Doors and windows of a wall (DESIGN.md §3.4), from its orthoimage.

An opening shows as a large rectangle with no return (a window, an open doorway) or with depth behind the
wall plane (a door leaf recessed in its frame, the reveals around a window). A door reaches the floor and is
at least 1.5 m tall; a window has a sill and stops below the ceiling. A hole that something in front of the
wall shadows (a cabinet, a radiator) is not an opening: `cover` marks pixels with points well in front.
"""

from __future__ import annotations

from typing import Literal

import cv2
import numpy as np

from pipeline.models import OpeningRecord, OrthoParams

_BEHIND_MM = -20.0
_DOOR_MIN_HEIGHT_M = 1.5
_WINDOW_MIN_SILL_M = 0.2


def find_openings(depth_mm: np.ndarray, valid: np.ndarray, cover: np.ndarray, wall_height_m: float,
                  params: OrthoParams) -> list[OpeningRecord]:
    """Opening rectangles in wall coordinates (metres), left to right.

    Args:
        depth_mm: (H, W) float32 depth from the wall plane, mm, NaN where not seen.
        valid: (H, W) bool, observed or pinhole-filled.
        cover: (H, W) bool, hidden by clutter from every scanner (see `ortho.shadows`): not a hole.
        wall_height_m: tells a door (from the floor) from a window.
        params: pixel size and opening thresholds.
    """
    res = params.pixel_size_m
    height = depth_mm.shape[0]
    behind = valid & (np.nan_to_num(depth_mm, nan=0.0) < _BEHIND_MM)
    evidence = (~valid | behind).astype(np.uint8)
    evidence = cv2.morphologyEx(evidence, cv2.MORPH_OPEN, np.ones((5, 5), np.uint8))
    evidence = cv2.morphologyEx(evidence, cv2.MORPH_CLOSE, np.ones((9, 9), np.uint8))
    count, labels, stats, _ = cv2.connectedComponentsWithStats(evidence, connectivity=4)
    found = []
    smallest = params.opening_min_m / res
    for label in range(1, count):
        x, y, w, h, area = stats[label]
        if w < smallest or h < smallest or area < 0.6 * w * h:
            continue
        region = labels[y : y + h, x : x + w] == label
        if cover[y : y + h, x : x + w][region].mean() > 0.3:
            continue  # shadow of something standing in front
        c0, c1 = _edges(region.mean(axis=0))
        r0, r1 = _edges(region.mean(axis=1))
        u0, u1 = (x + c0) * res, (x + c1) * res
        v1, v0 = (height - (y + r0)) * res, (height - (y + r1)) * res
        kind = _kind(v0, v1, wall_height_m)
        if kind is not None:
            found.append(OpeningRecord(kind=kind, u0=round(u0, 4), v0=round(max(v0, 0.0), 4), u1=round(u1, 4),
                                       v1=round(v1, 4)))
    return sorted(found, key=lambda o: o.u0)


def _edges(profile: np.ndarray) -> tuple[int, int]:
    """First and one-past-last index where the share of opening pixels reaches one half."""
    inside = np.flatnonzero(profile >= 0.5)
    if len(inside) == 0:
        return 0, len(profile)
    return int(inside[0]), int(inside[-1]) + 1


def _kind(v0: float, v1: float, wall_height_m: float) -> Literal["door", "window"] | None:
    if v0 < 0.05 and v1 - v0 >= _DOOR_MIN_HEIGHT_M and v1 < wall_height_m - 0.05:
        return "door"
    if v0 >= _WINDOW_MIN_SILL_M and v1 < wall_height_m - 0.05:
        return "window"
    return None


def opening_mask(openings: list[OpeningRecord], shape: tuple[int, int], pixel_size_m: float) -> np.ndarray:
    """(H, W) bool: pixels inside any opening."""
    mask = np.zeros(shape, bool)
    height = shape[0]
    for o in openings:
        c0, c1 = int(round(o.u0 / pixel_size_m)), int(round(o.u1 / pixel_size_m))
        r0, r1 = height - int(round(o.v1 / pixel_size_m)), height - int(round(o.v0 / pixel_size_m))
        mask[max(r0, 0) : max(r1, 0), max(c0, 0) : max(c1, 0)] = True
    return mask
