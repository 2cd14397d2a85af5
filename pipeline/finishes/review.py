"""A reviewer's correction of a finish map: a region said to be another finish. Pure: a new map comes back,
the old one is untouched, and region ids never change. The journal stores a correction as the point clicked
and the finish (`Correction`), which `apply_corrections` replays on a map computed again later, or on the
regions a detections file carries (`WallFinishes`), so what is exported is what the reviewer saw. A storey's
floor is corrected the same way (`FloorFinishes`, a floor's `FinishMap`); its journal entries name the storey and
a world point (`FloorCorrection`), turned into the floor's own metres by `on_floor`."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from typing import NamedTuple, TypeVar

from pipeline.finishes.classes import FINISHES, FLOOR_FINISHES, Finish, FloorFinish
from pipeline.finishes.record import FinishMap, FloorFinishes, WallFinishes

Finishes = TypeVar("Finishes", FinishMap, WallFinishes, FloorFinishes)


class Correction(NamedTuple):
    """A point of a wall (wall metres) or of a floor (metres from its origin along x and y) whose region a
    reviewer set to `finish`."""

    u_m: float
    v_m: float
    finish: Finish | FloorFinish


class FloorCorrection(NamedTuple):
    """A point of a storey's floor (world metres) whose region a reviewer set to `finish`. A world point, not
    one from the floor image's corner: a later run may find the storey's extent, hence its corner, anew."""

    storey: str
    x_m: float
    y_m: float
    finish: FloorFinish


def on_floor(floor: FloorFinishes, corrections: Iterable[FloorCorrection]) -> list[Correction]:
    """The corrections of `floor`'s storey, in the order given, in the floor's metres (from its origin)."""
    x0, y0, _ = floor.origin
    return [Correction(c.x_m - x0, c.y_m - y0, c.finish) for c in corrections if c.storey == floor.storey]


def correct_region(finishes: Finishes, region_id: int, finish: Finish | FloorFinish) -> Finishes:
    """`finishes` with region `region_id` set to `finish` by a reviewer (confidence 1, `reviewed`).

    Raises:
        ValueError: no such region, or `finish` is not one of the surface's finishes (`FINISHES` on a wall,
            `FLOOR_FINISHES` on a floor).
    """
    palette = _palette(finishes)
    if finish not in palette:
        raise ValueError(f"unknown finish {finish!r}; use one of {', '.join(palette)}")
    if all(region.id != region_id for region in finishes.regions):
        raise ValueError(f"{_surface(finishes)} has no finish region {region_id}")
    update = {"finish": finish, "confidence": 1.0, "reviewed": True}
    regions = [region.model_copy(update=update) if region.id == region_id else region
               for region in finishes.regions]
    if isinstance(finishes, FinishMap):
        return dataclasses.replace(finishes, regions=tuple(regions))
    return finishes.model_copy(update={"regions": regions})


def correct_at(finishes: Finishes, u_m: float, v_m: float, finish: Finish | FloorFinish) -> Finishes:
    """The region under a point of the wall (wall metres, where the reviewer clicked) set to `finish`.

    Raises:
        ValueError: no finish region there (an opening, unseen wall), or an unknown `finish`.
    """
    region_id = finishes.region_at(u_m, v_m)
    if region_id == 0:
        raise ValueError(f"{_surface(finishes)} has no finish region at u={u_m:.2f} m, v={v_m:.2f} m")
    return correct_region(finishes, region_id, finish)


def apply_corrections(finishes: Finishes, corrections: list[Correction]) -> Finishes:
    """A journal's corrections of a wall, in the order made, applied to its (maybe newly computed) map or
    regions. Stored as points rather than region ids, they survive the map being computed again; a point that
    no longer falls on a region is skipped."""
    for u_m, v_m, finish in corrections:
        if finishes.region_at(u_m, v_m) != 0:
            finishes = correct_at(finishes, u_m, v_m, finish)
    return finishes


def _palette(finishes: Finishes) -> tuple[str, ...]:
    if isinstance(finishes, FinishMap):
        return finishes.palette
    return FLOOR_FINISHES if isinstance(finishes, FloorFinishes) else FINISHES


def _surface(finishes: Finishes) -> str:
    return f"the floor of {finishes.storey}" if isinstance(finishes, FloorFinishes) else f"wall {finishes.wall}"
