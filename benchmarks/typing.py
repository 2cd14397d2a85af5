"""Typing benchmark (issue 12): are look-alike types (socket ↔ switch) told apart, and does the score know?

Each seed's example installs its own product line of sockets and switches (plates 7–14 mm proud, 2–4 mm
apart, faint face detail) and its library is the catalogue's drawing, not a copy of the scan. Targets: typed
recall ≥ 0.95 and precision ≥ 0.95 on each evaluation seed, median in-plane error ≤ 5 mm, expected
calibration error ≤ 0.05. Calibration seeds are never evaluation seeds.
"""

from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.classify.augment import NOT_AN_OBJECT
from pipeline.classify.decide import TypeDecision
from pipeline.classify.features import FEATURES
from pipeline.classify.learned import Classifier, library_classifier, library_key, train_from_library
from pipeline.classify.reviews import ReviewedPlace, learn_from_reviews
from pipeline.consensus import Instance
from pipeline.evaluate import MATCH_DISTANCE_M, NONE, Evaluation, TruthFile, confusion, evaluate, reliability
from pipeline.geometry import WallFrame
from pipeline.library import Template, load_library
from pipeline.models import DetectionsFile, DetectParams
from pipeline.run import detect, detect_on_wall, typed_instances
from pipeline.survey import project_walls
from pipeline.tiles import TileStore, project_store
from pipeline.wallimages import WallSet

EVALUATION_SEEDS = (0, 1, 2, 4, 7, 11, 31, 47)
CALIBRATION_SEEDS = (101, 102, 103, 104, 105, 106, 107, 108, 109)
"""The seeds `pipeline/classify/model.json` was fitted on (`python -m benchmarks.typing --fit`)."""
CALIBRATION_BUILDINGS = (201, 202)
"""Generated buildings whose places join the fit: their far and grazing walls are scanned sparsely, where a
template's gradient correlation tells look-alikes apart far less than on the corridor, and weights fitted on
corridors alone trusted it 50 times more than the relief level. Never the building benchmark's seeds."""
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


def building(folder: Path, seed: int):
    """The generated building of `seed` under `folder` (as `benchmarks.building` names it), made on first use."""
    from examples.building.write import generate_building
    from pipeline.project import is_project, open_project

    project_folder = folder / f"building-{seed}"
    return open_project(project_folder) if is_project(project_folder) else generate_building(project_folder, seed=seed)


def detections_of(folder: Path, seed: int) -> tuple[DetectionsFile, TruthFile]:
    """Detect on the example of `seed`; its detections file and truth."""
    project = example(folder, seed)
    wall_set, _ = project_walls(project)
    library = load_library(project.library_folder)
    document = detect(wall_set, library, tiles=project_store(project)).document(DetectParams(), library)
    return document, TruthFile.model_validate_json((project.folder / "truth.json").read_text())


Place = tuple[Instance, TypeDecision, str | None, str]
"""A recognised object, its type decision, the truth's type there (None: no object) and its wall's id."""


def labelled_places(wall_set: WallSet, templates: list[Template], truth: TruthFile, classifier: Classifier,
                    walls: set[str] | None = None, tiles: TileStore | None = None) -> list[Place]:
    """Every recognised object of `walls` (default: all) with the truth's type where it stands (`tiles`: the raw
    points, as `detect`'s)."""
    centres = np.array([t.center for t in truth.objects])
    places: list[Place] = []
    for image in wall_set.images:
        if walls is not None and image.record.id not in walls:
            continue
        frame = WallFrame.from_wall(image.record)
        for instance, decision in typed_instances(image, templates, DetectParams(), 0.005, classifier=classifier,
                                                  tiles=tiles):
            u, v = instance.centre[0] * 0.005, (image.rgb.shape[0] - instance.centre[1]) * 0.005
            distance = np.linalg.norm(centres - frame.to_world(u, v), axis=1)
            nearest = int(np.argmin(distance))
            kind = truth.objects[nearest].type if distance[nearest] <= MATCH_DISTANCE_M else None
            places.append((instance, decision, kind, image.record.id))
    return places


