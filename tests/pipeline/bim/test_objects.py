"""Scan-vs-BIM by size: unknown and free-standing detections retrieved from a design with furniture and a proxy."""

from __future__ import annotations

import json
import re
import zipfile
from pathlib import Path

import numpy as np
import pytest

from pipeline.bim.check import check
from pipeline.bim.design import read_design
from pipeline.bim.ifc import build_ifc, write_ifc
from pipeline.errors import AsisError
from pipeline.library import Library
from pipeline.models import UNKNOWN, Detection, DetectionsFile, OrientedBox
from tests.pipeline.bim.test_freestanding_export import _library as cabinet_library
from tests.pipeline.bim.test_ifc import _building_walls

CABINET = OrientedBox(center=(2.0, 1.0, 0.45), size=(0.5, 0.4, 0.9), yaw_deg=30.0)
DESK = OrientedBox(center=(1.0, 2.2, 0.375), size=(1.2, 0.6, 0.75), yaw_deg=0.0)
PANEL = (0.6, 0.4, 0.08)
"""A wall-mounted unknown (w, h, d), m: on W1 (the face y = 0, seen from +y) at u = 1.0, v = 1.2."""


def _library(folder: Path) -> Library:
    return cabinet_library(folder, {"name": "desk", "ifc_class": "IfcFurniture", "predefined_type": "DESK",
                                    "size_mm": [1200, 750, 600], "free_standing": True})


def _standing(name: str, kind: str, box: OrientedBox) -> Detection:
    return Detection(id=name, type=kind, wall=None, center=box.center, u=0.0, v=0.0, width=box.size[0],
                     height=box.size[2], score=0.8, alpha=0.0, source="depth", status="confirmed", storey="S1",
                     room="S1-R1", box=box)


def _panel(name: str, width: float) -> Detection:
    wall = _building_walls()[0]
    u, v = 1.0, 1.2
    centre = np.add(wall["origin"], np.multiply(u, wall["u"])) + np.array([0.0, 0.0, v])
    return Detection(id=name, type=UNKNOWN, wall="W1", center=tuple(centre), u=u, v=v, width=width,
                     height=PANEL[1], depth=PANEL[2], colour=(200, 200, 200), score=0.9, alpha=0.5, source="depth",
                     status="confirmed")


def _design(tmp_path: Path, library: Library) -> Path:
    """Written through `build_ifc` (ifcopenshell.api): a cabinet and a desk (IfcFurniture) and a proxy."""
    path = tmp_path / "furnished.ifc"
    designed = [_standing("g-cabinet", "cabinet", CABINET), _standing("g-desk", "desk", DESK),
                _panel("g-panel", PANEL[0])]
    write_ifc(path, build_ifc(_building_walls(), designed, library, project_name="furnished"))
    return path


def _scanned() -> list[Detection]:
    # the cabinet as the scans measure it: 1–3 cm off, its box turned by 90° (footprint sides swapped)
    cabinet = OrientedBox(center=(2.03, 1.02, 0.46), size=(0.41, 0.51, 0.91), yaw_deg=120.0)
    bin_box = OrientedBox(center=(3.0, 2.5, 0.2), size=(0.3, 0.3, 0.4), yaw_deg=0.0)
    return [_standing("d-cabinet", "cabinet", cabinet), _panel("d-panel", PANEL[0] + 0.08),
            _standing("d-bin", "bin", bin_box)]


