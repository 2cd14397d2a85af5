"""Coarse alignment of scanned walls to a design's wall faces, without picked points (issue 13 item 4).

Hypothesise and verify, in the manner of Hough voting for registration:
1. **Yaw.** Every (scanned wall, design face) pair proposes the turn that makes their normals agree; the
   proposals, weighted by both areas, are histogrammed on the circle (0.25° bins, smoothed) and each peak is a
   hypothesis. A rectangular building gives four peaks 90° apart: all are kept and the score decides.
2. **Plan translation.** Under a yaw, a pair with agreeing normals `m` constrains `m · t` (the wall's plane onto
   the face's): a 1-D vote per wall direction. The strongest offsets of the two strongest non-parallel
   directions give translations (one 2×2 solve each).
3. **Height.** Pairs that overlap in plan vote for the shift that puts the scanned wall's bottom on the face's.
4. **Score.** The wall area that then lies within a few centimetres of a design face with the same normal
   (`pipeline.bim.face_match`); the best hypothesis wins, and the best one clearly different from it is kept to
   tell an ambiguous design (a symmetric building, identical storeys) from a clear answer.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.bim.face_match import ScanFaces, overlaps
from pipeline.bim.surfaces import PlanarFaces

YAW_BIN_DEG = 0.25
YAW_SMOOTH_DEG = 0.5
YAW_SEPARATION_DEG = 2.0
"""Yaw peaks closer than this are one hypothesis."""
VOTE_WINDOW_M = 0.05
"""Half-width of the window an offset or height peak gathers its votes in."""
MIN_AXIS_ANGLE_DEG = 20.0
"""Two wall directions closer than this do not fix a translation together."""
MAX_SCAN_WALLS = 200
"""The largest walls vote (a few hundred fix any building; votes grow as walls × faces)."""
DISTINCT_YAW_DEG = 1.0
DISTINCT_SHIFT_M = 0.25
"""A runner-up placement differs from the best by more than these."""


@dataclass(frozen=True)
class Hypothesis:
    matrix: np.ndarray
    """(4, 4) scans → design."""
    covered: float
    """Share of the scanned wall area on a design face (at the coarse tolerance)."""

    @property
    def yaw_deg(self) -> float:
        return float(np.degrees(np.arctan2(self.matrix[1, 0], self.matrix[0, 0])))


@dataclass(frozen=True)
class CoarseResult:
    best: Hypothesis
    runner_up: Hypothesis | None
    """The best hypothesis clearly different from `best`, None when there was no other."""


def level_matrix(yaw_rad: float, shift: np.ndarray) -> np.ndarray:
    """(4, 4): a turn of `yaw_rad` about Z, then `shift` (3,)."""
    matrix = np.eye(4)
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    matrix[:2, :2] = [[c, -s], [s, c]]
    matrix[:3, 3] = shift
    return matrix


def coarse_alignment(walls: ScanFaces, faces: PlanarFaces, *, distance_m: float, angle_deg: float,
                     yaw_hypotheses: int = 12, offset_hypotheses: int = 6, plan_keep: int = 8) -> CoarseResult:
    """The best yaw + translation hypothesis for `walls` (scan frame, some vertical) onto `faces`.

    Args:
        walls: the scanned walls; at least two directions among the vertical ones (the caller checks).
        faces: the design's vertical wall faces (at least one).
        distance_m, angle_deg: the tolerances a wall lies on a face within, while scoring.
        yaw_hypotheses: peaks of the yaw histogram tried.
        offset_hypotheses: offset peaks tried per wall direction.
        plan_keep: plan hypotheses (yaw and plan translation) whose heights are then tried.
    """
    voting = _voting_walls(walls)
    total_area = float(walls.area[walls.vertical].sum())
    plans: list[tuple[float, np.ndarray]] = []
    for yaw in _yaw_peaks(voting, faces, yaw_hypotheses):
        for shift in _plan_shifts(voting, faces, yaw, offset_hypotheses, angle_deg):
            matrix = level_matrix(yaw, np.array([shift[0], shift[1], 0.0]))
            found = overlaps(matrix, walls, faces, distance_m=distance_m, angle_deg=angle_deg, use_height=False)
            plans.append((float(found.covered(walls).sum()), matrix))
    plans.sort(key=lambda item: -item[0])
    centre = np.append(np.average(voting.origin, axis=0, weights=voting.area), 1.0)
    hypotheses: list[Hypothesis] = []
    for _, matrix in _distinct(plans, plan_keep, centre):
        plan = overlaps(matrix, walls, faces, distance_m=distance_m, angle_deg=angle_deg, use_height=False)
        for dz in _heights(plan.on, plan.length, plan.bottom_gap):
            moved = matrix.copy()
            moved[2, 3] = dz
            found = overlaps(moved, walls, faces, distance_m=distance_m, angle_deg=angle_deg)
            hypotheses.append(Hypothesis(moved, float(found.covered(walls).sum()) / total_area))
    if not hypotheses:  # the design's walls all face one way (or none agrees with a scanned wall)
        return CoarseResult(Hypothesis(np.eye(4), 0.0), None)
    hypotheses.sort(key=lambda h: -h.covered)
    best = hypotheses[0]
    runner_up = next((h for h in hypotheses[1:] if _differ(h.matrix, best.matrix, centre)), None)
    return CoarseResult(best, runner_up)


def _voting_walls(walls: ScanFaces) -> ScanFaces:
    """The vertical walls, the largest `MAX_SCAN_WALLS` of them."""
    index = np.flatnonzero(walls.vertical)
    return walls.subset(index[np.argsort(-walls.area[index], kind="stable")[:MAX_SCAN_WALLS]])


def _yaw_peaks(walls: ScanFaces, faces: PlanarFaces, count: int) -> list[float]:
    """Radians: the turns that bring most scanned area onto design faces of the same normal, strongest first."""
    scan_yaw = np.arctan2(walls.normal[:, 1], walls.normal[:, 0])
    face_yaw = np.arctan2(faces.normal[:, 1], faces.normal[:, 0])
    turn = np.mod(face_yaw[None, :] - scan_yaw[:, None], 2 * np.pi).ravel()
    weight = (walls.area[:, None] * faces.area[None, :]).ravel()
    bins = int(round(360 / YAW_BIN_DEG))
    histogram = np.bincount((turn / (2 * np.pi) * bins).astype(int) % bins, weight, bins)
    half = int(3 * YAW_SMOOTH_DEG / YAW_BIN_DEG)
    kernel = np.exp(-0.5 * (np.arange(-half, half + 1) * YAW_BIN_DEG / YAW_SMOOTH_DEG) ** 2)
    smooth = np.convolve(np.concatenate([histogram[-half:], histogram, histogram[:half]]), kernel, "valid")
    is_peak = (smooth >= np.roll(smooth, 1)) & (smooth > np.roll(smooth, -1)) & (smooth > 0.02 * smooth.max())
    peaks: list[float] = []
    for k in np.flatnonzero(is_peak)[np.argsort(-smooth[is_peak], kind="stable")]:
        centre = (k + 0.5) * 2 * np.pi / bins
        if any(abs(_wrap(centre - p)) < np.deg2rad(YAW_SEPARATION_DEG) for p in peaks):
            continue
        near = np.abs(_wrap(turn - centre)) < np.deg2rad(YAW_SEPARATION_DEG / 2)
        # the weighted circular mean of the proposals under the peak: finer than a bin
        refined = centre + np.angle(np.sum(weight[near] * np.exp(1j * _wrap(turn[near] - centre))))
        peaks.append(float(refined))
        if len(peaks) == count:
            break
    return peaks


def _plan_shifts(walls: ScanFaces, faces: PlanarFaces, yaw: float, count: int, angle_deg: float) -> list[np.ndarray]:
    """(2,) plan translations under `yaw`: offsets voted along the two strongest non-parallel wall directions."""
    rotation = level_matrix(yaw, np.zeros(3))[:3, :3]
    normal, origin = walls.normal @ rotation.T, walls.origin @ rotation.T
    agree = (normal @ faces.normal.T) >= np.cos(np.deg2rad(angle_deg))
    scan_index, face_index = np.nonzero(agree)
    if not len(scan_index):
        return []
    # the direction of each pair: its face's normal, modulo a half turn, in 1° classes
    direction = np.mod(np.degrees(np.arctan2(faces.normal[face_index, 1], faces.normal[face_index, 0])), 180.0)
    axis_class = np.round(direction).astype(int) % 180
    weight = np.minimum(walls.width[scan_index], faces.s_range[face_index, 1] - faces.s_range[face_index, 0])
    strength = np.bincount(axis_class, weight, 180)
    axes: list[tuple[np.ndarray, np.ndarray]] = []  # (axis (2,), offset peaks)
    for axis_deg in np.argsort(-strength, kind="stable"):
        if strength[axis_deg] <= 0 or len(axes) == 3:
            break
        if any(_axis_angle(axis_deg, np.degrees(np.arctan2(a[1], a[0]))) < MIN_AXIS_ANGLE_DEG / 2 for a, _ in axes):
            continue
        members = np.abs(((direction - axis_deg + 90) % 180) - 90) < 1.0
        axis_rad = np.deg2rad(np.average(axis_deg + (((direction[members] - axis_deg + 90) % 180) - 90),
                                         weights=weight[members]))
        axis = np.array([np.cos(axis_rad), np.sin(axis_rad)])
        face_normal = faces.normal[face_index[members], :2]
        sign = np.sign(face_normal @ axis)
        gap = faces.offset[face_index[members]] - np.einsum("ij,ij->i", face_normal, origin[scan_index[members], :2])
        axes.append((axis, _peaks(sign * gap, weight[members], count)))
    shifts = []
    for k, (first, first_peaks) in enumerate(axes):
        for second, second_peaks in axes[k + 1:]:
            if _axis_angle(np.degrees(np.arctan2(*first[::-1])), np.degrees(np.arctan2(*second[::-1]))) < (
                    MIN_AXIS_ANGLE_DEG):
                continue
            system = np.array([first, second])
            for a in first_peaks:
                for b in second_peaks:
                    shifts.append(np.linalg.solve(system, np.array([a, b])))
    return shifts


def _peaks(values: np.ndarray, weight: np.ndarray, count: int) -> np.ndarray:
    """The centres of the `count` heaviest windows (±VOTE_WINDOW_M) of weighted 1-D votes, refined to their
    weighted mean; votes taken by a peak are not counted again."""
    order = np.argsort(values, kind="stable")
    values, weight = values[order], weight[order]
    remaining = weight.copy()
    peaks = []
    for _ in range(count):
        cumulative = np.concatenate([[0.0], np.cumsum(remaining)])
        low = np.searchsorted(values, values - VOTE_WINDOW_M, "left")
        high = np.searchsorted(values, values + VOTE_WINDOW_M, "right")
        mass = cumulative[high] - cumulative[low]
        k = int(np.argmax(mass))
        if mass[k] <= 0:
            break
        window = slice(low[k], high[k])
        peaks.append(float(np.average(values[window], weights=remaining[window] + 1e-12)))
        remaining[window] = 0.0
    return np.array(peaks)


def _heights(on: np.ndarray, length: np.ndarray, bottom_gap: np.ndarray, count: int = 3) -> np.ndarray:
    """Z shifts that put the bottoms of walls on the bottoms of the faces they lie on in plan, strongest first."""
    if not on.any():
        return np.zeros(1)
    return _peaks(bottom_gap[on], length[on], count)


def _distinct(plans: list[tuple[float, np.ndarray]], count: int,
              centre: np.ndarray) -> list[tuple[float, np.ndarray]]:
    kept: list[tuple[float, np.ndarray]] = []
    for score, matrix in plans:
        if all(_differ(matrix, other, centre) for _, other in kept):
            kept.append((score, matrix))
            if len(kept) == count:
                break
    return kept


def _differ(a: np.ndarray, b: np.ndarray, centre: np.ndarray) -> bool:
    """Placements further apart than DISTINCT_YAW_DEG, or than DISTINCT_SHIFT_M at `centre` (4,), the middle
    of the scanned walls (homogeneous)."""
    turn = np.degrees(abs(_wrap(np.arctan2(a[1, 0], a[0, 0]) - np.arctan2(b[1, 0], b[0, 0]))))
    return bool(turn > DISTINCT_YAW_DEG or np.linalg.norm((a - b) @ centre) > DISTINCT_SHIFT_M)


def _axis_angle(a_deg: float, b_deg: float) -> float:
    """Degrees between two directions taken modulo a half turn, in [0, 90]."""
    return float(abs(((a_deg - b_deg + 90) % 180) - 90))


def _wrap(angle: np.ndarray | float) -> np.ndarray:
    return np.mod(np.asarray(angle) + np.pi, 2 * np.pi) - np.pi
