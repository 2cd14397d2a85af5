"""Typing benchmark (issue 12): are look-alike types (socket ↔ switch) told apart, and does the score know?

Each seed's example installs its own product line of sockets and switches (plates 7–14 mm proud, 2–4 mm
apart, faint face detail) and its library is the catalogue's drawing, not a copy of the scan. Targets: typed
recall ≥ 0.95 and precision ≥ 0.95 on each evaluation seed, median in-plane error ≤ 5 mm, expected
calibration error ≤ 0.05. Calibration seeds are never evaluation seeds.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from pipeline.classify.features import FEATURES
from pipeline.evaluate import NONE, Evaluation, TruthFile, confusion, evaluate, reliability
from pipeline.library import load_library
from pipeline.models import DetectionsFile, DetectParams
from pipeline.run import detect, detect_on_wall
from pipeline.survey import project_walls

EVALUATION_SEEDS = (0, 1, 2, 4, 7, 11, 31, 47)
CALIBRATION_SEEDS = (101, 102, 103, 104, 105, 106, 107, 108, 109)
"""The seeds `pipeline/classify/model.json` was fitted on (`python -m benchmarks.typing --fit`)."""
ANGULAR_STEP_DEG = 0.2
"""Coarser than the default 0.12° (~1.3 M points a station), so that a seed scans in seconds."""


def example(folder: Path, seed: int):
    """The project of `seed` under `folder`, generated on first use."""
    from examples.building import generate_example
    from pipeline.project import is_project, open_project

    project_folder = folder / f"typing-seed-{seed}"
    if is_project(project_folder):
        return open_project(project_folder)
    return generate_example(project_folder, seed=seed, angular_step_deg=ANGULAR_STEP_DEG)


def detections_of(folder: Path, seed: int) -> tuple[DetectionsFile, TruthFile]:
    """Detect on the example of `seed`; its detections file and truth."""
    project = example(folder, seed)
    wall_set, _ = project_walls(project)
    library = load_library(project.library_folder)
    document = detect(wall_set, library).document(DetectParams(), library)
    return document, TruthFile.model_validate_json((project.folder / "truth.json").read_text())


def fit(folder: Path) -> None:
    """Fit the type decision's weights and its score calibration on the calibration seeds; store them."""
    from pipeline.classify.decide import TypeDecision
    from pipeline.classify.model import TypeModel, fit_calibration, fit_weights, raw_confidence
    from pipeline.consensus import Instance
    from pipeline.geometry import WallFrame
    from pipeline.run import typed_instances

    places: list[tuple[Instance, TypeDecision, str | None]] = []
    for seed in CALIBRATION_SEEDS:
        project = example(folder, seed)
        wall_set, _ = project_walls(project)
        templates = load_library(project.library_folder).templates(0.005)
        truth = TruthFile.model_validate_json((project.folder / "truth.json").read_text())
        centres = np.array([t.center for t in truth.objects])
        for image in wall_set.images:
            frame = WallFrame.from_wall(image.record)
            for instance, decision in typed_instances(image, templates, DetectParams(), 0.005):
                u, v = instance.centre[0] * 0.005, (image.rgb.shape[0] - instance.centre[1]) * 0.005
                distance = np.linalg.norm(centres - frame.to_world(u, v), axis=1)
                nearest = int(np.argmin(distance))
                places.append((instance, decision, truth.objects[nearest].type if distance[nearest] <= 0.05 else None))
        print(f"seed {seed}: {len(places)} places so far", flush=True)
    samples = [(d.cues, [c.type for c in d.cues].index(kind)) for _, d, kind in places
               if d.cues and kind in [c.type for c in d.cues]]
    weights = fit_weights(samples)
    model = TypeModel(weights, (0.0, 1.0), (0.0, 1.0))
    raw, right, chosen_types = [], [], []
    for instance, decision, kind in places:
        if decision.cues:
            probabilities = model.probabilities(decision.cues)
            chosen = decision.cues[int(np.argmax(probabilities))].type
            raw.append(raw_confidence(float(probabilities.max()), instance.score))
        else:
            chosen = decision.type
            raw.append(raw_confidence(1.0, instance.score))
        right.append(chosen == kind)
        chosen_types.append(chosen)
    knots = fit_calibration(np.array(raw), np.array(right))
    TypeModel(weights, *knots).save()
    typed = [kind == chosen for (_, d, kind), chosen in zip(places, chosen_types) if d.cues]
    print(f"look-alike places typed right on the calibration seeds: {np.mean(typed):.3f}")
    print(f"fitted on {len(samples)} look-alike places, {len(raw)} detections ({np.mean(right):.3f} right): "
          f"weights {dict(zip(FEATURES, np.round(weights, 3)))}")