def reviewed_wall(places: list[Place]) -> str:
    """The wall a reviewer would start with: the one with the most detections."""
    counts = Counter(wall for *_, wall in places)
    return max(sorted(counts), key=lambda wall: counts[wall])


def review(places: list[Place], wall: str, height_px: int) -> list[ReviewedPlace]:
    """What a reviewer who knows the truth decides on `wall`: each detection confirmed, relabelled to the
    truth's type, or rejected where no object is."""
    return [ReviewedPlace(wall, instance.centre[0] * 0.005, (height_px - instance.centre[1]) * 0.005,
                          kind or NOT_AN_OBJECT, kind or decision.type)
            for instance, decision, kind, on in places if on == wall]


def learned_on_one_wall(wall_set: WallSet, templates: list[Template], places: list[Place],
                        classifier: Classifier) -> tuple[str, Classifier, float]:
    """Review the wall with the most detections, learn from it; (wall, learned classifier, seconds)."""
    wall = reviewed_wall(places)
    images = {w.record.id: w for w in wall_set.images}
    decided = review(places, wall, images[wall].rgb.shape[0])
    started = time.perf_counter()
    learned = learn_from_reviews(classifier, decided, images, templates, pixel_size_m=0.005)
    return wall, learned, time.perf_counter() - started


@dataclass(frozen=True)
class _OneWallReviewed:
    """A seed's places typed by the library-trained classifier, and the classifier learned from one wall."""

    wall_set: WallSet
    templates: list[Template]
    truth: TruthFile
    first: list[Place]
    wall: str
    learned: Classifier
    seconds: float
    others: set[str]
    tiles: TileStore


def _one_wall_reviewed(project) -> _OneWallReviewed:
    wall_set, _ = project_walls(project)
    library = load_library(project.library_folder)
    templates = library.templates(0.005)
    classifier, _ = library_classifier(library, 0.005)
    truth = TruthFile.model_validate_json((project.folder / "truth.json").read_text())
    tiles = project_store(project)
    first = labelled_places(wall_set, templates, truth, classifier, tiles=tiles)
    wall, learned, seconds = learned_on_one_wall(wall_set, templates, first, classifier)
    others = {w.record.id for w in wall_set.images} - {wall}
    return _OneWallReviewed(wall_set, templates, truth, first, wall, learned, seconds, others, tiles)


