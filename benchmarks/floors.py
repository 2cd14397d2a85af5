"""Floor finishes (issue 15, part 1, "and floors likewise"): the generated building of several evaluation seeds,
each storey's floor imaged from above and classified piece by piece as `asis detect` does
(`pipeline.finishes.floors.detect_floors`, serially), scored per floor-image pixel
against the truth rooms' floor regions; and what floors add to the building's detection time.

Targets, as for walls: per-pixel accuracy ≥ 0.9 on each seed and every floor finish's recall ≥ 0.8. Baseline: the
most common floor finish everywhere (printed as `one class`). The floors' forest is trained on seeds 201–204
(`python -m pipeline.finishes.train --floors`), never on these. Seeds 0–4 are the ones the floors were built
against, seed 6, whose pale parquet was read as floor tiles while 0–4 all met the targets (the one-way pattern
descriptor and the tone augmentation came from it), and seed 8, whose large tiles and wide planks were looked at to
add the 62 cm one-way descriptor; the others (`HELD_OUT`, marked `*`: 5, 7, 9, and 10–11 drawn after that) were
never looked at while building them, and are what shows whether the forest generalises.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from benchmarks.finishes import judge, recall_text, scored_rows
from examples.building.write import generate_building
from pipeline.box_read import StoreBoxes
from pipeline.evaluate_finishes import evaluate_floors
from pipeline.finishes.classes import FLOOR_FINISHES
from pipeline.finishes.floors import detect_floors
from pipeline.finishes.model import FinishClassifier, load_floor_classifier
from pipeline.library import load_library
from pipeline.models import BuildingTruth, DetectParams, FinishParams
from pipeline.project import is_project, open_project
from pipeline.run import detect_wall
from pipeline.survey import project_walls
from pipeline.tiles import project_store
from pipeline.wallcache import cache_folder, wall_gains

HELD_OUT = (5, 7, 9, 10, 11)
SEEDS = (0, 1, 2, 3, 4, 8, *HELD_OUT)
TRAINING_SEEDS = (201, 202, 203, 204)


def run(out: Path, *, seeds: tuple[int, ...] = SEEDS, classifier: FinishClassifier | None = None,
        timing: bool = True) -> list[dict]:
    """Each seed's building under `out` (generated on first use), its floors scored; rows printed and returned."""
    rows = [one_seed(out / f"building-{seed}", seed, classifier=classifier, timing=timing) for seed in seeds]
    report(rows, out)
    return rows


def report(rows: list[dict], out: Path) -> None:
    """The table of `one_seed` rows, the targets met or not, the confusion matrix over all seeds."""
    print("\n== floors: per-pixel floor finish accuracy of the generated building's storeys ==")
    rows = scored_rows(rows, "floor finish")
    if not rows:
        return
    header = " ".join(f"{name[:9]:>9}" for name in FLOOR_FINISHES)
    print(f"{'seed':>4} {'floors':>6} {'accuracy':>8} {'one class':>9} recall: {header} {'floor s':>7} {'+time':>6}")
    for row in rows:
        summary = row["summary"]
        recalls = " ".join(f"{recall_text(summary['per_finish'][name]['recall']):>9}" for name in FLOOR_FINISHES)
        added = f"{row['time_added']:>6.0%}" if row["time_added"] is not None else f"{'-':>6}"
        seed = f"{row['seed']}{'*' if row['seed'] in HELD_OUT else ''}"
        print(f"{seed:>4} {summary['walls']:>6} {summary['accuracy']:>8.3f} {row['one_class']:>9.3f}         "
              f"{recalls} {row['floor_s']:>7.1f} {added}")
    summary = judge(rows, FLOOR_FINISHES, "floor finish")
    held_out = [row for row in rows if row["seed"] in HELD_OUT]
    if held_out:
        worst = min(held_out, key=lambda row: row["summary"]["accuracy"])
        print(f"held-out seeds {[row['seed'] for row in held_out]}: worst accuracy {worst['summary']['accuracy']:.3f} "
              f"(seed {worst['seed']})")
    timed = [r for r in rows if r["time_added"] is not None]
    if timed:
        print(f"floors take {sum(r['floor_s'] for r in timed):.1f} s over {len(timed)} buildings (the pieces "
              f"imaged and described {sum(r['image_s'] for r in timed):.1f} s, classified and fused "
              f"{sum(r['classify_s'] for r in timed):.1f} s), "
              f"{sum(r['floor_s'] for r in timed) / sum(r['detect_s'] for r in timed):.0%} of the walls' detection "
              f"seconds (at most {max(r['time_added'] for r in timed):.0%} on a seed); fitting the forest once per "
              f"process {timed[0]['fit_s']:.1f} s")
    out.mkdir(parents=True, exist_ok=True)
    (out / "floors.json").write_text(json.dumps({"seeds": rows, "all": summary}, indent=1))


def one_seed(folder: Path, seed: int, *, classifier: FinishClassifier | None = None, timing: bool = True) -> dict:
    """One seed's building: its storeys' floor maps scored per pixel, and floor time against detection time."""
    project = open_project(folder) if is_project(folder) else generate_building(folder, seed=seed)
    wall_set, _ = project_walls(project)
    params = FinishParams()
    started = time.perf_counter()
    classifier = classifier or load_floor_classifier(params.trees)
    fit_s = time.perf_counter() - started
    store = project_store(project)
    gains = wall_gains(cache_folder(project), wall_set, store)
    run = detect_floors(StoreBoxes(store.folder), wall_set, world_offset=project.offset, ortho=project.record.ortho,
                        params=params, gains=gains, classifier=classifier)
    image_s, classify_s = run.imaging_s, run.seconds - run.imaging_s
    truth = BuildingTruth.model_validate_json((folder / "walls_truth.json").read_text())
    # a storey without a map saw no floor pixel: it would count none
    records, warnings = run.records, run.warnings
    seen = {record.storey: valid for record, valid in zip(records, run.seen, strict=True)}
    summary = evaluate_floors(records, truth, pixel_size_m=project.record.ortho.pixel_size_m, seen=seen).summary()
    largest = max((v["pixels"] for v in summary["per_finish"].values()), default=0)
    detect_s = None
    if timing:
        library = load_library(project.library_folder)
        started = time.perf_counter()
        for wall in wall_set.images:
            detect_wall(wall, library=library, params=DetectParams())
        detect_s = time.perf_counter() - started
    floor_s = image_s + classify_s
    return {"seed": seed, "summary": summary, "one_class": largest / max(summary["pixels"], 1), "fit_s": fit_s,
            "image_s": image_s, "classify_s": classify_s, "floor_s": floor_s, "detect_s": detect_s,
            "time_added": None if detect_s is None else floor_s / max(detect_s, 1e-9), "warnings": warnings}


if __name__ == "__main__":
    run(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("bench-out"),
        timing="--no-timing" not in sys.argv)