def test_matched_size_mismatched_missing_and_not_found(tmp_path: Path) -> None:
    library = _library(tmp_path / "lib")
    design = read_design(_design(tmp_path, library), library)
    assert not design.components, "free-standing furniture is no wall device: the device check leaves it out"
    assert sorted(e.ifc_class for e in design.objects) == ["IfcBuildingElementProxy", "IfcFurniture", "IfcFurniture"]
    objects = check(design, DetectionsFile(walls=_building_walls(), detections=_scanned())).report()["objects"]
    (matched,) = objects["matched"]
    assert matched["detection"] == "d-cabinet" and matched["ifc_class"] == "IfcFurniture"
    assert matched["name"] == "cabinet" and matched["global_id"]
    assert np.abs(matched["size_difference_mm"]).max() <= 15  # the 1 cm the scans add, either way round
    assert matched["distance_mm"] == pytest.approx(float(np.linalg.norm([30, 20, 10])), abs=1.0)
    (mismatched,) = objects["size_mismatched"]
    assert mismatched["detection"] == "d-panel" and mismatched["ifc_class"] == "IfcBuildingElementProxy"
    np.testing.assert_allclose(mismatched["size_difference_mm"], [80.0, 0.0, 0.0], atol=1.0)
    assert mismatched["distance_mm"] < 50  # the unknown's box stands out of its wall as the proxy's does
    assert [row["detection"] for row in objects["missing_from_design"]] == ["d-bin"]
    assert [(row["ifc_class"], row["name"]) for row in objects["not_found_in_scan"]] == [("IfcFurniture", "desk")]


def test_an_8_cm_taller_cabinet_is_size_mismatched_and_one_within_5_cm_matched(tmp_path: Path) -> None:
    library = _library(tmp_path / "lib")
    design = read_design(_design(tmp_path, library), library)
    walls = _building_walls()
    taller = _standing("d-tall", "cabinet", CABINET.model_copy(update={"size": (0.5, 0.4, 0.98),
                                                                       "center": (2.0, 1.0, 0.49)}))
    objects = check(design, DetectionsFile(walls=walls, detections=[taller])).report()["objects"]
    assert not objects["matched"]
    np.testing.assert_allclose(objects["size_mismatched"][0]["size_difference_mm"], [0.0, 0.0, 80.0], atol=1.0)
    tolerance = 0.05 - 0.005  # within ±5 cm on every axis is a match
    fitting = _standing("d-fit", "cabinet", CABINET.model_copy(update={
        "size": (0.5 + tolerance, 0.4 - tolerance, 0.9 + tolerance)}))
    objects = check(design, DetectionsFile(walls=walls, detections=[fitting])).report()["objects"]
    assert [row["detection"] for row in objects["matched"]] == ["d-fit"]


def test_check_command_reports_objects_and_refuses_a_malformed_design(tmp_path: Path,
                                                                      capsys: pytest.CaptureFixture[str]) -> None:
    from app.cli import main

    library = _library(tmp_path / "lib")
    design = _design(tmp_path, library)
    detections = tmp_path / "d.json"
    detections.write_text(DetectionsFile(walls=_building_walls(), detections=_scanned()).model_dump_json())
    out = tmp_path / "report.json"
    args = ["check", "--detections", str(detections), "--out", str(out), "--library", str(tmp_path / "lib")]
    bcf = tmp_path / "issues.bcf"
    assert main([*args, "--design", str(design), "--report", str(tmp_path / "summary"), "--bcf", str(bcf)]) == 0
    report = json.loads(out.read_text())
    with zipfile.ZipFile(bcf) as archive:
        titles = sorted(re.findall(r"<Title>(.*?)</Title>", b"".join(
            archive.read(n) for n in archive.namelist() if n.endswith("markup.bcf")).decode()))
    assert titles == ["Not found in the scan: desk", "Not in the design: bin", "Size differs from the design: unknown"]
    summary = (tmp_path / "summary" / "check.md").read_text()
    assert "object size mismatched: unknown detection d-panel" in summary and r"size_difference_mm \[80.0" in summary
    assert [len(report["objects"][k]) for k in ("matched", "size_mismatched", "missing_from_design",
                                                "not_found_in_scan")] == [1, 1, 1, 1]
    assert not report["missing"], "the designed furniture is not a missing wall device"
    assert "objects by size: 1 matched, 1 of another size, 1 missing from the design; 1 designed furnishing " \
           "not found in the scan" in capsys.readouterr().out
    broken = tmp_path / "cut.ifc"
    broken.write_bytes(design.read_bytes()[:3000])
    assert main([*args, "--design", str(broken)]) == 2
    assert "cut.ifc: not a readable IFC file" in capsys.readouterr().err
    with pytest.raises(AsisError, match="cut.ifc: not a readable IFC file"):
        read_design(broken, library)
