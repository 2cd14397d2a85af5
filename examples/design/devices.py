"""Where the design puts each device: the built objects, the planted deviations, and the design's own extras.

A designer places a wall device on the wall, not on its finished face: Revit families sit on the wall's axis
or its core, their origin where the family author put it, so the body of a socket lies anywhere from inside the
wall to a hand's breadth in front of it. Each device's body centre therefore lies on the line through its
face point along the face normal, at a distance from the wall's *axis* drawn from a log-normal distribution
(median 6 cm, capped at 28 cm) and never on the face itself: a check has to project design components onto
the wall, it cannot take their centres as face points.

Planted deviations (a fixed share of the built objects, chosen by the seed): some built objects are left out
of the design (a check reports them *extra*), some designed devices stand on faces where nothing was built
(*missing*), some are designed 0.3–0.8 m along the face from where they were built (*displaced* at a 50 mm
tolerance); all others are designed where they were built, within a few mm in the face plane (*found*). The
design also carries smoke detectors, data outlets and thermostats, which the library lacks (*not checked*).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from examples.design.building import DesignBuilding
from examples.design.families import FAMILIES, Family
from examples.design.truth import Status
from pipeline.geometry import WallFrame
from pipeline.models import UNKNOWN, TruthFace

AXIS_MEDIAN_M = 0.06
AXIS_SIGMA = 0.6
"""Of log(distance from the axis): ~90 % of the devices within 13 cm of it."""
AXIS_MAX_M = 0.28
OFF_FACE_MIN_M = 0.005
"""No device body is centred closer than this to its face plane."""
FOUND_NOISE_M = 0.003
"""A found device is designed within this of its built position, in each of the face's directions."""
SHIFT_M = (0.3, 0.8)
"""How far along its face a displaced device is designed from where it was built."""
SHARES = {"extra": 1 / 30, "missing": 1 / 30, "displaced": 1 / 25}
"""Planted deviations per built object (at least two of each)."""
CLEARANCE_M = 0.4
"""A device designed where nothing was built keeps this far from every built object and other device."""
MISSING_CLEAR_M = 1.5
"""A missing device is designed this far from every built object of its type, so that no check can take it
for a displaced one."""
_EDGE_M = 0.05
_SAME_TYPE_CLEAR_M = 1.0
"""A displaced device is designed this far from every other built object of its type, so it can only be
matched to its own."""
_UNCHECKED_HEIGHTS = {"data_outlet": 0.3, "thermostat": 1.5}
_UNCHECKED_ROOMS = ("office", "meeting", "storage", "kitchen")


@dataclass(frozen=True)
class Intent:
    """A device as designed, before it is placed off its face."""

    kind: str
    storey: str
    face: str | None
    """None: on the ceiling of a room of `storey`."""
    point: np.ndarray
    """(3,) on the face plane (or the ceiling), example metres: where a detection of it would be."""
    normal: np.ndarray
    """(3,) out of the face (down from the ceiling)."""
    u: np.ndarray
    """(3,) horizontal along the face, to the right seen from the room."""
    size: tuple[float, float]
    """Width along `u`, height, metres."""
    status: Status
    truth_id: str | None = None
    shift_m: float | None = None


@dataclass(frozen=True)
class PlacedDevice:
    intent: Intent
    family: Family
    center: np.ndarray
    """(3,) centre of the body box, example metres."""
    depth: float
    """Of the body box along `intent.normal`."""
    axis_distance: float | None
    off_face: float
    facing: bool


def built_intents(objects: Sequence[dict], building: DesignBuilding) -> list[Intent]:
    """Every truth object of a library type (`truth.json` entries with their face) designed where it was built:
    `unknown` objects (a radiator, a notice board) and free-standing ones (no wall: a bin, a cabinet) are not in
    a design's device schedule."""
    intents = []
    for obj in (o for o in objects if o["type"] != UNKNOWN and o.get("wall") is not None):
        face = building.faces[obj["wall"]]
        frame = WallFrame.from_wall(face)
        intents.append(Intent(obj["type"], face.storey, face.id, np.asarray(obj["center"], float), frame.normal,
                              frame.u, (float(obj["size"][0]), float(obj["size"][1])), "found", obj["id"], 0.0))
    return intents


def plant_deviations(intents: list[Intent], building: DesignBuilding, rng: np.random.Generator) -> tuple[
        list[Intent], list[str]]:
    """Leave some built objects out, move some along their face, add some where nothing was built, and jitter
    the rest by a few mm (see the module docstring). Returns the design's intents and the left-out truth ids."""
    count = {what: max(2, round(share * len(intents))) for what, share in SHARES.items()}
    order = list(rng.permutation(len(intents)))
    left_out = sorted(order[:count["extra"]])
    kept = [intents[k] for k in order[count["extra"]:]]
    built = np.array([i.point for i in intents]).reshape(-1, 3)
    kinds = np.array([i.kind for i in intents])
    designed: list[Intent] = []
    moved = 0
    for intent in kept:
        if moved < count["displaced"]:
            shifted = _displaced(intent, building, built, kinds, rng)
            if shifted is not None:
                designed.append(shifted)
                moved += 1
                continue
        designed.append(_jittered(intent, rng))
    taken = np.concatenate([built, np.array([i.point for i in designed]).reshape(-1, 3)])
    for _ in range(count["missing"]):
        model = intents[int(rng.integers(len(intents)))]
        height = float(model.point[2]) - building.storey(model.storey).floor_z
        missing = _somewhere(model.kind, model.size, height, building, taken, rng, "missing",
                             same=built[kinds == model.kind])
        if missing is not None:
            designed.append(missing)
            taken = np.vstack([taken, missing.point])
    return designed, [str(intents[k].truth_id) for k in left_out]


