"""`asis detect PROJECT` classifies and reports finishes and caches them; `asis evaluate` scores them."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from app.cli import main
from pipeline.finishes.cache import load_finish_map
from pipeline.models import (
    BuildingTruth,
    OrthoParams,
    TruthFace,
    TruthFinish,
    TruthFinishRegion,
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
    assert main(["detect", str(project.folder), "--no-finishes", "--out", str(tmp_path / "bare.json")]) == 0
    assert json.loads((tmp_path / "bare.json").read_text())["finishes"] == []
    assert main(["evaluate", str(tmp_path / "bare.json"), "--truth", str(tmp_path / "truth.json"),
                 "--walls-truth", str(tmp_path / "missing.json")]) == 2
