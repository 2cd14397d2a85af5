"""Is 1- vs 3-gang switch evidence left in the raw points? A measurement for issue 12, not a pipeline stage.

On the typing examples' sparse corridor end walls (0.3–0.5 points a 5 mm pixel) the orthoimage fills most pixels
from their neighbours, and what the library draws apart (two 2 × 2 px side toggles, 15 grey levels darker) is
blurred into the plate. Here every raw point near a switch place is compared with each template's grey front at
its exact sub-pixel position: per station a gain and an offset are fitted (exposure differs between stations),
the template may shift by up to a pixel in quarter pixels, and the residual sums of squares of the two templates
give a Gaussian log-likelihood ratio (positive: the 3-gang fits better). Printed per place beside the type
decision's pattern cue, with the area under the ROC curve of each over all places.

    python -m benchmarks.typing_points --out bench-out 4 7 0 1
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from sklearn.metrics import roc_auc_score

from benchmarks.typing import EVALUATION_SEEDS, example, labelled_places
from pipeline.classify.learned import library_classifier
from pipeline.evaluate import TruthFile
from pipeline.geometry import WallFrame
from pipeline.library import load_library
from pipeline.recognition import placed
from pipeline.survey import project_walls
from pipeline.tiles import Points, project_store

PIXEL_M = 0.005
_TYPES = ("switch_1gang", "switch_3gang")
_SHIFTS_PX = np.arange(-1.0, 1.01, 0.25)
_RIM_PX = 2
"""The plate's rim is left out: its grazing returns say nothing about the face."""
_FRONT_MM = 40.0
"""Points further off the wall plane than this are not the plate."""
_MIN_POINTS = 20
_GREY = np.array([0.299, 0.587, 0.114], np.float32)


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


def residual(grey: np.ndarray, station: np.ndarray, x: np.ndarray, y: np.ndarray, front: np.ndarray
             ) -> tuple[float, int]:
    """The least residual sum of squares of the points' grey (n,) against `front` (h, w) sampled at their
    template coordinates `x`, `y` (pixels, pixel centres at .5) over the shifts, with a gain and an offset per
    station; and how many points it was taken over (0: too few on the face)."""
    height, width = front.shape
    best, count = np.inf, 0
    for dx in _SHIFTS_PX:
        for dy in _SHIFTS_PX:
            tx, ty = (x + dx - 0.5).astype(np.float32), (y + dy - 0.5).astype(np.float32)
            face = (tx >= _RIM_PX) & (tx <= width - 1 - _RIM_PX) & (ty >= _RIM_PX) & (ty <= height - 1 - _RIM_PX)
            if face.sum() < _MIN_POINTS:
                continue
            drawn = cv2.remap(front, tx[face][None], ty[face][None], cv2.INTER_LINEAR)[0]
            total = 0.0
            for k in np.unique(station[face]):
                mine = station[face] == k
                design = np.stack([np.ones(int(mine.sum())), drawn[mine]], axis=1)
                coefficients = np.linalg.lstsq(design, grey[face][mine], rcond=None)[0]
                total += float(np.sum((design @ coefficients - grey[face][mine]) ** 2))
            if total < best:
                best, count = total, int(face.sum())
    return best, count


def _near(store_points: Points, frame: WallFrame, height_px: int, box: tuple[int, int, int, int]
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Grey, station and template coordinates of the points in front of the plate's box."""
    s, t, depth = frame.to_wall(store_points.xyz.astype(np.float64))
    x, y = s / PIXEL_M - box[0], height_px - t / PIXEL_M - box[1]
    front = np.abs(depth * 1000) < _FRONT_MM
    grey = store_points.rgb[front].astype(np.float32) @ _GREY
    return grey, store_points.station[front], x[front], y[front]


def switch_places(folder: Path, seed: int) -> list[Place]:
    """Every recognised switch of `seed`'s example whose truth is a 1- or 3-gang switch."""
    project = example(folder, seed)
    wall_set, _ = project_walls(project)
    library = load_library(project.library_folder)
    templates = {t.name: t for t in library.templates(PIXEL_M)}
    colours = [templates[name].colour if name in templates else None for name in _TYPES]
    fronts = [cv2.cvtColor(colour, cv2.COLOR_RGB2GRAY).astype(np.float32) for colour in colours if colour is not None]
    if len(fronts) < len(_TYPES):
        return []
    classifier, _ = library_classifier(library, PIXEL_M)
    truth = TruthFile.model_validate_json((project.folder / "truth.json").read_text())
    store = project_store(project)
    images = {w.record.id: w for w in wall_set.images}
    places = []
    for instance, decision, kind, wall in labelled_places(wall_set, list(templates.values()), truth, classifier):
        if kind not in _TYPES or not decision.cues:
            continue
        image = images[wall]
        height = image.rgb.shape[0]
        centre = next(c.centre for c in decision.cues if c.type in (_TYPES[1], decision.type))
        frame = WallFrame.from_wall(image.record).translated(-store.offset)
        u, v = centre[0] * PIXEL_M, (height - centre[1]) * PIXEL_M
        corners = frame.to_world(np.array([u - 0.06, u + 0.06]), np.array([v - 0.06, v + 0.06]),
                                 np.array([-0.05, 0.05]))
        points = store.read_box(corners.min(axis=0), corners.max(axis=0))
        box = placed(centre, fronts[0].shape)
        grey, station, x, y = _near(points, frame, height, box)
        (one, count), (three, _) = (residual(grey, station, x, y, front) for front in fronts)
        if count == 0 or not np.isfinite(one + three):
            continue
        noise = min(one, three) / count
        pattern = {c.type: c.pattern for c in decision.cues}
        face_px = (fronts[0].shape[0] - 2 * _RIM_PX) * (fronts[0].shape[1] - 2 * _RIM_PX)
        places.append(Place(seed, wall, kind, decision.type, decision.score, count, count / face_px,
                            (one - three) / (2 * noise), pattern.get(_TYPES[1], 0.0) - pattern.get(_TYPES[0], 0.0)))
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
