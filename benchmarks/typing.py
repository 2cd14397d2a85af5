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

from pipeline.evaluate import NONE, TruthFile, confusion, evaluate
from pipeline.library import load_library
from pipeline.models import DetectionsFile, DetectParams
from pipeline.run import detect, detect_on_wall
from pipeline.wallcache import project_walls

EVALUATION_SEEDS = (0, 1, 2, 4, 7, 11, 31, 47)
CALIBRATION_SEEDS = (101, 102, 103, 104, 105, 106)
"""The seeds `pipeline/classify/calibration.json` was fitted on (`python -m pipeline.classify.fit`)."""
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


def calibration_error(scores: np.ndarray, correct: np.ndarray, bins: int = 10) -> float:
    """Expected calibration error: |accuracy − mean score| per score bin, weighted by the bin's share."""
    index = np.minimum((scores * bins).astype(int), bins - 1)
    total = 0.0
    for b in range(bins):
        inside = index == b
        if inside.any():
            total += inside.mean() * abs(float(correct[inside].mean()) - float(scores[inside].mean()))
    return total


def run(folder: Path) -> None:
    print("\n== typing: look-alike types on the example's seeds (jittered catalogue templates, 0.2° scans) ==")
    print(f"{'seed':>4} {'truth':>5} {'TP':>3} {'FP':>3} {'FN':>3} {'recall':>7} {'precision':>9} {'median mm':>9}")
    matrix: dict[str, dict[str, int]] = {}
    scores, correct, errors, worst = [], [], [], 1.0
    for seed in EVALUATION_SEEDS:
        document, truth = detections_of(folder, seed)
        result = evaluate(document, truth)
        c = result.summary()["overall"]
        print(f"{seed:>4} {len(truth.objects):>5} {c['tp']:>3} {c['fp']:>3} {c['fn']:>3} {c['recall']:>7.3f} "
              f"{c['precision']:>9.3f} {c['median_error_mm']:>9.1f}")
        worst = min(worst, c["recall"], c["precision"])
        errors += [p.distance_mm for p in result.pairs]
        right = {id(p.detection) for p in result.pairs}
        for det in document.detections:
            scores.append(det.score)
            correct.append(id(det) in right)
        for row, columns in confusion(document, truth).items():
            for column, n in columns.items():
                matrix.setdefault(row, {}).setdefault(column, 0)
                matrix[row][column] += n
    print(f"worst seed's recall/precision {worst:.3f} (target ≥ 0.95); median in-plane error "
          f"{np.median(errors):.1f} mm (target ≤ 5)")
    print_confusion(matrix)
    ece = calibration_error(np.array(scores), np.array(correct, bool))
    print(f"expected calibration error {ece:.3f} over {len(scores)} detections (target ≤ 0.05)")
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
    run(Path("bench-out"))
