"""Wall finishes (issue 15, part 1): the generated building of several evaluation seeds, its walls as
`asis detect PROJECT` finds and images them, each wall's finish map scored per orthoimage pixel against the
building's truth; and what finishes add to a wall's detection time.

Targets: per-pixel accuracy ≥ 0.9 and every finish's recall ≥ 0.8 on each seed; finishes add ≤ 30 % to a
wall's detection time. Baseline: no finish map at all (accuracy 0; a constant "painted plaster" answer scores
the plaster share of the pixels, printed as `plaster only`). The classifier's training cells come from seeds
201–203 (`python -m pipeline.finishes.train`), never from these.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from examples.building.write import generate_building
from pipeline.evaluate_finishes import FinishEvaluation, evaluate_finish_images, predicted_image
from pipeline.finishes.classes import FINISHES
from pipeline.finishes.classify import classify_finishes
from pipeline.finishes.model import FinishClassifier, load_classifier
from pipeline.library import load_library
from pipeline.models import BuildingTruth, DetectParams, FinishParams
from pipeline.project import is_project, open_project
from pipeline.run import detect_wall
from pipeline.survey import project_walls

SEEDS = (0, 1, 2, 3, 4)
TRAINING_SEEDS = (201, 202, 203)
ACCURACY_TARGET = 0.9
RECALL_TARGET = 0.8
TIME_TARGET = 0.3


def run(out: Path, *, seeds: tuple[int, ...] = SEEDS, classifier: FinishClassifier | None = None,
        timing: bool = True) -> list[dict]:
    """Each seed's building under `out` (generated on first use), scored; rows printed and returned."""
    rows = [one_seed(out / f"building-{seed}", seed, classifier=classifier, timing=timing) for seed in seeds]
    report(rows, out)
    return rows


def report(rows: list[dict], out: Path) -> None:
    """The table of `one_seed` rows, the targets met or not, the confusion matrix over all seeds."""
    print("\n== finishes: per-pixel finish accuracy of the generated building's walls ==")
    header = " ".join(f"{name[:9]:>9}" for name in FINISHES)
    print(f"{'seed':>4} {'walls':>5} {'accuracy':>8} {'plaster only':>12} recall: {header} {'+time':>6}")
    rows = scored_rows(rows, "finish")
    if not rows:
        return
    for row in rows:
        summary = row["summary"]
        recalls = " ".join(f"{recall_text(summary['per_finish'][name]['recall']):>9}" for name in FINISHES)
        added = f"{row['time_added']:>6.0%}" if row["time_added"] is not None else f"{'-':>6}"
        print(f"{row['seed']:>4} {summary['walls']:>5} {summary['accuracy']:>8.3f} {row['plaster_only']:>12.3f} "
              f"        {recalls} {added}")
    summary = judge(rows, FINISHES, "finish")
    timed = [r for r in rows if r["time_added"] is not None]
    if timed:
        worst_time = max(r["time_added"] for r in timed)
        print(f"finishes add {worst_time:.0%} at most to a wall's detection time (median over a seed's walls; "
              f"over all walls {sum(r['finish_s'] for r in timed) / sum(r['detect_s'] for r in timed):.0%} of the "
              f"detection seconds; target ≤ {TIME_TARGET:.0%}: {'met' if worst_time <= TIME_TARGET else 'NOT met'}); "
              f"fitting the forest once per process {timed[0]['fit_s']:.1f} s")
    out.mkdir(parents=True, exist_ok=True)
    (out / "finishes.json").write_text(json.dumps({"seeds": rows, "all": summary}, indent=1))


def scored_rows(rows: list[dict], kind: str) -> list[dict]:
    """The rows whose truth lists a `kind` (a building generated before they existed has none: said, left out)."""
    stale = [row["seed"] for row in rows if not row["summary"]["pixels"]]
    if stale:
        print(f"seeds {stale}: the truth lists no {kind} (a building generated before they had them; delete its "
              "folder to generate it again)")
    return [row for row in rows if row["summary"]["pixels"]]


def judge(rows: list[dict], palette: tuple[str, ...], kind: str) -> dict:
    """The targets judged on the seeds' rows and the confusion matrix over all of them, printed; that summary."""
    total = FinishEvaluation(palette=palette)
    for row in rows:
        total.confusion += np.asarray(row["summary"]["confusion"], np.int64)
        total.walls += row["summary"]["walls"]
    summary = total.summary()
    worst = min(r["summary"]["accuracy"] for r in rows)
    recall_floor = min(v["recall"] for r in rows for v in r["summary"]["per_finish"].values()
                       if v["recall"] is not None)
    print(f"all seeds: accuracy {summary['accuracy']:.3f} (worst seed {worst:.3f}; target ≥ {ACCURACY_TARGET}: "
          f"{'met' if worst >= ACCURACY_TARGET else 'NOT met'}); lowest recall of a {kind} on a seed "
          f"{recall_floor:.3f} (target ≥ {RECALL_TARGET}: {'met' if recall_floor >= RECALL_TARGET else 'NOT met'})")
    print("confusion over all seeds (pixels; rows truth, columns given, the last column no finish given):")
    width = max(len(name) for name in palette)
    print(f"{'':>{width}} " + " ".join(f"{c[:9]:>9}" for c in summary["classes"]))
    for name, counts in zip(palette, summary["confusion"]):
        print(f"{name:>{width}} " + " ".join(f"{c:>9}" for c in counts))
    return summary


def one_seed(folder: Path, seed: int, *, classifier: FinishClassifier | None = None, timing: bool = True
             ) -> dict:
    """One seed's building: its walls' finish maps scored per pixel, and finish time against detection time."""
    project = open_project(folder) if is_project(folder) else generate_building(folder, seed=seed)
    wall_set, _ = project_walls(project)
    pixel = project.record.ortho.pixel_size_m
    params = FinishParams()
    started = time.perf_counter()
    classifier = classifier or load_classifier(params.trees)
    fit_s = time.perf_counter() - started
    maps, seconds = {}, []
    for image in wall_set.images:
        started = time.perf_counter()
        maps[image.record.id] = classify_finishes(image, pixel_size_m=pixel, params=params, classifier=classifier)
        seconds.append(time.perf_counter() - started)
    truth = BuildingTruth.model_validate_json((folder / "walls_truth.json").read_text()).faces
    found = [image.record.contract() for image in wall_set.images]
    seen = {image.record.id: image.valid & image.visible for image in wall_set.images}
    predicted = {wall_id: predicted_image(m, seen[wall_id].shape, params.cell_px) for wall_id, m in maps.items()}
    summary = evaluate_finish_images(predicted, found, seen, truth, pixel_size_m=pixel).summary()
    plaster = summary["per_finish"]["plaster"]["pixels"] / max(summary["pixels"], 1)
    ratios, detect_s = [], []
    if timing:
        library = load_library(project.library_folder)
        detect_params = DetectParams()
        for image, finish_s in zip(wall_set.images, seconds):
            started = time.perf_counter()
            detect_wall(image, library=library, params=detect_params)
            detect_s.append(time.perf_counter() - started)
            ratios.append(finish_s / max(detect_s[-1], 1e-9))
    return {"seed": seed, "summary": summary, "plaster_only": plaster, "fit_s": fit_s,
            "finish_s": float(sum(seconds)), "detect_s": float(sum(detect_s)),
            "finish_s_per_wall": float(np.median(seconds)) if seconds else 0.0,
            "time_added": float(np.median(ratios)) if ratios else None}


def recall_text(value: float | None) -> str:
    return "-" if value is None else f"{value:.3f}"


if __name__ == "__main__":
    run(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("bench-out"))
