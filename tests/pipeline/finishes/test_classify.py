"""Finish classification recovers planted finish regions of a wall it was not trained on."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.evaluate_finishes import FinishEvaluation, predicted_image
from pipeline.finishes.classes import FINISHES
from pipeline.finishes.classify import classify_finishes
from pipeline.finishes.features import NAMES, cell_features, surface_pixels
from pipeline.finishes.model import FinishClassifier, fit_classifier, load_classifier, read_training
from pipeline.finishes.train import augment, labelled_cells
from pipeline.models import FinishParams
from tests.pipeline.finishes.planted import PIXEL_M, planted_wall


@pytest.fixture(scope="module")
def trained() -> FinishClassifier:
    """A forest taught on six planted walls of other looks (paints, wood tones, tints, pattern pitches) than the
    test's."""
    params, rng = FinishParams(), np.random.default_rng(0)
    features, labels = [], []
    for seed in (1, 2, 3, 4, 5, 6):
        image, classes = planted_wall(seed)
        found, known = labelled_cells(image, classes, np.zeros_like(image.valid), params)
        features += [found, *[augment(found, rng) for _ in range(3)]]
        labels += [known] * 4
    return fit_classifier(np.concatenate(features), np.concatenate(labels))


@pytest.mark.parametrize("seed", [10, 11])
def test_planted_regions_are_recovered_per_pixel(trained: FinishClassifier, seed: int) -> None:
    image, truth = planted_wall(seed)
    finish_map = classify_finishes(image, pixel_size_m=PIXEL_M, classifier=trained)
    evaluation = FinishEvaluation()
    evaluation.add(predicted_image(finish_map, truth.shape, FinishParams().cell_px), truth, image.valid)
    summary = evaluation.summary()
    assert summary["accuracy"] >= 0.9
    assert all(v["recall"] >= 0.6 for v in summary["per_finish"].values()), summary["per_finish"]
    assert len(finish_map.regions) <= 12, "regions, not a speckle of cells"
    assert {r.finish for r in finish_map.regions} == set(FINISHES)


def test_a_plain_wall_is_one_region(trained: FinishClassifier) -> None:
    image, truth = planted_wall(10)
    plaster = truth == FINISHES.index("plaster") + 1
    image.rgb[:] = np.median(image.rgb[plaster & image.valid], axis=0).astype(np.uint8)
    image.rgb[~image.valid] = 0
    calm = np.random.default_rng(1).normal(0, 1, image.depth_mm.shape).astype(np.float32)
    image.depth_mm[:] = np.where(image.valid, calm, np.nan)  # no noisy glazed band left either
    finish_map = classify_finishes(image, pixel_size_m=PIXEL_M, classifier=trained)
    assert [r.finish for r in finish_map.regions] == ["plaster"]


def test_nothing_seen_gives_no_region(trained: FinishClassifier) -> None:
    image, _ = planted_wall(10)
    image.valid[:] = False
    image.visible[:] = False
    finish_map = classify_finishes(image, pixel_size_m=PIXEL_M, classifier=trained)
    assert finish_map.regions == () and not finish_map.labels.any()


def test_cell_features_ignore_pixels_not_seen() -> None:
    image, _ = planted_wall(10)
    surface = surface_pixels(image.valid, image.visible, image.depth_mm)
    before, count = cell_features(image.rgb, surface, image.depth_mm)
    scribbled = image.rgb.copy()
    scribbled[~surface] = np.random.default_rng(0).integers(0, 255, (int((~surface).sum()), 3))
    after, _ = cell_features(scribbled, surface, image.depth_mm)
    assert before.shape[-1] == len(NAMES) and count.max() == 16
    np.testing.assert_allclose(after, before, atol=1e-5)


def test_the_stored_training_cells_fit_this_code() -> None:
    features, labels = read_training(__import__("pipeline.finishes.model", fromlist=["x"]).TRAINING_FILE)
    assert features.shape[1] == len(NAMES)
    assert set(np.unique(labels).tolist()) == set(range(len(FINISHES)))
    assert load_classifier().classes == FINISHES
