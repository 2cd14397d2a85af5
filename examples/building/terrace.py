"""A terrace: several of the example's two-storey houses side by side along x, one project, for measuring how
the pipeline scales with a project's size (issue 11: ≥ 200 M points at 0.3°, ~19 M points a house).

Each house is its own building (its own seed-derived plan, a gap between the outer walls): its stations see only
its own surfaces, so each house's scene is ray-cast on its own, and its scans are written station by station —
memory while generating does not grow with the number of houses (nor does reading the scans into the project).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from examples.building.components import Catalogue
from examples.building.house import House, make_house
from examples.building.house_truth import WALLS_TRUTH_FILE, building_truth, house_truth_objects
from examples.building.write import BUILDING_STEP_DEG, generate_atomically, make_project, scan_house
from pipeline import atomic
from pipeline.models import BuildingTruth
from pipeline.progress import Progress
from pipeline.project import Project

GAP_M = 3.0
"""Between the outer faces of neighbouring houses."""
HOUSE_SEED_STRIDE = 1009
"""House k of a terrace of `seed` has the seed `seed + k * HOUSE_SEED_STRIDE` (house 0 is the building of `seed`)."""


def generate_terrace(
    folder: Path,
    *,
    houses: int,
    seed: int = 0,
    angular_step_deg: float = BUILDING_STEP_DEG,
    preview_budget: int = 0,
    progress: Progress | None = None,
) -> Project:
    """Generate a terrace of `houses` houses into `folder` and make it a project. Deterministic for a seed.

    The folder holds what `generate_building` writes (without `plan.png`), for all houses: `scans/H{k}-station_K.ply`
    and one `scans/poses.json`; `truth.json` and `walls_truth.json` with every id starting with its house's
    "H{k}-" (faces like "H2-S1-R3-F2", objects like "H2-t001"). Written complete or not at all.

    Args:
        folder: Where the project goes: a new or empty folder.
        houses: How many houses, ≥ 1 (at 0.3°, ~19 M points and ~33 stations each).
        seed: Chooses every house (see `HOUSE_SEED_STRIDE`).
        angular_step_deg: The scanner's angular resolution, degrees.
        preview_budget: Points of the review app's preview to compute and cache now (0: none; computing it reads
            every scan into memory).
        progress: Told of each house's scanning ("scanning H2") and of the reading.

    Returns:
        The project in `folder`.
    """
    if houses < 1:
        raise ValueError(f"a terrace needs at least one house, not {houses}")

    def write(work: Path) -> Project:
        return _write_terrace(work, houses, seed, angular_step_deg, progress)

    return generate_atomically(Path(folder), write, preview_budget)


@dataclass(frozen=True)
class TerraceHouse:
    house: House
    """Its ids start with `prefix`; plan coordinates (the house's inner west face at x = 0)."""
    seed: int
    prefix: str
    """"H1-", "H2-", …, west to east."""
    shift: np.ndarray
    """(3,) plan → world, metres: along x only."""


def terrace_houses(houses: int, seed: int) -> list[TerraceHouse]:
    """The terrace's houses, west to east, each `GAP_M` from the one before."""
    placed = []
    x = 0.0
    catalogue = Catalogue(seed)  # one product line for the whole terrace, as its library
    for k in range(houses):
        house_seed = seed + k * HOUSE_SEED_STRIDE
        prefix = f"H{k + 1}-"
        house = make_house(house_seed, id_prefix=prefix, catalogue=catalogue)
        if k > 0:
            x += house.plan.outer_thickness  # its outer wall is west of its plan's x = 0
        placed.append(TerraceHouse(house, house_seed, prefix, np.array([x, 0.0, 0.0])))
        x += house.plan.length + house.plan.outer_thickness + GAP_M
    return placed


def _write_terrace(folder: Path, houses: int, seed: int, angular_step_deg: float,
                   progress: Progress | None) -> Project:
    poses: dict[str, dict] = {}
    objects: list[dict] = []
    truths: list[BuildingTruth] = []
    for placed in terrace_houses(houses, seed):
        house, prefix, shift = placed.house, placed.prefix, placed.shift
        poses |= scan_house(folder / "scans", house, placed.seed, angular_step_deg, shift, name_prefix=prefix,
                            stage=f"scanning {prefix.rstrip('-')}", progress=progress)
        objects += [{**o, "id": prefix + o["id"]} for o in house_truth_objects(house, shift)["objects"]]
        truths.append(building_truth(house, shift))
    merged = BuildingTruth(storeys=[s for t in truths for s in t.storeys], rooms=[r for t in truths for r in t.rooms],
                           faces=[f for t in truths for f in t.faces], walls=[w for t in truths for w in t.walls],
                           stairs=[s for t in truths for s in t.stairs])
    atomic.write_text(folder / "truth.json", json.dumps({"objects": objects}, indent=1))
    atomic.write_text(folder / WALLS_TRUTH_FILE, merged.model_dump_json(indent=1))
    return make_project(folder, poses, Catalogue(seed).library, progress)
