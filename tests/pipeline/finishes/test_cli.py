"""`asis detect PROJECT` classifies and reports finishes and caches them; `asis evaluate` scores them."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from app.cli import main
from pipeline.finishes.cache import load_finish_map
from pipeline.finishes.record import FinishRegionRecord, FloorFinishes
from pipeline.models import (
    BuildingTruth,
    DetectionsFile,
    OrthoParams,
    TruthFace,
    TruthFinish,
    TruthFinishRegion,
    TruthFloorRegion,
    TruthRoom,
    TruthStorey,
    TruthWallBody,
    WallParams,
)
from pipeline.wallcache import cache_folder, save_wall_set
from pipeline.wallimages import WallSet
from tests.app.conftest import tiny_project
from tests.pipeline.finishes.planted import HEIGHT_M, LAYOUT, WIDTH_M, planted_wall


def _walls_truth() -> BuildingTruth:
    regions = [TruthFinishRegion(finish=finish, u0=u0, v0=v0, u1=u1, v1=v1) for finish, (u0, v0, u1, v1) in LAYOUT]
    face = TruthFace(id="F1", wall="A", storey="S", room="R", origin=(0.0, 0.0, 0.0), u=(1.0, 0.0, 0.0),
                     normal=(0.0, -1.0, 0.0), width=WIDTH_M, height=HEIGHT_M, thickness=0.1, finishes=regions)
    room = TruthRoom(id="R", storey="S", name="Office", kind="office", polygon=[(0, 0), (4, 0), (4, -4)],
                     finish=TruthFinish(paint=(230, 230, 230)))
    return BuildingTruth(storeys=[TruthStorey(id="S", name="Ground", floor_z=0.0, ceiling_z=2.5)], rooms=[room],
                         faces=[face], walls=[TruthWallBody(id="A", storey="S", faces=["F1"], thickness=0.1)])


def test_detect_reports_and_caches_finishes_and_evaluate_scores_them(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    project = tiny_project(tmp_path)
    image, _ = planted_wall(10)
    cache = cache_folder(project)
    save_wall_set(cache, WallSet([image], 0.0, 2.5), WallParams(), OrthoParams())
    assert main(["detect", str(project.folder)]) == 0
    captured = capsys.readouterr()
    printed = captured.out
    assert "W1: " in printed and "; finishes " in printed and "%" in printed
    # the random scan has (almost) no point within 3 cm of the floor under the planted wall: a warning, no floor
    assert "warning: S1: no point on its floor at 0.00 m; no floor finishes" in captured.err
    document = json.loads((project.folder / "detections.json").read_text())
    assert document["floors"] == []
    assert document["finishes"][0]["wall"] == "W1" and document["finishes"][0]["regions"]
    cached = load_finish_map(cache, "W1")
    assert cached is not None and len(cached.regions) == len(document["finishes"][0]["regions"])
    (tmp_path / "truth.json").write_text('{"objects": []}')
    (tmp_path / "walls_truth.json").write_text(_walls_truth().model_dump_json())
    assert main(["evaluate", str(project.folder / "detections.json"), "--truth", str(tmp_path / "truth.json")]) == 0
    metrics = json.loads(capsys.readouterr().out)
    assert metrics["finishes"]["accuracy"] > 0.5 and metrics["finishes"]["walls"] == 1
    assert set(metrics["finishes"]["per_finish"]) == {finish for finish, _ in LAYOUT}
    assert "floors" not in metrics  # a truth without floor finishes: nothing to score floors on
    assert main(["detect", str(project.folder), "--no-finishes", "--out", str(tmp_path / "bare.json")]) == 0
    assert json.loads((tmp_path / "bare.json").read_text())["finishes"] == []
    assert main(["evaluate", str(tmp_path / "bare.json"), "--truth", str(tmp_path / "truth.json"),
                 "--walls-truth", str(tmp_path / "missing.json")]) == 2


def _floor_truth() -> BuildingTruth:
    """One 3 × 2 m room at (10, 20) m, floor height 5 m: parquet on x < 11.4 m, carpet beyond."""
    room = TruthRoom(id="R", storey="S", name="Office", kind="office", polygon=[(10, 20), (13, 20), (13, 22)],
                     finish=TruthFinish(paint=(230, 230, 230)),
                     floor=[TruthFloorRegion(finish="parquet", x0=10.0, y0=20.0, x1=11.4, y1=22.0),
                            TruthFloorRegion(finish="carpet", x0=11.4, y0=20.0, x1=13.0, y1=22.0)])
    return BuildingTruth(storeys=[TruthStorey(id="S", name="Ground", floor_z=5.0, ceiling_z=7.5)], rooms=[room],
                         faces=[], walls=[])


def _floor_region(region_id: int, finish: str, rect: tuple[float, float, float, float]) -> FinishRegionRecord:
    x0, y0, x1, y1 = rect
    return FinishRegionRecord(id=region_id, finish=finish, confidence=0.9, area_m2=(x1 - x0) * (y1 - y0),  # type: ignore[arg-type]
                              rects=[rect])


def _evaluate(tmp_path: Path, document: DetectionsFile, capsys: pytest.CaptureFixture[str], *options: str
              ) -> tuple[dict, str]:
    (tmp_path / "detections.json").write_text(document.model_dump_json())
    (tmp_path / "truth.json").write_text('{"objects": []}')
    (tmp_path / "walls_truth.json").write_text(_floor_truth().model_dump_json())
    capsys.readouterr()
    assert main(["evaluate", str(tmp_path / "detections.json"), "--truth", str(tmp_path / "truth.json"),
                 *options]) == 0
    captured = capsys.readouterr()
    return json.loads(captured.out), captured.err


def test_evaluate_scores_a_floor_per_pixel_with_its_known_accuracy(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # the detections put the parquet-carpet boundary 10 cm too far: x 1.4-1.5 m from the corner is wrong
    record = FloorFinishes(storey="S1", origin=(10.0, 20.0, 5.0), cell_size_m=0.02, regions=[
        _floor_region(1, "parquet", (0.0, 0.0, 1.5, 2.0)), _floor_region(2, "carpet", (1.5, 0.0, 3.0, 2.0))])
    metrics, _ = _evaluate(tmp_path, DetectionsFile(walls=[], detections=[], floors=[record]), capsys,
                           "--report", str(tmp_path / "report"))
    floors = metrics["floors"]
    # 5 mm pixels, 600 × 400 over the record; 2 cm by every region edge left out (4 columns at x = 0 and 3 m,
    # 8 about x = 1.4 m, 4 rows at y = 0 and 2 m): 272 parquet and 312 carpet columns of 392 rows, the first 16
    # carpet columns (x 1.42-1.5 m) given parquet
    assert floors["pixels"] == 584 * 392 and floors["walls"] == 1
    assert floors["accuracy"] == round(568 / 584, 4)
    assert floors["per_finish"]["parquet"] == {"pixels": 272 * 392, "recall": 1.0, "precision": round(272 / 288, 4)}
    assert floors["per_finish"]["carpet"] == {"pixels": 312 * 392, "recall": round(296 / 312, 4), "precision": 1.0}
    assert floors["per_finish"]["vinyl"] == {"pixels": 0, "recall": None, "precision": None}
    parquet, carpet = (floors["classes"].index(name) for name in ("parquet", "carpet"))
    assert floors["confusion"][carpet][parquet] == 16 * 392 and floors["confusion"][parquet][carpet] == 0
    assert floors["storeys"] == [{"storey": "S1", "truth_storey": "S", "pixels": 584 * 392,
                                  "accuracy": floors["accuracy"], "counted": "all"}]
    assert floors["missing_storeys"] == []
    report = (tmp_path / "report" / "report.md").read_text()
    assert "## Floor finishes" in report and "Per-pixel accuracy 0.973 over 228,928 pixels" in report
    assert "| parquet | 106,624 | 1.000 | 0.944 |" in report and "![floor of S1](floor-001.png)" in report
    picture = cv2.imread(str(tmp_path / "report" / "floor-001.png"))
    assert picture is not None and picture.shape[1] >= 3 * 600


def test_evaluate_counts_the_floor_pixels_the_scans_saw_when_the_project_kept_them(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from pipeline.finishes.cache import save_finish_map, save_seen
    from pipeline.finishes.classes import FLOOR_FINISHES
    from pipeline.finishes.record import FinishMap, FinishRegion

    project = tiny_project(tmp_path)
    regions = [_floor_region(1, "parquet", (0.0, 0.0, 1.5, 2.0)), _floor_region(2, "carpet", (1.5, 0.0, 3.0, 2.0))]
    record = FloorFinishes(storey="S1", origin=(10.0, 20.0, 5.0), cell_size_m=0.02, regions=regions)
    labels = np.ones((100, 150), np.int32)
    labels[:, 75:] = 2
    cached = FinishMap("floor-S1", 0.02, 2.0, labels, tuple(FinishRegion(**r.model_dump(exclude={"rects"}))
                                                            for r in regions), FLOOR_FINISHES)
    seen = np.zeros((400, 600), bool)
    seen[:, 250:350] = True  # only a band across the boundary was seen: x 1.25-1.75 m
    cache = cache_folder(project)
    cache.mkdir(parents=True)
    save_finish_map(cache, cached, {})
    save_seen(cache, "floor-S1", seen)
    document = DetectionsFile(walls=[], detections=[], floors=[record])
    metrics, _ = _evaluate(tmp_path, document, capsys, "--project", str(project.folder))
    floors = metrics["floors"]
    # columns 250-349 less the 8 about x = 1.4 m: 26 parquet, 66 carpet of which 16 given parquet
    assert floors["pixels"] == 92 * 392 and floors["accuracy"] == round(76 / 92, 4)
    assert floors["storeys"][0]["counted"] == "seen"

    # the floors classified again since (other regions): the kept pixels are not this record's, every pixel counts
    save_finish_map(cache, FinishMap("floor-S1", 0.02, 2.0, labels, (cached.regions[0],
                                     cached.regions[1].model_copy(update={"area_m2": 2.9})), FLOOR_FINISHES), {})
    metrics, _ = _evaluate(tmp_path, document, capsys, "--project", str(project.folder))
    assert metrics["floors"]["storeys"][0]["counted"] == "all" and metrics["floors"]["pixels"] == 584 * 392


def test_evaluate_without_floor_detections_says_they_were_not_evaluated(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    metrics, err = _evaluate(tmp_path, DetectionsFile(walls=[], detections=[]), capsys,
                             "--report", str(tmp_path / "report"))
    assert metrics["floors"]["evaluated"] is False and "no" in metrics["floors"]["reason"]
    assert "warning: floor finishes not evaluated: " in err
    assert "Not evaluated: the truth has floor finishes" in (tmp_path / "report" / "report.md").read_text()
    assert not list((tmp_path / "report").glob("floor-*.png"))


def test_evaluate_names_a_truth_storey_no_floor_was_detected_on(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    record = FloorFinishes(storey="S2", origin=(10.0, 20.0, 8.0), cell_size_m=0.02, regions=[
        _floor_region(1, "vinyl", (0.0, 0.0, 3.0, 2.0))])  # 3 m above the truth's one storey
    metrics, _ = _evaluate(tmp_path, DetectionsFile(walls=[], detections=[], floors=[record]), capsys)
    assert metrics["floors"]["pixels"] == 0 and metrics["floors"]["accuracy"] is None
    assert metrics["floors"]["storeys"][0]["truth_storey"] is None
    assert metrics["floors"]["missing_storeys"] == ["S"]
