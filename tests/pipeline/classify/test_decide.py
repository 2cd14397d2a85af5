"""The type decision: look-alikes of one outline told apart by their relief, runner-up kept, score calibrated."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.classify.decide import decide_type
from pipeline.classify.features import FEATURES, Cues
from pipeline.classify.model import fit_calibration, fit_one_weight, load_model
from pipeline.consensus import Instance
from pipeline.library import Template
from pipeline.models import DetectParams, LibraryEntry


def _plate(name: str, protrusion_mm: float) -> Template:
    """An 85 mm square plate at 5 mm/px with a 1-pixel bevel: the same outline whatever `protrusion_mm`."""
    depth = np.full((17, 17), protrusion_mm, np.float32)
    depth[[0, -1], :] = depth[:, [0, -1]] = 0.6 * protrusion_mm
    entry = LibraryEntry(name=name, size_mm=(85.0, 85.0, protrusion_mm))
    return Template(entry, None, depth, depth_is_box=False)


def _wall_with(template: Template, seed: int) -> tuple[np.ndarray, np.ndarray, tuple[float, float]]:
    """A 1 mm-noisy wall with `template`'s relief planted at a known place; (relief, depth, centre)."""
    rng = np.random.default_rng(seed)
    depth = rng.normal(0.0, 1.0, (80, 120)).astype(np.float32)
    depth[30:47, 50:67] += template.depth_mm
    return np.clip(depth, 0, None), depth, (58.5, 38.5)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_plates_of_one_outline_three_mm_apart_are_told_apart(seed: int) -> None:
    socket, switch = _plate("socket", 9.0), _plate("switch", 12.0)
    for planted, proposed in ((socket, "switch"), (switch, "socket")):
        relief, depth, centre = _wall_with(planted, seed)
        instance = Instance(proposed, centre, (50, 30, 67, 47), 0.97, None, 0.5)  # depth alone said the other
        decision = decide_type(instance, relief, depth, np.zeros((80, 120, 3), np.uint8), [socket, switch],
                               load_model(), DetectParams())
        assert decision.type == planted.name
        assert [kind for kind, _ in decision.alternatives] == [proposed]
        assert 0.0 <= decision.alternatives[0][1] < decision.score <= 1.0


def test_a_type_without_look_alikes_has_no_alternatives() -> None:
    socket = _plate("socket", 9.0)
    relief, depth, centre = _wall_with(socket, 0)
    instance = Instance("socket", centre, (50, 30, 67, 47), 0.97, None, 0.5)
    decision = decide_type(instance, relief, depth, np.zeros((80, 120, 3), np.uint8), [socket], load_model(),
                           DetectParams())
    assert decision.type == "socket" and decision.alternatives == []


def test_the_stored_calibration_maps_scores_monotonically_into_probabilities() -> None:
    mapped = load_model().calibrated(np.linspace(0.0, 1.0, 201))
    assert np.all(np.diff(mapped) >= 0) and mapped.min() >= 0.0 and mapped.max() <= 1.0
    assert mapped[-1] > mapped[0]


def test_calibration_follows_the_share_of_right_detections() -> None:
    rng = np.random.default_rng(0)
    raw = rng.uniform(0, 1, 4000)
    right = rng.uniform(0, 1, 4000) < raw**2  # a raw score that is overconfident below 1
    x, y = fit_calibration(raw, right)
    mapped = np.interp([0.3, 0.5, 0.9], x, y)
    np.testing.assert_allclose(mapped, [0.09, 0.25, 0.81], atol=0.08)
    assert np.all(np.diff(y) >= 0)


@pytest.mark.parametrize("seed", [0, 1])
def test_a_plate_no_type_fits_gets_a_low_score(seed: int) -> None:
    """A plate 4 mm prouder than the prouder of two look-alikes: the softmax still prefers it, the score must not."""
    socket, switch = _plate("socket", 9.0), _plate("switch", 12.0)
    instance = Instance("switch", (58.5, 38.5), (50, 30, 67, 47), 0.97, None, 0.5)
    scores = {}
    for planted in (switch, _plate("thermostat", 16.0)):
        relief, depth, _ = _wall_with(planted, seed)
        decision = decide_type(instance, relief, depth, np.zeros((80, 120, 3), np.uint8), [socket, switch],
                               load_model(), DetectParams())
        assert decision.type == "switch"
        scores[planted.name] = decision.score
    assert scores["thermostat"] < 0.2 and scores["switch"] > 0.5, scores


def test_a_plate_whose_face_no_type_draws_gets_a_low_score() -> None:
    """The level agrees, but the face has a 6 mm recess neither look-alike has."""
    socket, switch = _plate("socket", 9.0), _plate("switch", 12.0)
    recessed = _plate("recessed", 12.5)
    recessed.depth_mm[5:12, 5:12] = 6.5
    instance = Instance("switch", (58.5, 38.5), (50, 30, 67, 47), 0.97, None, 0.5)
    scores = []
    for planted in (_plate("plain", 12.5), recessed):
        relief, depth, _ = _wall_with(planted, 0)
        scores.append(decide_type(instance, relief, depth, np.zeros((80, 120, 3), np.uint8), [socket, switch],
                                  load_model(), DetectParams()).score)
    assert scores[1] < 0.3 * scores[0] and scores[0] > 0.5, scores


def test_a_single_type_whose_level_is_off_gets_a_low_score() -> None:
    """No look-alike to compare with: the level alone says the plate is not as drawn."""
    socket = _plate("socket", 9.0)
    instance = Instance("socket", (58.5, 38.5), (50, 30, 67, 47), 0.97, None, 0.5)
    scores = []
    for planted in (socket, _plate("higher", 13.0)):
        relief, depth, _ = _wall_with(planted, 0)
        scores.append(decide_type(instance, relief, depth, np.zeros((80, 120, 3), np.uint8), [socket], load_model(),
                                  DetectParams()).score)
    assert scores[1] < 0.2 and scores[0] > 0.5, scores


def _pairs(agreeing: float, rng: np.random.Generator) -> list[tuple[list[Cues], int]]:
    """Look-alike pairs whose pattern cue leans right; a points cue that agrees with the truth at `agreeing` of
    them (else the opposite), right type first."""
    samples = []
    for _ in range(200):
        lean = float(rng.normal(0.02, 0.03))
        vote = 2.0 if rng.random() < agreeing else -2.0
        right = Cues("a", (0.0, 0.0), 0.99, 0.0, 0.1, 1.0, pattern=lean, points_log_l=vote)
        wrong = Cues("b", (0.0, 0.0), 0.99, 0.0, 0.1, 1.0, pattern=-lean, points_log_l=-vote)
        samples.append(([right, wrong], 0))
    return samples


def test_one_weight_is_fitted_alone_and_never_against_its_evidence() -> None:
    weights = load_model().weights
    index = FEATURES.index("points_log_l")
    trusted = fit_one_weight(_pairs(0.95, np.random.default_rng(0)), weights, index)
    contrary = fit_one_weight(_pairs(0.2, np.random.default_rng(0)), weights, index)
    assert trusted[index] > 0.5 and contrary[index] == 0.0
    kept = [k for k in range(len(weights)) if k != index]
    assert [trusted[k] for k in kept] == [weights[k] for k in kept]