def fit(folder: Path, *, weights: bool = True, model_file: Path | None = None, only: str | None = None,
        buildings: bool = True) -> None:
    """Fit the type decision's weights (unless `weights` is False: the stored ones are kept; with `only`, that
    feature's weight alone, by a 1-D search) and its score calibration on the calibration seeds (and, with
    `buildings`, the calibration buildings); store them in `model_file` (default: the bundled `model.json`).

    Each seed gives its places twice: typed with the library-trained classifier, and (on the walls not
    reviewed) typed after learning from the wall with the most detections, so the weight of each learned cue
    says how far such a classifier is to be trusted, and the calibration holds for both.
    """
    from pipeline.classify.model import (
        MODEL_FILE,
        TypeModel,
        fit_calibration,
        fit_one_weight,
        fit_weights,
        load_model,
        raw_confidence,
        relief_fit,
    )

    places: list[Place] = []
    projects = [(f"seed {seed}", lambda seed=seed: example(folder, seed)) for seed in CALIBRATION_SEEDS]
    if buildings:
        projects += [(f"building {seed}", lambda seed=seed: building(folder, seed)) for seed in CALIBRATION_BUILDINGS]
    for name, project in projects:
        reviewed = _one_wall_reviewed(project())
        first, learned, others = reviewed.first, reviewed.learned, reviewed.others
        places += first + labelled_places(reviewed.wall_set, reviewed.templates, reviewed.truth, learned, others,
                                          tiles=reviewed.tiles)
        print(f"{name}: {len(places)} places so far", flush=True)
    samples = [(d.cues, [c.type for c in d.cues].index(kind)) for _, d, kind, _ in places
               if d.cues and kind in [c.type for c in d.cues]]
    if only is not None:
        chosen_weights = fit_one_weight(samples, load_model().weights, FEATURES.index(only))
        print(f"{only}'s weight fitted, the others kept: {chosen_weights[FEATURES.index(only)]:.3f}")
    else:
        # A classifier's log-probability is an expert's vote: it may count for nothing, never against itself.
        fitted = tuple(max(w, 0.0) if name.endswith("_log_p") else w
                       for name, w in zip(FEATURES, fit_weights(samples)))
        print(f"weights fitted: {dict(zip(FEATURES, np.round(fitted, 3)))}")
        chosen_weights = fitted if weights else load_model().weights
    model = TypeModel(chosen_weights, (0.0, 1.0), (0.0, 1.0))
    raw, right, chosen_types = [], [], []
    for instance, decision, kind, _ in places:
        if decision.cues:
            probabilities = model.probabilities(decision.cues)
            best = decision.cues[int(np.argmax(probabilities))]
            chosen = best.type
            # look-alikes are plates: 5 % of their depth is below 3 uncertainties of their level
            raw.append(raw_confidence(float(probabilities.max()), instance.score, relief_fit(best)))
        else:
            chosen = decision.type
            raw.append(raw_confidence(1.0, instance.score, decision.relief_fit))
        right.append(chosen == kind)
        chosen_types.append(chosen)
    knots = fit_calibration(np.array(raw), np.array(right))
    TypeModel(chosen_weights, *knots).save(model_file or MODEL_FILE)
    typed = [kind == chosen for (_, d, kind, _), chosen in zip(places, chosen_types) if d.cues]
    print(f"look-alike places typed right on the calibration seeds: {np.mean(typed):.3f}")
    kept = "" if weights and only is None else f" (kept{'' if only is None else ' but ' + only})"
    print(f"fitted on {len(samples)} look-alike places, {len(raw)} detections ({np.mean(right):.3f} right): "
          f"weights {dict(zip(FEATURES, np.round(chosen_weights, 3)))}{kept}")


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
    training_speed(folder)
    learning_from_one_wall(folder)
    learning_speed(folder)


def print_confusion(matrix: dict[str, dict[str, int]]) -> None:
    """Rows: truth type (`none`: false detections); columns: detected type (`none`: missed)."""
    types = sorted(({*matrix} | {c for row in matrix.values() for c in row}) - {NONE}) + [NONE]
    short = [t.replace("_", "")[:9] for t in types]
    print("confusion (rows truth, columns detected):")
    print(f"{'':>16}" + "".join(f"{s:>10}" for s in short))
    for row in types:
        if row in matrix:
            print(f"{row:>16}" + "".join(f"{matrix[row].get(c, 0):>10}" for c in types))


BASELINE_WALL_S = 1.84
"""`wall_speed` before the learned classifier (commit f59dd1d, this 2-core machine, shared with others)."""


def wall_speed(folder: Path) -> None:
    """Detection on the longest wall of evaluation seed 0, best of three: with the library-trained classifier
    and the raw points, without the raw points, and without either (as before the classifier existed),
    interleaved so that all see the same load on the shared cores."""
    project = example(folder, EVALUATION_SEEDS[0])
    wall_set, _ = project_walls(project)
    image = max(wall_set.images, key=lambda w: w.record.width)
    library = load_library(project.library_folder)
    templates = library.templates(0.005)
    classifier, _ = library_classifier(library, 0.005)
    tiles = project_store(project)
    runs = {"with": (classifier, tiles), "no points": (classifier, None), "without": (None, None)}
    detect_on_wall(image, templates, DetectParams(), 0.005, classifier=classifier, tiles=tiles)  # warm up
    best = dict.fromkeys(runs, float("inf"))
    for _ in range(3):
        for kind, (used, points) in runs.items():
            started = time.perf_counter()
            detect_on_wall(image, templates, DetectParams(), 0.005, classifier=used, tiles=points)
            best[kind] = min(best[kind], time.perf_counter() - started)
    print(f"detection on one {image.record.width:.1f} m wall ({len(templates)} types): {best['with']:.2f} s with "
          f"the learned classifier and the raw points, {best['no points']:.2f} s without the points "
          f"({best['with'] / best['no points']:.2f}×), {best['without']:.2f} s without either: "
          f"{best['with'] / best['without']:.2f}× (target ≤ 1.5×; {BASELINE_WALL_S} s at f59dd1d on a quieter machine)")


