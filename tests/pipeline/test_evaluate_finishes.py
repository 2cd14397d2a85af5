"""Finish evaluation: the truth drawn into a found face's grid where the face really is, pixels counted right."""

from __future__ import annotations

import numpy as np

from pipeline.evaluate_finishes import FinishEvaluation, record_image, truth_finish_image
from pipeline.finishes.classes import FINISHES
from pipeline.finishes.record import FinishRegionRecord, WallFinishes
from pipeline.models import TruthFace, TruthFinishRegion

PIXEL = 0.005


def _face() -> TruthFace:
    return TruthFace(id="F1", wall="A", storey="S", room="R", origin=(0.0, 0.0, 0.0), u=(1.0, 0.0, 0.0),
                     normal=(0.0, -1.0, 0.0), width=2.0, height=1.0, thickness=0.1,
                     finishes=[TruthFinishRegion(finish="plaster", u0=0, v0=0, u1=2, v1=1),
                               TruthFinishRegion(finish="wood", u0=0, v0=0, u1=2, v1=0.4)],
                     covered=[(1.0, 0.5, 1.1, 0.6)])


def test_truth_is_drawn_where_a_shifted_face_sees_it() -> None:
    found = {"id": "W1", "origin": [0.1, 0.0, 0.0], "u": [1.0, 0.0, 0.0], "normal": [0.0, -1.0, 0.0]}
    classes, covered = truth_finish_image(found, _face(), (200, 400), PIXEL)
    wood, plaster = FINISHES.index("wood") + 1, FINISHES.index("plaster") + 1
    rows = 200 - 1 - np.arange(200)  # row r centres at v = (199 - r + 0.5) · pixel
    assert (classes[rows[(np.arange(200) + 0.5) * PIXEL < 0.4], 10] == wood).all()
    assert classes[20, 10] == plaster
    assert (classes[:, 380:] == 0).all(), "beyond the truth face's end (found face starts 10 cm in)"
    v = (199 - 90 + 0.5) * PIXEL  # 0.5475 m, inside the covered box at u 1.0–1.1 (found u 0.9–1.0)
    assert covered[90, 185] and not covered[90, 160] and v > 0.5


def test_confusion_counts_pixels_and_misses() -> None:
    truth = np.array([[1, 1, 2, 2], [1, 1, 2, 0]], np.uint8)
    given = np.array([[1, 2, 2, 0], [1, 1, 2, 1]], np.uint8)
    counted = np.ones_like(truth, bool)
    counted[1, 0] = False
    evaluation = FinishEvaluation()
    evaluation.add(given, truth, counted)
    summary = evaluation.summary()
    assert summary["pixels"] == 6 and summary["accuracy"] == round(4 / 6, 4)
    assert summary["per_finish"]["plaster"]["recall"] == round(2 / 3, 4)
    assert summary["per_finish"]["tiles"]["recall"] == round(2 / 3, 4) and summary["confusion"][1][-1] == 1
    assert summary["per_finish"]["glass"]["recall"] is None


def test_record_rectangles_are_drawn_at_their_pixels() -> None:
    finishes = WallFinishes(wall="W1", cell_size_m=0.02, regions=[
        FinishRegionRecord(id=1, finish="tiles", confidence=0.9, area_m2=0.1, rects=[(0.0, 0.0, 0.5, 0.2)])])
    image = record_image(finishes, (100, 200), PIXEL)
    assert (image[60:, :100] == FINISHES.index("tiles") + 1).all() and not image[:60].any() and not image[:, 100:].any()


def test_a_floor_is_judged_against_the_house_it_covers_among_those_at_its_height() -> None:
    """A terrace: both houses' ground floors at 0 m, side by side; each floor record's image pairs with the house
    whose floor regions it covers, not with the first house at that height."""
    from pipeline.evaluate_finishes import storey_rooms
    from pipeline.models import BuildingTruth, TruthFinish, TruthFloorRegion, TruthRoom, TruthStorey

    def house(k: int, x0: float) -> tuple[list[TruthStorey], list[TruthRoom]]:
        storeys = [TruthStorey(id=f"H{k}-S1", name="Ground floor", floor_z=0.0, ceiling_z=2.7),
                   TruthStorey(id=f"H{k}-S2", name="First floor", floor_z=3.0, ceiling_z=5.6)]
        rooms = [TruthRoom(id=f"H{k}-{s.id[-2:]}-R1", storey=s.id, name="Office 1", kind="office",
                           polygon=[(x0, 0.0), (x0 + 8.0, 0.0), (x0 + 8.0, 6.0)],
                           finish=TruthFinish(paint=(200, 200, 200)),
                           floor=[TruthFloorRegion(finish="parquet", x0=x0, y0=0.0, x1=x0 + 8.0, y1=6.0)])
                 for s in storeys]
        return storeys, rooms

    (s1, r1), (s2, r2) = house(1, 0.0), house(2, 12.0)
    truth = BuildingTruth(storeys=s1 + s2, rooms=r1 + r2, faces=[], walls=[])
    assert [r.id for r in storey_rooms(truth, 0.02, (11.5, -0.5, 20.5, 6.5))] == ["H2-S1-R1"]
    assert [r.id for r in storey_rooms(truth, 0.02, (-0.5, -0.5, 8.5, 6.5))] == ["H1-S1-R1"]
    assert [r.id for r in storey_rooms(truth, 2.98, (11.5, -0.5, 20.5, 6.5))] == ["H2-S2-R1"]
    assert storey_rooms(truth, 1.5, (11.5, -0.5, 20.5, 6.5)) == [], "no storey at that height"
