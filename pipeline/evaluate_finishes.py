"""Evaluation of wall finish maps against a building's truth (issue 15's targets: per-pixel accuracy ≥ 0.9, every
finish's recall ≥ 0.8).

Each found face is paired with its truth face as `evaluate_faces` pairs them. The truth's finish regions
(rectangles in the truth face's frame, later ones covering earlier ones) are drawn into the found face's
orthoimage grid by carrying each pixel centre through the world frame, so a face found a few millimetres off is
measured where it really is. Pixels count where the orthoimage sees the wall (valid, not an opening) and nothing
hangs on it (`TruthFace.covered`: there no finish is seen); the finish map is read at each pixel's cell.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from pipeline.evaluate_faces import evaluate_faces
from pipeline.finishes.classes import FINISHES, FLOOR_FINISHES
from pipeline.finishes.record import FinishMap, FloorFinishes, WallFinishes
from pipeline.geometry import WallFrame
from pipeline.models import BuildingTruth, TruthFace, TruthRoom

COVER_MARGIN_M = 0.01
"""Around what hangs on a face, this much more is left out (its shadow and edge pixels)."""


def paired_faces(found: Sequence[dict], truth: Sequence[TruthFace]) -> dict[str, TruthFace]:
    """Found wall id → its truth face (`evaluate_faces`'s pairing: same side, same plane, most overlap)."""
    by_id = {face.id: face for face in truth}
    matches = evaluate_faces(list(found), [face.model_dump() for face in truth]).matches
    return {m.found["id"]: by_id[m.truth["id"]] for m in matches}


def truth_finish_image(found: dict, face: TruthFace, shape: tuple[int, int], pixel_size_m: float
                       ) -> tuple[np.ndarray, np.ndarray]:
    """The true finish of each pixel of a found face's orthoimage.

    Args:
        found: the found face's wall record (`origin`, `u`, `normal`, world metres).
        face: its truth face, with `finishes` and `covered`.
        shape: (H, W) of the found face's orthoimage.
        pixel_size_m: its pixel edge, metres.

    Returns:
        (H, W) uint8 finish index (k for FINISHES[k − 1], 0 outside the truth face or where it lists no finish)
        and (H, W) bool where something hangs on the face.
    """
    height, width = shape
    u = (np.arange(width) + 0.5) * pixel_size_m
    v = (height - 1 - np.arange(height) + 0.5) * pixel_size_m
    world = WallFrame.from_wall(found).to_world(u[None, :], v[:, None])
    s, t, _ = WallFrame.from_wall(face.model_dump()).to_wall(world.reshape(-1, 3))
    s, t = s.reshape(shape), t.reshape(shape)
    classes = np.zeros(shape, np.uint8)
    for region in face.finishes:
        inside = (s >= region.u0) & (s < region.u1) & (t >= region.v0) & (t < region.v1)
        classes[inside] = FINISHES.index(region.finish) + 1
    classes[(s < 0) | (s > face.width) | (t < 0) | (t > face.height)] = 0
    covered = np.zeros(shape, bool)
    m = COVER_MARGIN_M
    for u0, v0, u1, v1 in face.covered:
        covered |= (s >= u0 - m) & (s <= u1 + m) & (t >= v0 - m) & (t <= v1 + m)
    return classes, covered


def predicted_image(finish_map: FinishMap, shape: tuple[int, int], cell_px: int) -> np.ndarray:
    """(H, W) uint8 finish index of every orthoimage pixel, from its cell (0 in the uncovered last rows)."""
    cells = finish_map.classes()
    out = np.zeros(shape, np.uint8)
    h, w = cells.shape
    out[: h * cell_px, : w * cell_px] = np.repeat(np.repeat(cells, cell_px, axis=0), cell_px, axis=1)
    return out


@dataclass
class FinishEvaluation:
    """Pixel counts: `confusion[i, j]` pixels of true finish i (`palette` order) given finish j, or none (last
    column: no finish given)."""

    confusion: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), np.int64))
    walls: int = 0
    """Walls (or floors) counted."""
    palette: tuple[str, ...] = FINISHES
    """The finishes told apart: `FINISHES` on walls, `FLOOR_FINISHES` on floors."""

    def __post_init__(self) -> None:
        if self.confusion.size == 0:
            self.confusion = np.zeros((len(self.palette), len(self.palette) + 1), np.int64)

    def add(self, predicted: np.ndarray, truth: np.ndarray, counted: np.ndarray) -> None:
        """Count the pixels of `counted` whose truth is a finish; a prediction of 0 lands in the last column."""
        keep = counted & (truth > 0)
        given = np.where(predicted[keep] > 0, predicted[keep].astype(np.int64) - 1, len(self.palette))
        np.add.at(self.confusion, (truth[keep].astype(np.int64) - 1, given), 1)
        self.walls += 1

    def summary(self) -> dict:
        """Accuracy, recall and precision per finish, and the confusion matrix (rows truth, columns given)."""
        total = int(self.confusion.sum())
        right = int(np.trace(self.confusion[:, : len(self.palette)]))
        per_class = {}
        for k, name in enumerate(self.palette):
            truth_k = int(self.confusion[k].sum())
            given_k = int(self.confusion[:, k].sum())
            per_class[name] = {
                "pixels": truth_k,
                "recall": round(int(self.confusion[k, k]) / truth_k, 4) if truth_k else None,
                "precision": round(int(self.confusion[k, k]) / given_k, 4) if given_k else None,
            }
        return {"walls": self.walls, "pixels": total, "accuracy": round(right / total, 4) if total else None,
                "per_finish": per_class, "classes": list(self.palette) + ["none"],
                "confusion": self.confusion.tolist()}


