"""Free-standing objects (issue 15, part 3): the corridor of several seeds (a cabinet, a bin, an extinguisher
on its stand, a radiator on feet, some turned from the wall) and optionally the building (`--building`: its
cabinets, shelves and desks as well), walls as `asis detect PROJECT` finds them, objects found in the tile
store and scored against the truth's boxes.

Targets: recall ≥ 0.9 of free-standing objects larger than 20 cm; boxes within 3 cm / 5°. Baseline: before
this stage no free-standing object was found (recall 0).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from examples.building.write import generate_building, generate_example
from pipeline.evaluate import TruthFile
from pipeline.evaluate_freestanding import evaluate_free_standing
from pipeline.freestanding import on_wall_set
from pipeline.library import load_library
from pipeline.models import DetectionsFile
from pipeline.project import Project, is_project, open_project
from pipeline.survey import project_walls
from pipeline.tiles import project_store

SEEDS = (0, 1, 2, 3, 4)
RECALL_TARGET = 0.9


def run(out: Path, *, seeds: tuple[int, ...] = SEEDS, building: bool = False) -> list[dict]:
    """Each seed's corridor (or building) under `out`, generated on first use; rows printed and returned."""
    kind = "building" if building else "corridor"
    print(f"\n== free-standing objects: the {kind} of seeds {', '.join(map(str, seeds))} ==")
    print(f"{'seed':>4} {'truth':>5} {'found':>5} {'recall':>6} {'FP':>3} {'centre cm':>9} {'size cm':>7} "
          f"{'yaw °':>6} {'in 3cm/5°':>9} {'seconds':>7}  missed / false")
    rows = []
    for seed in seeds:
        folder = out / f"{kind}-free-{seed}"
        rows.append(one_seed(_project(folder, seed, building), seed))
    found, total = sum(r["found"] for r in rows), sum(r["truth"] for r in rows)
    recall = found / total if total else 1.0
    print(f" all {total:>5} {found:>5} {recall:>6.3f} {sum(r['false_positives'] for r in rows):>3}  "
          f"(target: recall ≥ {RECALL_TARGET}: {'met' if recall >= RECALL_TARGET else 'missed'}; boxes within "
          "3 cm / 5°)")
    return rows


def one_seed(project: Project, seed: int) -> dict:
    wall_set, _ = project_walls(project)
    library = load_library(project.library_folder)
    started = time.perf_counter()
    standing = on_wall_set(wall_set, project_store(project).read_box, library, offset=project.offset)
    seconds = time.perf_counter() - started
    truth = TruthFile.model_validate_json((project.folder / "truth.json").read_text())
    summary = evaluate_free_standing(DetectionsFile(walls=[], detections=standing.detections), truth).summary()

    def cm(value: float | None) -> str:
        return "–" if value is None else f"{value * 100:.1f}"

    notes = [f"missed {m['type']}" for m in summary["missed"]] + [f"false {f['type']}" for f in summary["false"]]
    yaw = "–" if summary["median_yaw_error_deg"] is None else f"{summary['median_yaw_error_deg']:.1f}"
    within = "–" if summary["within_tolerance"] is None else f"{summary['within_tolerance']:.2f}"
    print(f"{seed:>4} {summary['truth']:>5} {summary['found']:>5} {summary['recall']:>6.3f} "
          f"{summary['false_positives']:>3} {cm(summary['median_centre_error_m']):>9} "
          f"{cm(summary['median_size_error_m']):>7} {yaw:>6} {within:>9} {seconds:>7.1f}  {', '.join(notes)}")
    sys.stdout.flush()
    return summary | {"seed": seed, "seconds": seconds}


def _project(folder: Path, seed: int, building: bool) -> Project:
    if is_project(folder):
        return open_project(folder)
    if building:
        return generate_building(folder, seed=seed)
    return generate_example(folder, seed=seed)


if __name__ == "__main__":
    run(Path(sys.argv[sys.argv.index("--out") + 1]) if "--out" in sys.argv else Path("bench-out"),
        building="--building" in sys.argv)
