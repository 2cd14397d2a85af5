"""Unknown objects are measured on their own: the library's figures do not change with them, and unknown
proposals are scored for recall, box size and where a library object is."""

from __future__ import annotations

import pytest

from pipeline.evaluate import TruthFile, evaluate
from pipeline.evaluate_unknowns import evaluate_unknowns
from pipeline.models import UNKNOWN, Detection, DetectionsFile

WALL = {"id": "W1", "origin": [0, 0, 0], "u": [1, 0, 0], "v": [0, 0, 1], "normal": [0, -1, 0], "width": 5,
        "height": 3}


def _det(ident: str, kind: str, x: float, z: float, size: tuple[float, float, float] = (0.08, 0.08, 0.01)
         ) -> Detection:
    return Detection(id=ident, type=kind, wall="W1", center=(x, 0.0, z), u=x, v=z, width=size[0], height=size[1],
                     depth=size[2] if kind == UNKNOWN else None, score=0.8, alpha=0.5, source="depth")


TRUTH = TruthFile.model_validate({"objects": [
    {"id": "s", "type": "socket", "center": [1.0, 0.0, 0.3]},
    {"id": "board", "type": UNKNOWN, "center": [3.0, 0.0, 1.5], "size": [1.2, 0.9, 0.015]},
    {"id": "stat", "type": UNKNOWN, "center": [4.5, 0.0, 1.5], "size": [0.085, 0.085, 0.025]},
]})


def test_unknowns_leave_the_library_figures_alone() -> None:
    detections = DetectionsFile(walls=[WALL], detections=[_det("d1", "socket", 1.0, 0.3),
                                                          _det("u1", UNKNOWN, 3.1, 1.5, (1.19, 0.9, 0.016))])
    result = evaluate(detections, TRUTH)
    assert (result.counts()["tp"], result.counts()["fp"], result.counts()["fn"]) == (1, 0, 0)


def test_unknowns_are_matched_and_measured() -> None:
    detections = DetectionsFile(walls=[WALL], detections=[
        _det("d1", "socket", 1.0, 0.3),
        _det("u1", UNKNOWN, 3.1, 1.5, (1.19, 0.894, 0.016)),  # 10 cm off the board's centre: still the board
        _det("u2", UNKNOWN, 1.02, 0.31, (0.1, 0.1, 0.012)),  # where the socket is
        _det("u3", UNKNOWN, 2.0, 2.5, (0.2, 0.1, 0.05)),  # on nothing
    ])
    result = evaluate_unknowns(detections, TRUTH)
    assert [(p.truth.id, p.detection.id) for p in result.pairs] == [("board", "u1")]
    assert result.pairs[0].box_error_mm == pytest.approx(10.0)
    assert [t.id for t in result.missed] == ["stat"]
    assert [d.id for d in result.on_library] == ["u2"] and [d.id for d in result.extra] == ["u3"]
    summary = result.summary()
    assert (summary["recall"], summary["median_box_error_mm"], summary["on_library"]) == (0.5, 10.0, 1)
    assert summary["on_missed_library"] == 0  # d1 found the socket


def test_an_unknown_where_the_library_missed_its_object_is_counted_apart() -> None:
    """The target is no unknown where a library object was found; where the library missed one, an unknown is
    the fallback a reviewer relabels, counted on its own (neither on a found object nor on nothing)."""
    on_socket = _det("u2", UNKNOWN, 1.02, 0.31, (0.1, 0.1, 0.012))
    missed = evaluate_unknowns(DetectionsFile(walls=[WALL], detections=[on_socket]), TRUTH)
    assert (missed.on_library, [d.id for d in missed.on_missed_library], missed.extra) == ([], ["u2"], [])
    assert (missed.summary()["on_library"], missed.summary()["on_missed_library"]) == (0, 1)
    wrong_type = _det("d1", "switch", 1.0, 0.3)  # found, though typed wrong: the library claimed the place
    found = evaluate_unknowns(DetectionsFile(walls=[WALL], detections=[wrong_type, on_socket]), TRUTH)
    assert ([d.id for d in found.on_library], found.on_missed_library) == (["u2"], [])


def test_a_turned_object_is_scored_for_its_turn() -> None:
    truth = TruthFile.model_validate({"objects": [
        {"id": "box", "type": UNKNOWN, "center": [2.0, 0.0, 1.5], "size": [0.2, 0.13, 0.06], "roll_deg": 20.0},
        {"id": "stat", "type": UNKNOWN, "center": [4.5, 0.0, 1.5], "size": [0.085, 0.085, 0.025]}]})
    turned = _det("u1", UNKNOWN, 2.0, 1.5, (0.2, 0.13, 0.06)).model_copy(update={"roll_deg": 18.5})
    level = _det("u2", UNKNOWN, 4.5, 1.5, (0.085, 0.085, 0.025))
    pairs = {p.truth.id: p for p in evaluate_unknowns(DetectionsFile(walls=[WALL], detections=[turned, level]),
                                                      truth).pairs}
    assert pairs["box"].roll_error_deg == pytest.approx(-1.5) and pairs["stat"].roll_error_deg == 0.0
