"""Free-standing evaluation: box errors over the box's symmetries, recall of objects over 20 cm, false ones."""

from __future__ import annotations

import pytest

from pipeline.evaluate import TruthFile, TruthObject, evaluate
from pipeline.evaluate_freestanding import box_error, evaluate_free_standing
from pipeline.models import Detection, DetectionsFile, OrientedBox

TRUE = OrientedBox(center=(1.0, 1.0, 0.45), size=(0.5, 0.4, 0.9), yaw_deg=10.0)


def test_a_box_turned_by_90_degrees_with_its_sizes_swapped_is_the_same_box() -> None:
    same = box_error(OrientedBox(center=(1.01, 1.0, 0.45), size=(0.4, 0.5, 0.9), yaw_deg=-80.0), TRUE)
    assert same.centre_m == pytest.approx(0.01) and same.size_m == pytest.approx(0.0, abs=1e-9)
    assert same.yaw_deg == pytest.approx(0.0, abs=1e-9) and same.within()
    turned = box_error(OrientedBox(center=(1.0, 1.0, 0.45), size=(0.5, 0.4, 0.9), yaw_deg=-172.0), TRUE)
    assert turned.yaw_deg == pytest.approx(2.0) and turned.within()
    off = box_error(OrientedBox(center=(1.0, 1.0, 0.45), size=(0.5, 0.4, 0.9), yaw_deg=17.0), TRUE)
    assert off.yaw_deg == pytest.approx(7.0) and not off.within()
    assert box_error(OrientedBox(center=(1.0, 1.0, 0.45), size=(0.5, 0.4, 0.9), yaw_deg=50.0), TRUE,
                     judge_yaw=False).yaw_deg is None


def _detection(ident: str, kind: str, box: OrientedBox) -> Detection:
    return Detection(id=ident, type=kind, wall=None, center=box.center, u=0, v=0, width=box.size[0],
                     height=box.size[2], score=0.9, alpha=0, source="depth", box=box)


def test_recall_false_positives_and_wall_metrics_kept_apart() -> None:
    small = OrientedBox(center=(3.0, 1.0, 0.05), size=(0.15, 0.1, 0.1), yaw_deg=0.0)
    far = OrientedBox(center=(5.0, 1.0, 0.3), size=(0.4, 0.4, 0.6), yaw_deg=0.0)
    truth = TruthFile(objects=[
        TruthObject(id="t1", type="cabinet", center=TRUE.center, box=TRUE),
        TruthObject(id="t2", type="bin", center=far.center, box=far),
        TruthObject(id="t3", type="box", center=small.center, box=small),
        TruthObject(id="t4", type="socket", center=(0.0, 0.0, 0.3), wall="W1")])
    found = DetectionsFile(walls=[], detections=[
        _detection("d1", "cabinet", TRUE), _detection("d2", "cabinet", far.model_copy(update={"center": (7, 1, 0.3)})),
        _detection("d3", "box", small)])
    summary = evaluate_free_standing(found, truth).summary()
    assert (summary["truth"], summary["found"], summary["false_positives"]) == (2, 1, 1)  # the 15 cm box: neither
    assert [m["truth"] for m in summary["missed"]] == ["t2"] and summary["within_tolerance"] == 1.0
    walls = evaluate(found, truth).summary()["overall"]
    assert (walls["tp"], walls["fp"], walls["fn"]) == (0, 0, 1), "free-standing ones are not wall detections"


def test_asis_evaluate_reports_free_standing_objects_apart(tmp_path, capsys) -> None:
    import json

    from app.cli import main

    truth = TruthFile(objects=[TruthObject(id="t1", type="cabinet", center=TRUE.center, wall=None, box=TRUE)])
    (tmp_path / "truth.json").write_text(truth.model_dump_json())
    found = DetectionsFile(walls=[], detections=[_detection("d1", "cabinet", TRUE)])
    (tmp_path / "detections.json").write_text(found.model_dump_json())
    assert main(["evaluate", str(tmp_path / "detections.json"), "--truth", str(tmp_path / "truth.json")]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["free_standing"]["found"] == 1 and summary["free_standing"]["within_tolerance"] == 1.0
    assert summary["overall"]["tp"] == 0 and summary["overall"]["fn"] == 0
