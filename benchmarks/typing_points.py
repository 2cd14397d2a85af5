"""Is 1- vs 3-gang switch evidence left in the raw points? A measurement for issue 12 of the type decision's cue.

On the typing examples' sparse corridor end walls (0.3–0.5 points a 5 mm pixel) the orthoimage fills most pixels
from their neighbours, and what the library draws apart (two 2 × 2 px side toggles, 15 grey levels darker) is
blurred into the plate. Here every raw point near a switch place is compared with each template's grey front at
its exact sub-pixel position: per station a gain and an offset are fitted (exposure differs between stations),
the template may shift by up to a pixel in quarter pixels, and the residual sums of squares of the two templates
give a Gaussian log-likelihood ratio (positive: the 3-gang fits better; `pipeline.classify.points`, clipped at
±10 as the cue is). Printed per place beside the type decision's pattern cue, with the area under the ROC curve of
each over all places.

    python -m benchmarks.typing_points --out bench-out 4 7 0 1
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from sklearn.metrics import roc_auc_score

from benchmarks.typing import EVALUATION_SEEDS, example, labelled_places
from pipeline.classify.learned import library_classifier
from pipeline.classify.points import WallPoints, grey_front, log_likelihoods
from pipeline.evaluate import TruthFile
from pipeline.library import load_library
from pipeline.recognition import placed
from pipeline.survey import project_walls
from pipeline.tiles import project_store

PIXEL_M = 0.005
_TYPES = ("switch_1gang", "switch_3gang")


@dataclass(frozen=True)
class Place:
    seed: int
    wall: str
    truth: str
    chosen: str
    score: float
    points: int
    points_per_px: float
    log_ratio: float
    """Log-likelihood of the 3-gang template's front over the 1-gang one's at the raw points."""
    pattern: float
    """The type decision's pattern cue, 3-gang minus 1-gang."""


def switch_places(folder: Path, seed: int) -> list[Place]:
    """Every recognised switch of `seed`'s example whose truth is a 1- or 3-gang switch."""
    project = example(folder, seed)
    wall_set, _ = project_walls(project)
    library = load_library(project.library_folder)
    templates = {t.name: t for t in library.templates(PIXEL_M)}
    if not all(name in templates and templates[name].colour is not None for name in _TYPES):
        return []
    fronts = [grey_front(templates[name]) for name in _TYPES]
    classifier, _ = library_classifier(library, PIXEL_M)
    truth = TruthFile.model_validate_json((project.folder / "truth.json").read_text())
    store = project_store(project)
    images = {w.record.id: w for w in wall_set.images}
    places = []
    for instance, decision, kind, wall in labelled_places(wall_set, list(templates.values()), truth, classifier):
        if kind not in _TYPES or not decision.cues:
            continue
        image = images[wall]
        centre = next(c.centre for c in decision.cues if c.type in (_TYPES[1], decision.type))
        near = WallPoints.of_wall(store, image.record, image.rgb.shape[0], PIXEL_M)
        plate = near.near(placed(centre, fronts[0].shape))
        values = log_likelihoods(plate, fronts)
        if values is None:
            continue
        pattern = {c.type: c.pattern for c in decision.cues}
        face_px = (fronts[0].shape[0] - 4) * (fronts[0].shape[1] - 4)
        places.append(Place(seed, wall, kind, decision.type, decision.score, len(plate.grey), len(plate.grey) / face_px,
                            float(values[1] - values[0]),
                            pattern.get(_TYPES[1], 0.0) - pattern.get(_TYPES[0], 0.0)))
    return places


def run(folder: Path, seeds: list[int]) -> None:
    places: list[Place] = []
    print(f"{'seed':>4} {'wall':>4} {'truth':>12} {'typed':>12} {'score':>5} {'pts/px':>6} {'log ratio':>9} "
          f"{'pattern':>7}")
    for seed in seeds:
        for p in switch_places(folder, seed):
            places.append(p)
            print(f"{p.seed:>4} {p.wall:>4} {p.truth:>12} {p.chosen:>12} {p.score:>5.2f} {p.points_per_px:>6.2f} "
                  f"{p.log_ratio:>9.1f} {p.pattern:>7.3f}", flush=True)
    three = np.array([p.truth == _TYPES[1] for p in places])
    if three.all() or not three.any():
        print("one kind of switch only: no ROC curve")
        return
    right = np.mean([(p.log_ratio > 0) == t for p, t in zip(places, three)])
    print(f"{len(places)} switches ({int(three.sum())} 3-gang): area under the ROC curve, raw points' log ratio "
          f"{roc_auc_score(three, [p.log_ratio for p in places]):.3f}, pattern cue "
          f"{roc_auc_score(three, [p.pattern for p in places]):.3f}; log ratio's sign right at {right:.3f}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description="1- vs 3-gang evidence in the raw points at switch places")
    parser.add_argument("seeds", type=int, nargs="*", default=list(EVALUATION_SEEDS))
    parser.add_argument("--out", type=Path, default=Path("bench-out"))
    arguments = parser.parse_args()
    run(arguments.out, arguments.seeds)