def record_image(finishes: WallFinishes | FloorFinishes, shape: tuple[int, int], pixel_size_m: float
                 ) -> np.ndarray:
    """(H, W) uint8 finish index of every orthoimage pixel, from a detections file's rectangles of a wall (u, v)
    or of a storey's floor (x, y from its origin; row 0 at the far edge, as `truth_floor_image` draws).
    A floor's index is into `FLOOR_FINISHES`, a wall's into `FINISHES`."""
    palette: tuple[str, ...] = FLOOR_FINISHES if isinstance(finishes, FloorFinishes) else FINISHES
    out = np.zeros(shape, np.uint8)
    height = shape[0]
    for region in finishes.regions:
        k = palette.index(region.finish) + 1
        for u0, v0, u1, v1 in region.rects:
            c0, c1 = int(round(u0 / pixel_size_m)), int(round(u1 / pixel_size_m))
            r0, r1 = height - int(round(v1 / pixel_size_m)), height - int(round(v0 / pixel_size_m))
            out[max(r0, 0): max(r1, 0), max(c0, 0): max(c1, 0)] = k
    return out


def evaluate_finish_images(predicted: dict[str, np.ndarray], found: Sequence[dict], seen: dict[str, np.ndarray],
                           truth: Sequence[TruthFace], *, pixel_size_m: float) -> FinishEvaluation:
    """Per-pixel finish accuracy of found faces against the truth faces.

    Args:
        predicted: found wall id → (H, W) uint8 finish index per orthoimage pixel (`predicted_image`,
            `record_image`).
        found: the found faces' wall records (world frames), as a detections file lists them.
        seen: found wall id → (H, W) bool orthoimage pixels that see the wall (valid and not an opening).
        truth: the building's truth faces.
        pixel_size_m: the orthoimages' pixel edge, metres.
    """
    evaluation = FinishEvaluation()
    pairs = paired_faces(found, truth)
    records = {wall["id"]: wall for wall in found}
    for wall_id, given in predicted.items():
        face = pairs.get(wall_id)
        if face is None or wall_id not in seen or not face.finishes:
            continue
        shape = seen[wall_id].shape
        classes, covered = truth_finish_image(records[wall_id], face, shape, pixel_size_m)
        evaluation.add(given, classes, seen[wall_id] & ~covered)
    return evaluation


