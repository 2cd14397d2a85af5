"""Finishes as part of detection: a finish map per wall, timed, in the detections file and back."""

from __future__ import annotations

from pipeline.library import load_library
from pipeline.models import DetectionsFile, DetectParams, FinishParams
from pipeline.run import detect, detect_wall
from pipeline.wallimages import WallSet
from tests.pipeline.finishes.planted import planted_wall


def test_detection_classifies_finishes_when_asked() -> None:
    image, _ = planted_wall(10)
    library = load_library()
    outcome = detect_wall(image, library=library, params=DetectParams(), finishes=FinishParams())
    assert outcome.finish is not None and outcome.finish.regions and "finishes" in outcome.seconds
    plain = detect_wall(image, library=library, params=DetectParams())
    assert plain.finish is None and "finishes" not in plain.seconds
    assert [d.id for d in plain.detections] == [d.id for d in outcome.detections]


def test_the_detections_file_carries_each_walls_regions() -> None:
    image, _ = planted_wall(10)
    library = load_library()
    run = detect(WallSet([image], 0.0, 2.5), library, finishes=FinishParams())
    document = DetectionsFile.model_validate_json(run.document(DetectParams(), library).model_dump_json())
    assert [f.wall for f in document.finishes] == ["W1"]
    regions = document.finishes[0].regions
    assert regions and all(r.rects for r in regions)
    area = sum((u1 - u0) * (v1 - v0) for r in regions for u0, v0, u1, v1 in r.rects)
    assert 0.9 * 4.0 * 2.5 <= area <= 4.0 * 2.5 + 1e-6
    assert not detect(WallSet([image], 0.0, 2.5), library).document(DetectParams(), library).finishes
