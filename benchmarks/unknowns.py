"""Unknown mounted objects (issue 15, part 2): the corridor example of five seeds and the two-storey building of
five (`b0`–`b4`; each takes minutes to generate and image), each wall detected with its finishes and
unknowns; the protruding distractors (thermostats, radiators, notice boards, cable trunking; posters are flat)
are the truth's `unknown` objects.

A corridor also has a junction box hung askew (10–30° in the wall plane; its truth lists `roll_deg`): its box
error and turn error are printed apart (`turned`).

Targets: ≥ 0.9 of them proposed, median box size error (the largest of width, height and depth errors) ≤ 1 cm,
no unknown proposal where a library object was found (`on library`; an unknown where the library missed its
object is the fallback a reviewer relabels, printed apart as `on missed`), and finishes and unknowns together add
≤ 30 % to a wall's detection time. Baseline: before this stage no unknown was proposed (recall 0).
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from examples.building.house import make_house
from examples.building.house_truth import house_truth_objects
from examples.building.layout import make_layout
from examples.building.write import truth_objects
from pipeline.classify.learned import library_classifier
from pipeline.evaluate import TruthFile, evaluate
from pipeline.evaluate_unknowns import evaluate_unknowns
from pipeline.library import load_library
from pipeline.models import UNKNOWN, DetectionsFile, DetectParams, FinishParams, UnknownParams
from pipeline.project import Project, is_project, open_project
from pipeline.run import detect_wall
from pipeline.survey import project_walls

SEEDS = (0, 1, 2, 4, 7)
BUILDING_SEEDS = (0, 1, 2, 3, 4)
RECALL_TARGET = 0.9
SIZE_TARGET_MM = 10.0
TIME_TARGET = 0.3
_ADDED = ("finishes", "unknowns")


def run(out: Path, *, seeds: tuple[int, ...] = SEEDS, building_seeds: tuple[int, ...] = BUILDING_SEEDS
        ) -> list[dict]:
    """Each seed's corridor under `out` (`seed-N`, shared with `benchmarks.detection`) and building
    (`building-N`, shared with `benchmarks.finishes`), scored and printed; the targets are judged on all."""
    print("\n== unknown objects: protruding non-library objects of the corridor and building, proposed, measured ==")
    print(f"{'seed':>4} {'truth':>5} {'found':>5} {'recall':>6} {'median mm':>9} {'on library':>10} {'extra':>5} "
          f"{'on missed':>9} {'lib recall':>10} {'+unknowns':>9} {'+both':>6}  size errors (w, h, d mm)")
    rows = [one_seed(out / f"seed-{seed}", seed) for seed in seeds]
    rows += [one_seed(out / f"building-{seed}", seed, building=True) for seed in building_seeds]
    found, total = sum(r["found"] for r in rows), sum(r["truth"] for r in rows)
    errors = [e for r in rows for e in r["box_errors_mm"]]
    worst_time = max(r["time_added"] for r in rows)
    on_library = sum(r["on_library"] for r in rows)
    turned = [t for r in rows for t in r["turned"]]
    print(f" all {total:>5} {found:>5} {found / max(total, 1):>6.3f} {np.median(errors):>9.1f} {on_library:>10} "
          f"{sum(r['extra'] for r in rows):>5} {sum(r['on_missed_library'] for r in rows):>9}")
    recall, median = found / max(total, 1), float(np.median(errors))
    if turned:
        print(f"turned: {len(turned)} matched, median box error "
              f"{np.median([t['box_error_mm'] for t in turned]):.1f} mm, median |turn error| "
              f"{np.median([abs(t['roll_error_deg']) for t in turned]):.1f}°")
    print(f"targets: recall ≥ {RECALL_TARGET} ({'met' if recall >= RECALL_TARGET else 'NOT met'}), "
          f"median box error ≤ {SIZE_TARGET_MM:.0f} mm ({'met' if median <= SIZE_TARGET_MM else 'NOT met'}), "
          f"0 on a library object found ({'met' if on_library == 0 else 'NOT met'}), finishes and unknowns add ≤ "
          f"{TIME_TARGET:.0%} (worst seed {worst_time:.0%}: {'met' if worst_time <= TIME_TARGET else 'NOT met'})")
    out.mkdir(parents=True, exist_ok=True)
    (out / "unknowns.json").write_text(json.dumps(rows, indent=1))
    return rows


def one_seed(folder: Path, seed: int, *, building: bool = False) -> dict:
    """One seed's corridor (or building): its unknown proposals scored, and what finishes and unknowns add to
    each wall."""
    project = _project(folder, seed, building)
    wall_set, _ = project_walls(project)
    library = load_library(project.library_folder)
    pixel = project.record.ortho.pixel_size_m
    classifier, _ = library_classifier(library, pixel)
    detections, ratios, unknown_ratios = [], [], []
    for image in wall_set.images:
        started = time.perf_counter()
        outcome = detect_wall(image, library=library, params=DetectParams(), classifier=classifier,
                              finishes=FinishParams(), unknowns=UnknownParams())
        total = time.perf_counter() - started
        added = sum(outcome.seconds.get(stage, 0.0) for stage in _ADDED)
        ratios.append(added / max(total - added, 1e-9))
        unknown_ratios.append(outcome.seconds.get("unknowns", 0.0) / max(total - added, 1e-9))
        detections.extend(outcome.detections)
    document = DetectionsFile(walls=[w.record.contract() for w in wall_set.images], detections=detections)
    truth = _truth(project, seed, building)
    result = evaluate_unknowns(document, truth)
    library_recall = evaluate(document, truth).counts()["recall"]
    summary = result.summary()
    errors = [p.box_error_mm for p in result.pairs]
    turned = [p for p in result.pairs if (p.truth.model_extra or {}).get("roll_deg")]
    sizes = "; ".join(f"{p.truth.size and round(p.truth.size[0] * 1000)}: "
                      + ", ".join(f"{e:+.0f}" for e in p.errors_mm) for p in result.pairs)
    label = f"b{seed}" if building else str(seed)
    row = {"seed": label, "truth": summary["truth"], "found": summary["found"], "recall": summary["recall"],
           "median_box_error_mm": summary["median_box_error_mm"], "box_errors_mm": errors,
           "on_library": summary["on_library"], "on_missed_library": summary["on_missed_library"],
           "extra": summary["extra"], "library_recall": library_recall,
           "time_added": float(np.median(ratios)), "unknowns_added": float(np.median(unknown_ratios)),
           "turned": [{"box_error_mm": p.box_error_mm, "roll_error_deg": p.roll_error_deg} for p in turned]}
    print(f"{label:>4} {row['truth']:>5} {row['found']:>5} {row['recall'] or 0:>6.3f} "
          f"{row['median_box_error_mm'] or 0:>9.1f} {row['on_library']:>10} {row['extra']:>5} "
          f"{row['on_missed_library']:>9} {library_recall:>10.3f} {row['unknowns_added']:>9.1%} "
          f"{row['time_added']:>6.0%}  "
          f"{sizes if len(result.pairs) <= 6 else ''}"
          + "".join(f"; turned: {p.box_error_mm:.1f} mm, {p.roll_error_deg:+.1f}°" for p in turned))
    return row


def _project(folder: Path, seed: int, building: bool) -> Project:
    from examples.building import generate_example
    from examples.building.write import generate_building

    if is_project(folder):
        return open_project(folder)
    return generate_building(folder, seed=seed) if building else generate_example(folder, seed=seed)


def _truth(project: Project, seed: int, building: bool) -> TruthFile:
    """The project's truth; an example generated before issue 15 lists no unknown objects, so its truth is then
    drawn again from the seed's layout (the same components, the distractors added)."""
    truth = TruthFile.model_validate_json((project.folder / "truth.json").read_text())
    if any(t.type == UNKNOWN for t in truth.objects):
        return truth
    if building:
        return TruthFile.model_validate(house_truth_objects(make_house(seed), np.zeros(3)))
    return TruthFile.model_validate(truth_objects(make_layout(seed), np.zeros(3)))


if __name__ == "__main__":
    run(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("bench-out"))
