"""A reviewer's correction of a finish map: a region said to be another finish. Pure: a new map comes back,
the old one is untouched, and region ids never change. The journal stores a correction as the point clicked
and the finish (`Correction`), which `apply_corrections` replays on a map computed again later, or on the
regions a detections file carries (`WallFinishes`), so what is exported is what the reviewer saw."""

from __future__ import annotations

import dataclasses
from typing import NamedTuple, TypeVar

from pipeline.finishes.classes import FINISHES, Finish
from pipeline.finishes.record import FinishMap, WallFinishes

Finishes = TypeVar("Finishes", FinishMap, WallFinishes)


class Correction(NamedTuple):
    """A point of a wall (wall metres) whose region a reviewer set to `finish`."""

    u_m: float
    v_m: float
    finish: Finish


def correct_region(finishes: Finishes, region_id: int, finish: Finish) -> Finishes:
    """`finishes` with region `region_id` set to `finish` by a reviewer (confidence 1, `reviewed`).

    Raises:
        ValueError: no such region on the wall, or `finish` is not one of `FINISHES`.
    """
    if finish not in FINISHES:
        raise ValueError(f"unknown finish {finish!r}; use one of {', '.join(FINISHES)}")
    if all(region.id != region_id for region in finishes.regions):
        raise ValueError(f"wall {finishes.wall} has no finish region {region_id}")
    update = {"finish": finish, "confidence": 1.0, "reviewed": True}
    regions = [region.model_copy(update=update) if region.id == region_id else region
               for region in finishes.regions]
    if isinstance(finishes, WallFinishes):
        return finishes.model_copy(update={"regions": regions})
    return dataclasses.replace(finishes, regions=tuple(regions))


def correct_at(finishes: Finishes, u_m: float, v_m: float, finish: Finish) -> Finishes:
    """The region under a point of the wall (wall metres, where the reviewer clicked) set to `finish`.

    Raises:
        ValueError: no finish region there (an opening, unseen wall), or an unknown `finish`.
    """
    region_id = finishes.region_at(u_m, v_m)
    if region_id == 0:
        raise ValueError(f"wall {finishes.wall} has no finish region at u={u_m:.2f} m, v={v_m:.2f} m")
    return correct_region(finishes, region_id, finish)


def apply_corrections(finishes: Finishes, corrections: list[Correction]) -> Finishes:
    """A journal's corrections of a wall, in the order made, applied to its (maybe newly computed) map or
    regions. Stored as points rather than region ids, they survive the map being computed again; a point that
    no longer falls on a region is skipped."""
    for u_m, v_m, finish in corrections:
        if finishes.region_at(u_m, v_m) != 0:
            finishes = correct_at(finishes, u_m, v_m, finish)
    return finishes