FLOOR_EDGE_M = 0.02
"""Floor pixels this close to a room's edge or a region's are left out: the cell grid (2 cm) cannot place a
boundary closer, and a room's edge is a wall's foot."""


def truth_floor_image(origin: Sequence[float], shape: tuple[int, int], pixel_size_m: float,
                      rooms: Sequence[TruthRoom]) -> np.ndarray:
    """The true floor finish of each pixel of a storey's floor image.

    Args:
        origin: world metres of the image's corner (x0, y0, floor height), as `FloorFinishes.origin`.
        shape: (H, W) of the floor image; pixel (r, c) is at x0 + (c + ½)·res, y0 + (H − r − ½)·res.
        pixel_size_m: its pixel edge, metres.
        rooms: the truth rooms of that storey, with `floor` regions in painting order (world metres).

    Returns:
        (H, W) uint8 floor finish index (k for FLOOR_FINISHES[k − 1]; 0 outside every room, within
        `FLOOR_EDGE_M` of a room's or region's edge, or where the truth lists no floor finish).
    """
    height, width = shape
    x = origin[0] + (np.arange(width) + 0.5) * pixel_size_m
    y = origin[1] + (height - 1 - np.arange(height) + 0.5) * pixel_size_m
    classes = np.zeros(shape, np.uint8)
    edge = np.zeros(shape, bool)
    m = FLOOR_EDGE_M
    for room in rooms:
        for region in room.floor:
            cols = (x >= region.x0) & (x < region.x1)
            rows = (y >= region.y0) & (y < region.y1)
            classes[np.ix_(rows, cols)] = FLOOR_FINISHES.index(region.finish) + 1
            near_x = (np.abs(x - region.x0) < m) | (np.abs(x - region.x1) < m)
            near_y = (np.abs(y - region.y0) < m) | (np.abs(y - region.y1) < m)
            edge |= (rows[:, None] & near_x[None, :]) | (near_y[:, None] & cols[None, :])
    classes[edge] = 0
    return classes


def storey_rooms(truth: BuildingTruth, floor_z: float, extent: tuple[float, float, float, float],
                 reach_m: float = 0.3) -> list[TruthRoom]:
    """The truth rooms of the storey whose floor is within `reach_m` of `floor_z` (world metres) and whose floor
    regions cover most of `extent` (x0, y0, x1, y1 world metres: the floor image's), the nearest in height among
    equals: a terrace's houses have their ground floors at one height, each in its own plan."""
    near = [storey for storey in truth.storeys if abs(storey.floor_z - floor_z) <= reach_m]
    if not near:
        return []

    def covered(storey: str) -> float:
        x0, y0, x1, y1 = extent
        return sum(max(0.0, min(x1, r.x1) - max(x0, r.x0)) * max(0.0, min(y1, r.y1) - max(y0, r.y0))
                   for room in truth.rooms if room.storey == storey for r in room.floor)

    chosen = max(near, key=lambda storey: (covered(storey.id), -abs(storey.floor_z - floor_z)))
    return [room for room in truth.rooms if room.storey == chosen.id]


def image_extent(origin: Sequence[float], shape: tuple[int, int], pixel_size_m: float
                 ) -> tuple[float, float, float, float]:
    """(x0, y0, x1, y1) world metres of a floor image of `shape` (H, W) whose corner is `origin`."""
    return (float(origin[0]), float(origin[1]), float(origin[0]) + shape[1] * pixel_size_m,
            float(origin[1]) + shape[0] * pixel_size_m)


def has_floor_truth(truth: BuildingTruth) -> bool:
    """Whether the truth lists floor finishes (a truth written before floors had them lists none)."""
    return any(room.floor for room in truth.rooms)


