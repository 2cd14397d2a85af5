"""Learning from the reviewers: the decisions on one wall correct the type on the others."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pipeline.classify.augment import NOT_AN_OBJECT
from pipeline.classify.learned import Classifier, library_classifier
from pipeline.classify.reviews import MIN_REVIEWED, ReviewedPlace, TooFewReviews, learn_from_reviews, reviewed_label
from pipeline.models import Detection
from pipeline.run import detect
from tests.pipeline.classify.test_learned import PIXEL_M, plates
from tests.pipeline.synthetic import PlantedObject, planted_walls_and_truth

MATCH_M = 0.05


@pytest.fixture(scope="module")
def installed_apart(tmp_path_factory: pytest.TempPathFactory):
    """A catalogue drawing plain sockets 9 mm and plain switches 12 mm proud (their faces alike: only the level
    tells them apart), and four walls whose products stand the other way round, as when a catalogue's depths
    are wrong: every decision made on the drawings is misled, a reviewer knows better."""
    folder = tmp_path_factory.mktemp("reviews")
    plain = {"recess_mm": 0.0, "rocker_mm": 0.0, "detail": 0.0}
    catalogue = plates(folder / "catalogue", socket_mm=9.0, switch_mm=12.0, **plain)
    installed = plates(folder / "installed", socket_mm=12.0, switch_mm=9.0, **plain)
    wall_set, truth = planted_walls_and_truth(4, installed, width_m=3.0, per_wall=6, seed=3, noise_mm=1.0)
    library_trained, _ = library_classifier(catalogue, PIXEL_M, cache=folder / "cache")
    return catalogue, wall_set, truth, library_trained


def _matched(detections: list[Detection], objects: list[PlantedObject]) -> list[tuple[PlantedObject, Detection | None]]:
    pairs = []
    for planted in objects:
        near = [d for d in detections if d.wall == planted.wall
                and np.hypot(d.u - planted.u_m, d.v - planted.v_m) <= MATCH_M]
        pairs.append((planted, min(near, key=lambda d: np.hypot(d.u - planted.u_m, d.v - planted.v_m))
                      if near else None))
    return pairs


def _typing_errors(catalogue, wall_set, truth, classifier: Classifier, walls: list[str]) -> int:
    detections = detect(wall_set, catalogue, walls=walls, classifier=classifier).detections
    return sum(d is None or d.type != p.type for p, d in _matched(detections, [t for t in truth if t.wall in walls]))


def test_reviewing_one_wall_lowers_the_typing_errors_on_the_others(installed_apart) -> None:
    catalogue, wall_set, truth, library_trained = installed_apart
    on_first = detect(wall_set, catalogue, walls=["W1"], classifier=library_trained).detections
    decided = [ReviewedPlace("W1", d.u, d.v, p.type, p.type) for p, d in _matched(on_first, truth) if d is not None]
    assert len(decided) >= MIN_REVIEWED
    learned = learn_from_reviews(library_trained, decided, {w.record.id: w for w in wall_set.images},
                                 catalogue.templates(PIXEL_M), pixel_size_m=PIXEL_M)
    others = ["W2", "W3", "W4"]
    before = _typing_errors(catalogue, wall_set, truth, library_trained, others)
    after = _typing_errors(catalogue, wall_set, truth, learned, others)
    assert before >= 3, "the planted products should fool the library-trained decision"
    assert after <= before // 3, (before, after)


def test_200_decisions_are_all_learned_from(installed_apart) -> None:  # timed by benchmarks.typing (10 s)
    catalogue, wall_set, _, library_trained = installed_apart
    rng = np.random.default_rng(0)
    labels = ["socket_1gang", "switch_1gang", NOT_AN_OBJECT]
    decided = [ReviewedPlace(f"W{rng.integers(1, 5)}", rng.uniform(0.1, 2.9), rng.uniform(0.1, 1.1),
                             labels[k % 3], "socket_1gang") for k in range(200)]
    learned = learn_from_reviews(library_trained, decided, {w.record.id: w for w in wall_set.images},
                                 catalogue.templates(PIXEL_M), pixel_size_m=PIXEL_M)
    assert learned.reviewed == 200


def test_too_few_reviews_keep_the_library_trained_classifier(installed_apart, tmp_path: Path) -> None:
    catalogue, wall_set, _, library_trained = installed_apart
    decided = [ReviewedPlace("W1", 0.5, 0.5, "socket_1gang", "socket_1gang")] * (MIN_REVIEWED - 1)
    with pytest.raises(TooFewReviews) as refused:
        learn_from_reviews(library_trained, decided, {w.record.id: w for w in wall_set.images},
                           catalogue.templates(PIXEL_M), pixel_size_m=PIXEL_M)
    assert str(refused.value) == (f"only {MIN_REVIEWED - 1} reviewed detections to learn from (at least "
                                  f"{MIN_REVIEWED} are needed): kept the library-trained classifier")


@pytest.mark.parametrize(("status", "final", "proposed", "label"), [
    ("confirmed", "socket", "socket", "socket"), ("confirmed", "switch", "socket", "switch"),
    ("proposed", "switch", "socket", "switch"), ("rejected", "socket", "socket", NOT_AN_OBJECT),
    ("proposed", "socket", "socket", None)])
def test_what_a_reviewed_element_teaches(status: str, final: str, proposed: str, label: str | None) -> None:
    assert reviewed_label(status, final, proposed) == label