def unchecked_intents(building: DesignBuilding, taken: np.ndarray, rng: np.random.Generator) -> list[Intent]:
    """A smoke detector on every room's ceiling; a data outlet and a thermostat in each office, meeting room,
    store and kitchen, where no built object is."""
    intents = []
    taken = np.asarray(taken, float).reshape(-1, 3)
    for room in building.rooms:
        storey = building.storey(room.storey)
        centre = np.append(room.polygon.mean(axis=0), storey.ceiling_z)
        size = FAMILIES["smoke_detector"][0].size_m
        intents.append(Intent("smoke_detector", room.storey, None, centre, np.array([0.0, 0.0, -1.0]),
                              np.array([1.0, 0.0, 0.0]), size, "not_checked"))
        if room.kind not in _UNCHECKED_ROOMS:
            continue
        for kind, height in _UNCHECKED_HEIGHTS.items():
            item = _somewhere(kind, FAMILIES[kind][0].size_m, height, building, taken, rng, "not_checked",
                              room=room.id)
            if item is not None:
                intents.append(item)
                taken = np.vstack([taken, item.point])
    return intents


def place_devices(intents: Sequence[Intent], building: DesignBuilding, rng: np.random.Generator) -> list[
        PlacedDevice]:
    """Each intent's family, body centre (off its wall's axis by a drawn distance, see the module docstring)
    and facing (half the devices, chosen by `rng`)."""
    facing = rng.permutation(len(intents)) % 2 == 0
    placed = []
    for intent, faces in zip(intents, facing):
        options = FAMILIES[intent.kind]
        family = options[int(rng.integers(len(options)))]
        if intent.face is None:  # hanging from the ceiling
            centre = intent.point + intent.normal * family.depth_m / 2
            placed.append(PlacedDevice(intent, family, centre, family.depth_m, None, family.depth_m / 2,
                                       bool(faces)))
            continue
        face_distance = float(building.axis_distance(intent.face, intent.point))
        distance = _axis_distance(rng, face_distance)
        centre = intent.point + intent.normal * (distance - face_distance)
        placed.append(PlacedDevice(intent, family, centre, family.depth_m, distance, distance - face_distance,
                                   bool(faces)))
    return placed


def _axis_distance(rng: np.random.Generator, face_distance: float) -> float:
    """A distance from the wall's axis: log-normal, capped, never within `OFF_FACE_MIN_M` of the face."""
    while True:
        distance = min(AXIS_MAX_M, float(rng.lognormal(np.log(AXIS_MEDIAN_M), AXIS_SIGMA)))
        if abs(distance - face_distance) >= OFF_FACE_MIN_M:
            return distance


def _jittered(intent: Intent, rng: np.random.Generator) -> Intent:
    du, dv = rng.uniform(-FOUND_NOISE_M, FOUND_NOISE_M, 2)
    return replace(intent, point=intent.point + du * intent.u + np.array([0.0, 0.0, dv]))


def _displaced(intent: Intent, building: DesignBuilding, built: np.ndarray, kinds: np.ndarray,
               rng: np.random.Generator) -> Intent | None:
    """The intent moved 0.3–0.8 m along its face, clear of openings and of other built objects, or None."""
    assert intent.face is not None
    face = building.faces[intent.face]
    others = built[(kinds == intent.kind) & np.any(built != intent.point, axis=1)]
    for _ in range(8):
        shift = float(rng.uniform(*SHIFT_M)) * (1.0 if rng.random() < 0.5 else -1.0)
        point = intent.point + shift * intent.u
        near_any = np.linalg.norm(built - point, axis=1).min() < CLEARANCE_M / 2
        near_same = len(others) and np.linalg.norm(others - point, axis=1).min() < _SAME_TYPE_CLEAR_M
        if _on_free_wall(face, point, intent.size) and not near_any and not near_same:
            return replace(intent, point=point, status="displaced", shift_m=abs(shift))
    return None


def _somewhere(kind: str, size: tuple[float, float], height: float, building: DesignBuilding, taken: np.ndarray,
               rng: np.random.Generator, status: Status, *, room: str | None = None, same: np.ndarray | None = None,
               tries: int = 200) -> Intent | None:
    """A device at `height` over its floor on a free stretch of some face (of `room`), `CLEARANCE_M` from
    every point of `taken` and `MISSING_CLEAR_M` from every point of `same`, or None."""
    faces = [f for f in building.faces.values() if room is None or f.room == room]
    for _ in range(tries):
        face = faces[int(rng.integers(len(faces)))]
        frame = WallFrame.from_wall(face)
        along = float(rng.uniform(0.0, face.width))
        point = frame.to_world(along, height)
        if not _on_free_wall(face, point, size):
            continue
        if len(taken) and np.linalg.norm(taken - point, axis=1).min() < CLEARANCE_M:
            continue
        if same is not None and len(same) and np.linalg.norm(same - point, axis=1).min() < MISSING_CLEAR_M:
            continue
        return Intent(kind, face.storey, face.id, point, frame.normal, frame.u, size, status)
    return None


def _on_free_wall(face: TruthFace, point: np.ndarray, size: tuple[float, float]) -> bool:
    """The body of `size` centred at `point` lies on the face, clear of its doors and windows."""
    along, up, _ = WallFrame.from_wall(face).to_wall(point)
    half_w, half_h = size[0] / 2 + _EDGE_M, size[1] / 2 + _EDGE_M
    if not (half_w <= along <= face.width - half_w and half_h <= up <= face.height - half_h):
        return False
    return not any(o.u0 - half_w < along < o.u1 + half_w and o.v0 - half_h < up < o.v1 + half_h
                   for o in face.openings)
