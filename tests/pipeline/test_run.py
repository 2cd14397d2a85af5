"""Detection end to end on the example building: the accuracy the detection issue asks for."""

from __future__ import annotations

import json

import numpy as np
import pytest

from examples.building.layout import make_layout
from examples.building.write import truth_objects, truth_walls
from pipeline.evaluate import TruthFile, evaluate
from pipeline.library import load_library
from pipeline.models import DetectParams
from pipeline.run import detect
from pipeline.survey import project_walls

_EXAMPLE_SEED = 3
"""The seed of the session's `small_example` (tests/conftest.py)."""


@pytest.fixture(scope="module")
def example_run(small_example):
    wall_set, _ = project_walls(small_example)
    library = load_library(small_example.library_folder)
    run = detect(wall_set, library)
    return run, run.document(DetectParams(), library)


def _generated_truth(project) -> TruthFile:
    """The truth of the example as the generator makes it, not as the project's `truth.json` now says.

    `truth.json` belongs to the session-wide example that other tests review and edit; the layout's walls,
    which nothing edits, prove it is the layout of `_EXAMPLE_SEED`.
    """
    layout = make_layout(_EXAMPLE_SEED)
    written = json.loads((project.folder / "truth_walls.json").read_text())
    assert written == truth_walls(layout, np.zeros(3)), "the session example is not the corridor of seed 3"
    return TruthFile.model_validate(truth_objects(layout, np.zeros(3)))


def test_recall_precision_and_error_on_the_example(small_example, example_run) -> None:
    _, document = example_run
    truth = _generated_truth(small_example)
    result = evaluate(document, truth)
    overall = result.summary()["overall"]
    print(overall)
    assert overall["recall"] >= 0.9 and overall["precision"] >= 0.9
    assert overall["median_error_mm"] <= 10.0


def test_detections_follow_the_contract(example_run) -> None:
    _, document = example_run
    raw = json.loads(document.model_dump_json())
    walls = {w["id"]: w for w in raw["walls"]}
    fields = {"id", "type", "wall", "center", "u", "v", "width", "height", "score", "rho_depth", "rho_colour",
              "alpha", "source", "status"}
    wave_two = {"storey", "room", "alternatives", "depth", "colour"}  # optional (DESIGN.md §4.4): null for a
    # single room's walls; depth and colour are measured for unknown objects only
    for det in raw["detections"]:
        assert fields <= set(det) <= fields | wave_two
        assert det["status"] == "proposed" and det["source"] in ("depth", "colour", "both")
        wall = walls[det["wall"]]
        expected = np.add(wall["origin"], np.multiply(det["u"], wall["u"])) + np.multiply(det["v"], wall["v"])
        np.testing.assert_allclose(det["center"], expected, atol=1e-4)
        assert (det["rho_depth"] is not None) == (det["source"] in ("depth", "both"))
        assert (det["rho_colour"] is not None) == (det["source"] in ("colour", "both"))
    assert len({d["id"] for d in raw["detections"]}) == len(raw["detections"])


def test_look_alike_detections_carry_their_runner_up_and_probabilities(example_run) -> None:
    """Sockets and switches of one 86 mm outline name each other as alternatives; signs have none."""
    run, _ = example_run
    plates = {"socket_1gang", "switch_1gang", "switch_3gang"}
    for det in run.detections:
        assert 0.0 <= det.score <= 1.0 and all(0.0 <= a.score <= 1.0 for a in det.alternatives)
        if det.type in plates:
            assert det.alternatives and {a.type for a in det.alternatives} <= plates - {det.type}
        if det.type.endswith("_sign"):
            assert det.alternatives == []
    assert any(det.type in plates for det in run.detections)


def test_detection_is_deterministic(small_example, example_run) -> None:
    run, _ = example_run
    again = detect(project_walls(small_example)[0], load_library(small_example.library_folder))
    assert [d.model_dump() for d in again.detections] == [d.model_dump() for d in run.detections]


def test_walls_option_limits_and_reports_unknown_walls(small_example) -> None:
    wall_set, _ = project_walls(small_example)
    run = detect(wall_set, load_library(small_example.library_folder), walls=["W1", "W9"])
    assert {d.wall for d in run.detections} <= {"W1"} and run.skipped == {"W9": "no such wall"}
