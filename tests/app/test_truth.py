"""Ground truth as review elements: onto the right wall by geometry, and back to the truth-file contract."""

from __future__ import annotations

from typing import Literal

import pytest

from app.truth import from_detections, truth_elements, truth_file
from pipeline.errors import AsisError
from pipeline.evaluate import TruthFile, TruthObject
from pipeline.models import Detection

WALLS: list[dict] = [
    {"id": "W1", "origin": [0, 0, 0], "u": [1, 0, 0], "v": [0, 0, 1], "normal": [0, 1, 0], "width": 6, "height": 2.7},
    {"id": "W2", "origin": [6, 0, 0], "u": [0, 1, 0], "v": [0, 0, 1], "normal": [-1, 0, 0], "width": 3,
     "height": 2.7},
]


def test_objects_go_to_the_wall_they_are_on_whatever_their_wall_id() -> None:
    truth = TruthFile(objects=[
        TruthObject(id="a", type="socket", center=(2.0, 0.01, 0.3), wall="W2"),  # a foreign segmentation's id
        TruthObject(id="b", type="switch", center=(5.99, 1.5, 1.05), size=(0.09, 0.09, 0.02)),
    ])
    a, b = truth_elements(truth, WALLS, {"socket": (0.086, 0.086)})
    assert (a.wall, a.u, a.v, a.width) == ("W1", 2.0, 0.3, 0.086)
    assert (b.wall, b.u, b.v, b.width) == ("W2", 1.5, 1.05, 0.09)
    assert {a.status, b.status} == {"confirmed"}


def test_round_trip_to_the_truth_file_contract() -> None:
    truth = TruthFile(objects=[TruthObject(id="a", type="socket", center=(2.0, 0.0, 0.3), size=(0.08, 0.08, 0.02))])
    elements = truth_elements(truth, WALLS, {})
    moved = elements[0].model_copy(update={"center": (2.5, 0.0, 0.4)})
    rejected = elements[0].model_copy(update={"id": "gone", "status": "rejected"})
    written = truth_file([moved, rejected], WALLS)
    assert [o.id for o in written.objects] == ["a"]
    assert written.objects[0].center == (2.5, 0.0, 0.4) and written.objects[0].normal == (0, 1, 0)
    assert TruthFile.model_validate_json(written.model_dump_json()) == written


def test_confirmed_detections_join_the_truth_once() -> None:
    def detection(ident: str, x: float, status: Literal["proposed", "confirmed"] = "confirmed") -> Detection:
        return Detection(id=ident, type="socket", wall="W1", center=(x, 0.0, 0.3), u=x, v=0.3, width=0.08,
                         height=0.08, score=0.7, alpha=0.5, source="depth", status=status)

    truth = truth_elements(TruthFile(objects=[TruthObject(id="a", type="socket", center=(1.0, 0.0, 0.3))]),
                           WALLS, {})
    detections = [detection("d1", 1.02), detection("d2", 3.0), detection("d3", 4.0, "proposed")]
    new = from_detections(detections, truth, {w["id"]: w for w in WALLS}, 0.05)
    assert [(d.id, d.score) for d in new] == [("t-d2", 1.0)]


def test_no_walls_is_a_clear_error() -> None:
    with pytest.raises(AsisError, match="no walls"):
        truth_elements(TruthFile(objects=[TruthObject(id="a", type="s", center=(0, 0, 0))]), [], {})
