"""Evaluation rules of DESIGN.md §3.8: same type, in-plane distance ≤ 50 mm, closest first."""

from __future__ import annotations

import pytest

from pipeline.evaluate import TruthFile, evaluate
from pipeline.models import Detection, DetectionsFile

WALL = {"id": "W1", "origin": [0, 0, 0], "u": [1, 0, 0], "v": [0, 0, 1], "normal": [0, -1, 0], "width": 5,
        "height": 3}


def _det(ident: str, kind: str, x: float, z: float, y: float = 0.0) -> Detection:
    return Detection(id=ident, type=kind, wall="W1", center=(x, y, z), u=x, v=z, width=0.08, height=0.08,
                     score=0.8, alpha=0.5, source="depth", rho_depth=0.8)


def test_matching_rules() -> None:
    truth = TruthFile.model_validate({"objects": [
        {"id": "a", "type": "socket", "center": [1.0, 0.0, 0.3]},
        {"id": "b", "type": "socket", "center": [2.0, 0.0, 0.3]},
        {"id": "c", "type": "switch", "center": [3.0, 0.0, 1.05]},
    ]})
    detections = DetectionsFile(walls=[WALL], detections=[
        _det("d1", "socket", 1.03, 0.29, y=0.02),   # 30 mm along, -10 mm up, 20 mm off the plane: in-plane 31.6 mm
        _det("d2", "socket", 1.01, 0.30),           # closer to a: it wins a, d1 is then a false positive
        _det("d3", "socket", 2.06, 0.30),           # 60 mm: too far
        _det("d4", "socket", 3.0, 1.05),            # wrong type at c
    ])
    result = evaluate(detections, truth)
    assert [(p.truth.id, p.detection.id) for p in result.pairs] == [("a", "d2")]
    assert result.pairs[0].d1_mm == pytest.approx(10.0) and result.pairs[0].d2_mm == pytest.approx(0.0, abs=1e-6)
    assert {d.id for d in result.false} == {"d1", "d3", "d4"}
    assert {t.id for t in result.missed} == {"b", "c"}
    overall = result.counts()
    assert (overall["tp"], overall["fp"], overall["fn"]) == (1, 3, 2)
    assert overall["recall"] == pytest.approx(1 / 3, abs=1e-3) and overall["precision"] == pytest.approx(0.25)


def test_in_plane_distance_ignores_the_normal() -> None:
    truth = TruthFile.model_validate({"objects": [{"id": "a", "type": "socket", "center": [1.0, 0.0, 0.3]}]})
    detections = DetectionsFile(walls=[WALL], detections=[_det("d", "socket", 1.0, 0.3, y=0.2)])
    assert len(evaluate(detections, truth).pairs) == 1


def test_unknown_truth_types_are_reported() -> None:
    truth = TruthFile.model_validate({"objects": [{"id": "a", "type": "smoke_detector", "center": [1, 0, 2]}]})
    result = evaluate(DetectionsFile(walls=[WALL], detections=[]), truth, known_types={"socket"})
    assert "smoke_detector" in result.warnings[0] and len(result.missed) == 1