def training_speed(folder: Path) -> None:
    """Training the classifier from each evaluation seed's library (no cache), the slowest (target < 30 s)."""
    seconds = []
    for seed in EVALUATION_SEEDS:
        library = load_library(example(folder, seed).library_folder)
        started = time.perf_counter()
        train_from_library(library.templates(0.005), library_key(library, 0.005), pixel_size_m=0.005)
        seconds.append(time.perf_counter() - started)
    print(f"training from a {len(library.names)}-type library: {np.median(seconds):.1f} s median, "
          f"{max(seconds):.1f} s slowest of {len(seconds)} (target < 30 s)")


def learning_from_one_wall(folder: Path) -> None:
    """Per evaluation seed: review the wall with the most detections (by the truth), learn, and count the typing
    errors (a detection of the wrong type, or where no object is) on the other walls before and after."""
    print("learning from one reviewed wall: typing errors on the other walls")
    print(f"{'seed':>4} {'wall':>5} {'reviewed':>8} {'learn s':>7} {'before':>6} {'after':>5}")
    totals = [0, 0]
    for seed in EVALUATION_SEEDS:
        reviewed = _one_wall_reviewed(example(folder, seed))
        wall_set, templates, truth = reviewed.wall_set, reviewed.templates, reviewed.truth
        first, wall, learned, seconds, others = (reviewed.first, reviewed.wall, reviewed.learned, reviewed.seconds,
                                                 reviewed.others)
        before = sum(d.type != kind for _, d, kind, on in first if on in others)
        after = sum(d.type != kind for _, d, kind, _ in labelled_places(wall_set, templates, truth, learned, others,
                                                                      tiles=reviewed.tiles))
        totals[0] += before
        totals[1] += after
        print(f"{seed:>4} {wall:>5} {learned.reviewed:>8} {seconds:>7.1f} {before:>6} {after:>5}")
    print(f"typing errors on the walls not reviewed: {totals[0]} before, {totals[1]} after learning")


def learning_speed(folder: Path, decisions: int = 200) -> None:
    """Learning from `decisions` reviewed places spread over evaluation seed 0's walls (target < 10 s)."""
    project = example(folder, EVALUATION_SEEDS[0])
    wall_set, _ = project_walls(project)
    library = load_library(project.library_folder)
    classifier, _ = library_classifier(library, 0.005)
    rng = np.random.default_rng(0)
    names = [*library.names, NOT_AN_OBJECT]
    images = {w.record.id: w for w in wall_set.images}
    walls = sorted(images)
    places = []
    for k in range(decisions):
        wall = images[walls[k % len(walls)]]
        places.append(ReviewedPlace(wall.record.id, rng.uniform(0.2, wall.record.width - 0.2),
                                    rng.uniform(0.2, wall.record.height - 0.2), names[k % len(names)],
                                    library.names[k % len(library.names)]))
    started = time.perf_counter()
    learn_from_reviews(classifier, places, images, library.templates(0.005), pixel_size_m=0.005)
    print(f"learning from {decisions} decisions: {time.perf_counter() - started:.1f} s (target < 10 s)")


if __name__ == "__main__":
    import argparse

    parser = argparse.ArgumentParser(description="typing benchmark; --fit refits pipeline/classify/model.json")
    parser.add_argument("--fit", action="store_true")
    parser.add_argument("--calibrate", action="store_true", help="with --fit: keep the stored cue weights")
    parser.add_argument("--model", type=Path, default=None, help="with --fit: write here, not the bundled model")
    parser.add_argument("--only", choices=FEATURES, default=None,
                        help="with --fit: fit this cue's weight alone (1-D search), keep the others")
    parser.add_argument("--no-buildings", action="store_true", help="with --fit: the calibration seeds only")
    parser.add_argument("--out", type=Path, default=Path("bench-out"))
    arguments = parser.parse_args()
    if arguments.fit:
        fit(arguments.out, weights=not arguments.calibrate, model_file=arguments.model, only=arguments.only,
            buildings=not arguments.no_buildings)
    else:
        run(arguments.out)
