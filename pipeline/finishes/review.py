"""A reviewer's correction of a finish map: a region said to be another finish. Pure: a new map comes back,
the old one is untouched, and region ids never change. A journal should store a correction as the point
clicked and the finish (`correct_at`), which `apply_corrections` replays on a map computed again later."""

from __future__ import annotations

import dataclasses

from pipeline.finishes.classes import FINISHES, Finish
from pipeline.finishes.record import FinishMap


def correct_region(finish_map: FinishMap, region_id: int, finish: Finish) -> FinishMap:
    """`finish_map` with region `region_id` set to `finish` by a reviewer (confidence 1, `reviewed`).

    Raises:
        ValueError: no such region on the wall, or `finish` is not one of `FINISHES`.
    """
    if finish not in FINISHES:
        raise ValueError(f"unknown finish {finish!r}; use one of {', '.join(FINISHES)}")
    if all(region.id != region_id for region in finish_map.regions):
        raise ValueError(f"wall {finish_map.wall} has no finish region {region_id}")
    regions = tuple(region.model_copy(update={"finish": finish, "confidence": 1.0, "reviewed": True})
                    if region.id == region_id else region for region in finish_map.regions)
    return dataclasses.replace(finish_map, regions=regions)


def correct_at(finish_map: FinishMap, u_m: float, v_m: float, finish: Finish) -> FinishMap:
    """The region under a point of the wall (wall metres, where the reviewer clicked) set to `finish`.

    Raises:
        ValueError: no finish region there (an opening, unseen wall), or an unknown `finish`.
    """
    region_id = finish_map.region_at(u_m, v_m)
    if region_id == 0:
        raise ValueError(f"wall {finish_map.wall} has no finish region at u={u_m:.2f} m, v={v_m:.2f} m")
    return correct_region(finish_map, region_id, finish)


def apply_corrections(finish_map: FinishMap, corrections: list[tuple[float, float, Finish]]) -> FinishMap:
    """A journal's corrections of a wall, (u_m, v_m, finish) in the order made, applied to its (maybe newly
    computed) map. Stored as points rather than region ids, they survive the map being computed again; a
    point that no longer falls on a region is skipped."""
    for u_m, v_m, finish in corrections:
        if finish_map.region_at(u_m, v_m) != 0:
            finish_map = correct_at(finish_map, u_m, v_m, finish)
    return finish_map
