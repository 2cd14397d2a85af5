"""The plan view's content (issue 14): each wall face as a line seen from above, with its review counts, the
face a click on the plan means, and the storeys' floor finishes under them with the floor point a click means
(issue 15). Viser-free, so the picking and the placing are tested without a browser.

Both faces of a partition lie 0.1–0.3 m apart on the plan; each is drawn a little into its own room, so that
the two are told apart by eye and by click.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from pipeline.finishes.overlay import finish_overlay
from pipeline.finishes.record import FinishMap, FloorFinishes
from pipeline.models import Detection

INSET_M = 0.12
"""How far into its room a face is drawn from its plane."""
PICK_SHARE = 0.04
"""A click picks the nearest face within this share of the plan's extent."""

FLOOR_BELOW_M = 0.01
"""A floor's finish map is drawn this far below the faces' feet, so the faces' lines stay on top."""

_COLOURS = {"none": (150, 150, 150), "open": (235, 170, 0), "done": (40, 170, 60)}
"""No elements; proposals still to review; everything on it reviewed."""


@dataclass(frozen=True)
class PlanFace:
    wall: str
    start: np.ndarray
    end: np.ndarray
    """(3,) world metres at the foot of the face, moved `INSET_M` into its room."""
    counts: tuple[int, int, int]
    """Proposed, confirmed, rejected."""

    @property
    def label(self) -> str:
        proposed, confirmed, rejected = self.counts
        return f"{self.wall}: {proposed} open · {confirmed} ✓ · {rejected} ✗"

    @property
    def colour(self) -> tuple[int, int, int]:
        if not any(self.counts):
            return _COLOURS["none"]
        return _COLOURS["open" if self.counts[0] else "done"]


def plan_faces(walls: Iterable[dict], elements: Iterable[Detection]) -> list[PlanFace]:
    """The faces of `walls` with the counts of their elements by status."""
    counts: dict[str, list[int]] = {}
    for element in elements:
        if element.wall is None:  # free-standing: on no face
            continue
        tally = counts.setdefault(element.wall, [0, 0, 0])
        tally[("proposed", "confirmed", "rejected").index(element.status)] += 1
    faces = []
    for wall in walls:
        origin, u, normal = (np.asarray(wall[k], float) for k in ("origin", "u", "normal"))
        flat_normal = normal * [1.0, 1.0, 0.0]
        inset = flat_normal / max(float(np.linalg.norm(flat_normal)), 1e-9) * INSET_M
        start = origin + inset
        faces.append(PlanFace(wall["id"], start, start + u * wall["width"],
                              tuple(counts.get(wall["id"], [0, 0, 0]))))  # type: ignore[arg-type]
    return faces


def plan_box(faces: list[PlanFace]) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) corners of the faces' lines, world metres."""
    ends = np.array([p for f in faces for p in (f.start, f.end)], float).reshape(-1, 3)
    return ends.min(axis=0), ends.max(axis=0)


def picked_face(faces: list[PlanFace], ray_origin: np.ndarray, ray_direction: np.ndarray) -> str | None:
    """The face whose line passes nearest where the ray meets the plan's floor (world metres), if within
    `PICK_SHARE` of the plan's extent; None for a ray that misses the floor or lands far from every face."""
    if not faces or abs(ray_direction[2]) < 1e-9:
        return None
    low, high = plan_box(faces)
    along = (low[2] - ray_origin[2]) / ray_direction[2]
    if along <= 0:
        return None
    hit = (np.asarray(ray_origin, float) + along * np.asarray(ray_direction, float))[:2]
    starts = np.array([f.start[:2] for f in faces])
    spans = np.array([f.end[:2] for f in faces]) - starts
    share = np.clip(np.einsum("ij,ij->i", hit - starts, spans) / np.maximum(np.einsum("ij,ij->i", spans, spans),
                                                                           1e-12), 0.0, 1.0)
    distances = np.linalg.norm(starts + share[:, None] * spans - hit, axis=1)
    nearest = int(np.argmin(distances))
    reach = PICK_SHARE * max(float(np.max(high[:2] - low[:2])), 1.0)
    return faces[nearest].wall if distances[nearest] <= reach else None


@dataclass(frozen=True)
class PlanFloor:
    """A storey's floor finish map as the plan draws it: an image lying flat, facing up."""

    storey: str
    rgba: np.ndarray
    """(H, W, 4) uint8, row 0 at the storey's +y edge (as the plan is seen from above, x to the right)."""
    centre: np.ndarray
    """(3,) world metres of the image's middle."""
    width_m: float
    height_m: float
    legend: dict[str, tuple[int, int, int]]


def plan_floors(floors: Iterable[tuple[FloorFinishes, FinishMap]], storeys: set[str] | None = None
                ) -> list[PlanFloor]:
    """The floor finish maps of `storeys` (None: all), each placed where its storey's floor lies."""
    drawn = []
    for record, finish_map in floors:
        if storeys is not None and record.storey not in storeys:
            continue
        rgba, legend = finish_overlay(finish_map, outline_px=1)
        u0, v0, u1, v1 = finish_map.bounds_m
        x0, y0, z = record.origin
        centre = np.array([x0 + (u0 + u1) / 2, y0 + (v0 + v1) / 2, z - FLOOR_BELOW_M])
        drawn.append(PlanFloor(record.storey, rgba, centre, u1 - u0, v1 - v0, legend))
    return drawn


def picked_floor(floors: Iterable[tuple[FloorFinishes, FinishMap]], ray_origin: np.ndarray, ray_direction: np.ndarray,
                 storeys: set[str] | None = None) -> tuple[str, float, float] | None:
    """(storey, x, y) world metres where the ray first meets a floor of `storeys` (None: all) inside its map,
    a floor with a region there before one without (a storey's map is transparent where its floor was not
    seen, so the click falls through to the one below); None for a ray that meets no map."""
    origin, direction = np.asarray(ray_origin, float), np.asarray(ray_direction, float)
    if origin.shape != (3,) or direction.shape != (3,) or not np.isfinite([*origin, *direction]).all():
        return None
    if abs(direction[2]) < 1e-9:
        return None
    hits = []
    for record, finish_map in floors:
        if storeys is not None and record.storey not in storeys:
            continue
        x0, y0, z = record.origin
        along = (z - origin[2]) / direction[2]
        if along <= 0:
            continue
        x, y = (origin + along * direction)[:2]
        u, v = x - x0, y - y0
        u0, v0, u1, v1 = finish_map.bounds_m
        if not (u0 <= u < u1 and v0 <= v < v1):
            continue
        hits.append((finish_map.region_at(u, v) == 0, float(along), record.storey, float(x), float(y)))
    if not hits:
        return None
    _, _, storey, x, y = min(hits)
    return storey, x, y
