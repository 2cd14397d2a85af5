"""Where the examples' free-standing objects stand: near a wall face, clear of its doors and of what hangs on
it (so no component of the truth hides behind one), of furniture and of the scanner stations; some turned from
the wall by 8–30°."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from examples.building.standing import Standing, StandingModel, footprint, placed

if TYPE_CHECKING:  # the layout module stands its objects with this one
    from examples.building.layout import LayoutWall, Opening, Placed

Clear = Callable[[np.ndarray], bool]
"""(4, 2) plan corners of a candidate → whether nothing else (furniture, open leaves, objects) is in the way."""


def stand_near_walls(rng: np.random.Generator, models: Sequence[StandingModel], faces: Sequence[LayoutWall], *,
                     floor_z: float, items: Sequence[Placed], openings: dict[str, list[Opening]],
                     stations: np.ndarray, clear: Clear, tries: int = 200, storey: str | None = None,
                     room: str | None = None) -> list[Standing]:
    """Stand each model near one of `faces` (at random, deterministic for `rng`); a model with no free place
    after `tries` is left out."""
    done: list[Standing] = []
    for model in models:
        for _ in range(tries):
            thing = _candidate(rng, model, faces[int(rng.integers(len(faces)))], floor_z, storey, room)
            corners = footprint(thing)
            if (_free_of_wall(thing, corners, faces, items, openings) and clear(corners)
                    and not any(_close(corners, footprint(other), 0.3) for other in done)
                    and _far_from(stations, thing, 0.9)):
                done.append(thing)
                break
    return done


def _candidate(rng: np.random.Generator, model: StandingModel, face: LayoutWall, floor_z: float,
               storey: str | None, room: str | None) -> Standing:
    width, _, depth = model.size
    turn = 0.0 if rng.random() < 0.4 else float(rng.uniform(8.0, 30.0)) * float(rng.choice([-1.0, 1.0]))
    theta = math.radians(turn)
    reach = (width * abs(math.sin(theta)) + depth * abs(math.cos(theta))) / 2  # footprint's half extent off the wall
    u = float(rng.uniform(0.5, max(0.55, face.width - 0.5)))
    centre = face.to_world(np.array(u), np.array(0.0), float(rng.uniform(0.04, 0.15)) + reach)
    facing = math.degrees(math.atan2(-face.u[1], -face.u[0]))  # the object's x = −u puts its front to the room
    return placed(model, float(centre[0]), float(centre[1]), floor_z, _wrapped(facing + turn), storey=storey,
                  room=room)


def _free_of_wall(thing: Standing, corners: np.ndarray, faces: Sequence[LayoutWall], items: Sequence[Placed],
                  openings: dict[str, list[Opening]]) -> bool:
    """Inside the room, not in front of a door, and clear of everything hung on any face near it."""
    by_id = {face.id: face for face in faces}
    for face in faces:
        s, _, depth = face.to_wall(np.column_stack([corners, np.zeros(4)]))
        if depth.min() < 0.03 and s.max() > -0.05 and s.min() < face.width + 0.05:
            return False  # through or against a wall
        if depth.min() < 0.8 and any(o.kind == "door" and s.max() > o.u0 - 0.5 and s.min() < o.u1 + 0.5
                                     for o in openings.get(face.id, [])):
            return False
    centre = np.asarray(thing.center[:2])
    for item in items:
        host = by_id.get(item.wall)
        if host is None:
            continue
        spot = host.to_world(np.array(item.u), np.array(item.v))[:2]
        if np.linalg.norm(spot - centre) < item.model.size_mm[0] / 2000 + max(thing.size[:2]) / 2 + 0.35:
            return False
    return True


def _close(a: np.ndarray, b: np.ndarray, margin: float) -> bool:
    low_a, high_a, low_b, high_b = a.min(axis=0), a.max(axis=0), b.min(axis=0), b.max(axis=0)
    return bool(np.all(high_a + margin > low_b) and np.all(high_b + margin > low_a))


def _far_from(stations: np.ndarray, thing: Standing, distance: float) -> bool:
    near = [s for s in stations if abs(s[2] - thing.center[2]) < 2.0]
    return all(np.hypot(s[0] - thing.center[0], s[1] - thing.center[1]) > distance for s in near)


def _wrapped(degrees: float) -> float:
    return (degrees + 180.0) % 360.0 - 180.0