def run(folder: Path) -> None:
    print("\n== typing: look-alike types on the example's seeds (jittered catalogue templates, 0.2° scans) ==")
    print(f"{'seed':>4} {'truth':>5} {'TP':>3} {'FP':>3} {'FN':>3} {'recall':>7} {'precision':>9} {'median mm':>9}")
    matrix: dict[str, dict[str, int]] = {}
    pairs, false, errors, worst = [], [], [], 1.0
    for seed in EVALUATION_SEEDS:
        document, truth = detections_of(folder, seed)
        result = evaluate(document, truth)
        c = result.summary()["overall"]
        print(f"{seed:>4} {len(truth.objects):>5} {c['tp']:>3} {c['fp']:>3} {c['fn']:>3} {c['recall']:>7.3f} "
              f"{c['precision']:>9.3f} {c['median_error_mm']:>9.1f}")
        worst = min(worst, c["recall"], c["precision"])
        errors += [p.distance_mm for p in result.pairs]
        pairs += result.pairs
        false += result.false
        for row, columns in confusion(document, truth).items():
            for column, n in columns.items():
                matrix.setdefault(row, {}).setdefault(column, 0)
                matrix[row][column] += n
    print(f"worst seed's recall/precision {worst:.3f} (target ≥ 0.95); median in-plane error "
          f"{np.median(errors):.1f} mm (target ≤ 5)")
    print_confusion(matrix)
    table = reliability(Evaluation(pairs, [], false, []))
    print("reliability: " + ", ".join(f"{b['low']:.1f}–{b['high']:.1f}: {b['count']} at {b['mean_score']:.2f}, "
                                      f"{b['share_right']:.2f} right" for b in table["bins"]))
    print(f"expected calibration error {table['expected_calibration_error']:.3f} over {len(pairs) + len(false)} "
          "detections (target ≤ 0.05)")
    wall_speed(folder)


def print_confusion(matrix: dict[str, dict[str, int]]) -> None:
    """Rows: truth type (`none`: false detections); columns: detected type (`none`: missed)."""
    types = sorted(({*matrix} | {c for row in matrix.values() for c in row}) - {NONE}) + [NONE]
    short = [t.replace("_", "")[:9] for t in types]
    print("confusion (rows truth, columns detected):")
    print(f"{'':>16}" + "".join(f"{s:>10}" for s in short))
    for row in types:
        if row in matrix:
            print(f"{row:>16}" + "".join(f"{matrix[row].get(c, 0):>10}" for c in types))


def wall_speed(folder: Path) -> None:
    """Detection on the longest wall of evaluation seed 0, best of three."""
    project = example(folder, EVALUATION_SEEDS[0])
    wall_set, _ = project_walls(project)
    image = max(wall_set.images, key=lambda w: w.record.width)
    templates = load_library(project.library_folder).templates(0.005)
    detect_on_wall(image, templates, DetectParams(), 0.005)  # warm up
    best = float("inf")
    for _ in range(3):
        started = time.perf_counter()
        detect_on_wall(image, templates, DetectParams(), 0.005)
        best = min(best, time.perf_counter() - started)
    print(f"detection on one {image.record.width:.1f} m wall ({len(templates)} types): {best:.2f} s")


if __name__ == "__main__":
    import argparse

    parser = argparse.ArgumentParser(description="typing benchmark; --fit refits pipeline/classify/model.json")
    parser.add_argument("--fit", action="store_true")
    parser.add_argument("--out", type=Path, default=Path("bench-out"))
    arguments = parser.parse_args()
    if arguments.fit:
        fit(arguments.out)
    else:
        run(arguments.out)
