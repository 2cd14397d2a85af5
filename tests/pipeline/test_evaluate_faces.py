"""Face evaluation: tolerances, one-to-one storey and room mapping, spurious and missed faces."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.evaluate_faces import evaluate_faces


def _face(face_id: str, origin, normal, width: float, *, storey="S1", room="R1", height=2.6, thickness=None) -> dict:
    normal = np.asarray(normal, float)
    u = np.cross([0.0, 0.0, 1.0], normal)
    return {"id": face_id, "origin": list(map(float, origin)), "u": list(u), "v": [0.0, 0.0, 1.0],
            "normal": list(normal), "width": width, "height": height, "storey": storey, "room": room,
            "thickness": thickness}


def _turned(face: dict, degrees: float) -> dict:
    a = np.deg2rad(degrees)
    rotation = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    return {**face, "u": list(rotation @ face["u"]), "normal": list(rotation @ face["normal"])}


TRUTH = [
    _face("T1", (4, 0, 0), (0, 1, 0), 4.0, room="A"),
    _face("T2", (4, 3, 0), (-1, 0, 0), 3.0, room="A", thickness=0.12),
    _face("T3", (4.12, 0, 0), (1, 0, 0), 3.0, room="B", thickness=0.12),
    _face("T4", (0, 0, 3.0), (1, 0, 0), 3.0, storey="S2", room="C"),
    _face("T5", (1, 0, 3.0), (0, 1, 0), 0.6, storey="S2", room="C"),  # narrow: need not be found
]


def test_a_faithful_segmentation_with_other_ids_is_all_right() -> None:
    found = [{**f, "id": f"W{k}", "storey": {"S1": "L0", "S2": "L1"}[f["storey"]], "room": "x" + f["room"]}
             for k, f in enumerate(TRUTH[:4])]
    summary = evaluate_faces(found, TRUTH).summary()
    assert summary["required"] == 4 and summary["with_storey_and_room"] == 4 and summary["spurious"] == 0
    assert summary["missed"] == [] and summary["recall"] == 1.0


def test_each_tolerance_is_judged() -> None:
    shifted = {**TRUTH[0], "origin": [4.0, 0.008, 0.0]}  # 8 mm off the plane
    turned = _turned(TRUTH[1], 0.8)  # 0.8° off
    short = {**TRUTH[2], "width": 2.95}  # right end 5 cm short
    found = [shifted, turned, short, TRUTH[3]]
    evaluation = evaluate_faces(found, TRUTH)
    summary = evaluation.summary()
    assert summary["outside_tolerance"] == ["T1", "T2", "T3"] and summary["found_within_tolerance"] == 1
    errors = {m.truth["id"]: m for m in evaluation.matches}
    assert errors["T1"].plane_mm == pytest.approx(8.0, abs=0.01)
    assert errors["T2"].angle_deg == pytest.approx(0.8, abs=0.01)
    assert errors["T3"].extent_mm == pytest.approx(50.0, abs=0.1)


def test_two_truth_rooms_merged_into_one_room_count_one_of_them_wrong() -> None:
    found = [{**f, "room": "merged" if f["room"] in ("A", "B") else f["room"]} for f in TRUTH[:4]]
    summary = evaluate_faces(found, TRUTH).summary()
    assert summary["wrong_place"] == ["T3"] and summary["with_storey_and_room"] == 3


def test_furniture_faces_are_spurious_and_unseen_faces_missed() -> None:
    cabinet = _face("W9", (2.0, 0.5, 0.0), (0, 1, 0), 1.2, height=1.1)  # 0.5 m in front of T1
    summary = evaluate_faces([TRUTH[0], TRUTH[1], cabinet], TRUTH).summary()
    assert summary["spurious"] == 1 and summary["missed"] == ["T3", "T4"]


def test_partition_thickness_error() -> None:
    found = [{**TRUTH[1], "thickness": 0.125}, {**TRUTH[2], "thickness": 0.118}]
    assert evaluate_faces(found, TRUTH).summary()["median_thickness_error_mm"] == pytest.approx(3.5)


def test_the_same_plane_on_another_storey_is_not_a_match() -> None:
    upper = {**TRUTH[0], "id": "T9", "origin": [4.0, 0.0, 3.0], "storey": "S2", "room": "C"}
    evaluation = evaluate_faces([upper], [TRUTH[0], upper])
    assert [(m.truth["id"], m.found["id"]) for m in evaluation.matches] == [("T9", "T9")]