def record_shape(record: FloorFinishes, pixel_size_m: float) -> tuple[int, int]:
    """(H, W) of the floor image a floor record's rectangles span, when that image itself is not at hand."""
    x1 = max((r[2] for region in record.regions for r in region.rects), default=0.0)
    y1 = max((r[3] for region in record.regions for r in region.rects), default=0.0)
    return int(np.ceil(y1 / pixel_size_m - 1e-6)), int(np.ceil(x1 / pixel_size_m - 1e-6))


@dataclass
class FloorScore:
    """A storey's floor scored: the pixels counted and what the truth and the detections say at each."""

    storey: str
    truth_storey: str | None
    """The truth storey its floor height was paired with (None: none within reach)."""
    truth: np.ndarray
    """(H, W) uint8 true floor finish index (0: none known there)."""
    given: np.ndarray
    """(H, W) uint8 floor finish index the detections give (0: none)."""
    counted: np.ndarray
    """(H, W) bool pixels counted: the floor image's pixels the scans saw, or every pixel without that image."""
    seen: bool
    """Whether `counted` is the scans' seen pixels."""


@dataclass
class FloorEvaluation:
    """The floors of a detections file scored per pixel against the truth rooms' floor regions."""

    finishes: FinishEvaluation = field(default_factory=lambda: FinishEvaluation(palette=FLOOR_FINISHES))
    storeys: list[FloorScore] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)
    """Truth storeys with floor finishes that no floor record was paired with."""

    def summary(self) -> dict:
        """`FinishEvaluation.summary` (`walls` counts floors), with each storey's figures and what was counted."""
        per_storey = []
        for score in self.storeys:
            alone = FinishEvaluation(palette=FLOOR_FINISHES)
            alone.add(score.given, score.truth, score.counted)
            figures = alone.summary()
            per_storey.append({"storey": score.storey, "truth_storey": score.truth_storey,
                               "pixels": figures["pixels"], "accuracy": figures["accuracy"],
                               "counted": "seen" if score.seen else "all"})
        return self.finishes.summary() | {"storeys": per_storey, "missing_storeys": self.missing}


def evaluate_floors(records: Sequence[FloorFinishes], truth: BuildingTruth, *, pixel_size_m: float,
                    seen: dict[str, np.ndarray] | None = None) -> FloorEvaluation:
    """Per-pixel floor finish accuracy of the storeys' floor records against the truth: what the floors benchmark
    and `asis evaluate` both measure.

    Each record is paired with the truth storey at its origin's height whose floor it covers (`storey_rooms`); the
    truth rooms' floor regions are drawn into the record's floor image grid (`truth_floor_image`) and the record's
    rectangles too (`record_image`).

    Args:
        records: a detections file's `floors` (world origins).
        truth: the building's truth, its rooms with `floor` regions.
        pixel_size_m: the floor images' pixel edge, metres.
        seen: storey → (H, W) bool pixels of its floor image the scans saw, the pixels counted (where something
            stands on the floor nothing is seen, as the benchmark counts); a storey without one counts every pixel
            of its record's extent whose truth is known.
    """
    seen = seen or {}
    evaluation = FloorEvaluation()
    paired: set[str] = set()
    for record in records:
        mask = seen.get(record.storey)
        shape = mask.shape if mask is not None else record_shape(record, pixel_size_m)
        rooms = storey_rooms(truth, record.origin[2], image_extent(record.origin, shape, pixel_size_m))
        classes = truth_floor_image(record.origin, shape, pixel_size_m, rooms)
        given = record_image(record, shape, pixel_size_m)
        counted = mask if mask is not None else np.ones(shape, bool)
        evaluation.finishes.add(given, classes, counted)
        truth_storey = rooms[0].storey if rooms else None
        if truth_storey is not None:
            paired.add(truth_storey)
        evaluation.storeys.append(FloorScore(record.storey, truth_storey, classes, given, counted, mask is not None))
    evaluation.missing = [s.id for s in truth.storeys if s.id not in paired and any(
        room.floor for room in truth.rooms if room.storey == s.id)]
    return evaluation
