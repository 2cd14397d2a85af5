"""Scan-vs-BIM against as-designed models: our own small ones with components, and real ones read in place."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pipeline.bim.check import check
from pipeline.bim.design import read_design
from pipeline.bim.ifc import build_ifc, write_ifc
from pipeline.errors import AsisError
from pipeline.library import load_library
from pipeline.models import Detection, DetectionsFile
from tests.pipeline.bim.test_ifc import WALLS, _detections


def _design(tmp_path: Path, detections: list[Detection], schema: str = "IFC4") -> Path:
    path = tmp_path / f"design-{schema}.ifc"
    write_ifc(path, build_ifc(WALLS, detections, load_library(), schema=schema, project_name="design"))
    return path


@pytest.mark.parametrize("schema", ["IFC4", "IFC4X3"])
def test_found_displaced_missing_extra(tmp_path: Path, schema: str) -> None:
    designed = [d for d in _detections() if d.type != "smoke_detector"]
    design = read_design(_design(tmp_path, designed, schema), load_library())
    assert sorted(e.type for e in design.components) == sorted(d.type for d in designed)
    scanned = [d.model_copy() for d in designed]
    scanned[0] = scanned[0].model_copy(update={"center": tuple(np.add(scanned[0].center, [0.02, 0, -0.01]))})
    scanned[1] = scanned[1].model_copy(update={"center": tuple(np.add(scanned[1].center, [-0.3, 0, 0]))})
    del scanned[2]  # the extinguisher is not on the wall
    scanned.append(designed[0].model_copy(update={"id": "d-extra", "center": (1.0, 0.0, 2.0)}))
    result = check(design, DetectionsFile(walls=WALLS, detections=scanned), tolerance_mm=50)
    found = {row["type"]: row for row in result.found}
    assert set(found) == {"socket_1gang", "exit_sign", "call_point"}
    assert found["socket_1gang"]["d1_mm"] == pytest.approx(-20.0, abs=0.5)  # W1's u is −x
    assert found["socket_1gang"]["d2_mm"] == pytest.approx(-10.0, abs=0.5)
    assert [row["type"] for row in result.displaced] == ["switch_1gang"]
    assert [row["type"] for row in result.missing] == ["extinguisher"]
    assert [row["detection"] for row in result.extra] == ["d-extra"]
    report = result.report()
    contract = {"global_id", "type", "detection", "d1_mm", "d2_mm"}
    assert contract <= set(report["found"][0]) <= contract | {"file", "typed_by", "type_confidence", "type_reason",
                                                              "design_storey"}
    assert report["found"][0]["file"] == f"design-{schema}.ifc" and report["found"][0]["typed_by"] == "class"
    assert {"global_id", "type", "center", "design_storey"} <= set(report["missing"][0])
    assert set(report["extra"][0]) == {"detection", "type", "center"}  # single-room walls have no storey


def test_rows_say_storey_and_room(tmp_path: Path) -> None:
    from tests.pipeline.bim.test_ifc import _building_walls

    walls = _building_walls()
    socket = _detections()[0].model_copy(update={"wall": "W3", "center": (4.12, 1.5, 0.3)})
    switch = _detections()[1].model_copy(update={"wall": "W6", "center": (8.0, 1.0, 4.05)})
    path = tmp_path / "design.ifc"
    write_ifc(path, build_ifc(walls, [socket, switch], load_library(), project_name="design"))
    design = read_design(path, load_library())
    assert sorted(e.storey for e in design.components) == ["S1", "S2"]
    extra = socket.model_copy(update={"id": "d-extra", "center": (4.12, 2.5, 0.3)})
    result = check(design, DetectionsFile(walls=walls, detections=[socket, extra]))
    assert [(r["storey"], r["room"]) for r in result.found] == [("S1", "S1-R2")]
    assert [(r["storey"], r["room"]) for r in result.extra] == [("S1", "S1-R2")]
    assert [r["storey"] for r in result.missing] == ["S2"]


def test_real_models_read_in_every_schema_and_unit(shared_data: Path) -> None:
    library = load_library()
    for name, schema, walls in (("AC20-FZK-Haus.ifc", "IFC4", 13), ("IfcOpenHouse_IFC4.ifc", "IFC4", 4),
                                ("duplex.ifc", "IFC2X3", 57)):
        design = read_design(shared_data / "ifc" / name, library)
        assert design.schema == schema and len(design.walls) == walls
        heights = [w.size[2] for w in design.walls if w.size is not None]
        assert 2.0 < np.median(heights) < 6.0, f"{name}: wall heights in metres, whatever the file's units"


def test_truncated_ifc_is_one_clear_error(shared_data: Path, tmp_path: Path) -> None:
    broken = tmp_path / "cut.ifc"
    broken.write_bytes((shared_data / "ifc" / "IfcOpenHouse_IFC4.ifc").read_bytes()[:5000])
    with pytest.raises(AsisError, match="cut.ifc: not a readable IFC file"):
        read_design(broken, load_library())


def test_check_command_writes_the_contract_report(tmp_path: Path) -> None:
    from app.cli import main

    designed = [d for d in _detections() if d.type != "smoke_detector"]
    detections = tmp_path / "d.json"
    detections.write_text(DetectionsFile(walls=WALLS, detections=designed).model_dump_json())
    out = tmp_path / "report.json"
    assert main(["check", "--design", str(_design(tmp_path, designed)), "--detections", str(detections),
                 "--out", str(out), "--tolerance-mm", "50"]) == 0
    report = json.loads(out.read_text())
    assert len(report["found"]) == len(designed) and not report["missing"] and not report["extra"]
    detections.write_text(DetectionsFile(walls=WALLS, detections=designed[1:]).model_dump_json())
    bcf = tmp_path / "issues.bcf"
    assert main(["check", "--design", str(_design(tmp_path, designed)), "--detections", str(detections),
                 "--out", str(out), "--bcf", str(bcf), "--bcf-version", "2.1"]) == 0
    assert json.loads(out.read_text())["missing"][0]["type"] == designed[0].type
    import zipfile

    assert len([n for n in zipfile.ZipFile(bcf).namelist() if n.endswith("markup.bcf")]) == 1


@pytest.mark.parametrize("name", ["AC20-FZK-Haus.ifc", "IfcOpenHouse_IFC4.ifc", "duplex.ifc"])
def test_components_go_into_a_copy_of_a_real_model(shared_data: Path, tmp_path: Path, name: str) -> None:
    import ifcopenshell
    import ifcopenshell.util.element
    import ifcopenshell.util.placement
    import ifcopenshell.util.unit
    import ifcopenshell.validate

    from pipeline.bim.ifc import add_into

    source = shared_data / "ifc" / name
    out = tmp_path / name
    detections = [d for d in _detections() if d.type != "smoke_detector"]
    assert add_into(source, out, WALLS, detections, load_library(), project_name="into") == len(detections)

    def issues(path: Path) -> int:
        logger = ifcopenshell.validate.json_logger()
        ifcopenshell.validate.validate(ifcopenshell.open(str(path)), logger)
        return len(logger.statements)

    assert issues(out) == issues(source), "we add no schema issue to the model"
    model = ifcopenshell.open(str(out))
    scale = ifcopenshell.util.unit.calculate_unit_scale(model)
    group = [g for g in model.by_type("IfcGroup") if g.Name == "AS_IS_SURVEY"][0]
    added = [e for rel in group.IsGroupedBy for e in rel.RelatedObjects]
    assert len(added) == len(detections)
    for element in added:
        assert ifcopenshell.util.element.get_container(element).is_a("IfcBuildingStorey")
        corner = ifcopenshell.util.placement.get_local_placement(element.ObjectPlacement)[:3, 3] * scale
        detection = next(d for d in detections if d.type == element.Name)
        assert np.linalg.norm(corner - detection.center) < 0.5, "placed in metres whatever the model's units"
    assert source.read_bytes() != out.read_bytes()


def test_as_is_copy_moves_found_elements(tmp_path: Path) -> None:
    import ifcopenshell

    from app.cli import main

    designed = [d for d in _detections() if d.type != "smoke_detector"]
    scanned = [d.model_copy(update={"center": tuple(np.add(d.center, [0.02, 0, 0]))}) if d.wall == "W1" else d
               for d in designed]
    scanned.append(designed[0].model_copy(update={"id": "d-extra", "center": (1.0, 0.0, 2.0)}))
    detections = tmp_path / "d.json"
    detections.write_text(DetectionsFile(walls=WALLS, detections=scanned).model_dump_json())
    design_path = _design(tmp_path, designed)
    assert main(["check", "--design", str(design_path), "--detections", str(detections), "--out",
                 str(tmp_path / "r.json"), "--as-is", str(tmp_path / "as-is.ifc"), "--report",
                 str(tmp_path / "summary")]) == 0
    summary = (tmp_path / "summary" / "check.md").read_text()
    assert "| found | displaced | missing | extra |" in summary and "extra: socket_1gang" in summary
    assert (tmp_path / "summary" / "wall-001.png").is_file() and (tmp_path / "summary" / "check.html").is_file()
    assert json.loads((tmp_path / "r.json").read_text())["walls"]["W1"]["design_wall"] is not None
    before = read_design(design_path, load_library())
    after = read_design(tmp_path / "as-is.ifc", load_library())
    assert len(after.components) == len(before.components) + 1
    moved = {e.global_id: e.center for e in after.components}
    for element in before.components:
        expected = 0.02 if element.type in ("socket_1gang", "switch_1gang") else 0.0
        assert moved[element.global_id][0] - element.center[0] == pytest.approx(expected, abs=1e-4)
    assert ifcopenshell.open(str(tmp_path / "as-is.ifc")).by_type("IfcGroup")


def test_design_types_missing_from_the_library_become_entries(tmp_path: Path) -> None:
    from pipeline.bim.prior import library_from_design

    design = read_design(_design(tmp_path, _detections()), load_library())
    unknown = design.not_checked
    assert [e.ifc_class for e in unknown] == ["IfcBuildingElementProxy"]
    assert all(e.type in load_library().names for e in design.components)
    added = library_from_design(design, load_library(), tmp_path / "prior")
    library = load_library(tmp_path / "prior")
    assert len(added) == 1 and added[0].name in library.names and "socket_1gang" in library.names
    (template,) = [t for t in library.templates(0.005) if t.name == added[0].name]
    assert template.depth_is_box and template.entry.size_mm[0] == pytest.approx(100.0, abs=1.0)


def test_retrieval_needs_size_and_colour_to_agree(tmp_path: Path) -> None:
    designed = [d for d in _detections() if d.type == "socket_1gang"]
    design = read_design(_design(tmp_path, designed), load_library())
    element = design.components[0]
    wide = designed[0].model_copy(update={"width": designed[0].width + 0.08})
    assert check(design, DetectionsFile(walls=WALLS, detections=[wide])).missing, "80 mm wider is another thing"
    same = DetectionsFile(walls=WALLS, detections=designed)
    assert len(check(design, same).found) == 1
    from dataclasses import replace

    styled = replace(design, components=[replace(element, colour=(240, 240, 235))])
    assert len(check(styled, same, colours={designed[0].id: (235, 236, 230)}).found) == 1
    assert check(styled, same, colours={designed[0].id: (200, 30, 30)}).missing


def test_a_design_type_that_gives_no_object_name_is_refused_before_writing(tmp_path: Path) -> None:
    """The name rule is `check_object_name`'s: a type slugged to '3d_panel' (a digit first) is one line, and
    the prior's folder is not created (before, the library was written and then failed to load)."""
    from pipeline.bim.design import Design, DesignElement
    from pipeline.bim.prior import library_from_design
    from pipeline.bim.typing import Typing

    element = DesignElement("g", "IfcBuildingElementProxy", None, "panel", np.zeros(3), np.array([0.1, 0.02, 0.1]),
                            Typing((), "none", 0.0, "no library type"), "3D PANEL")
    with pytest.raises(AsisError, match="'3d_panel': an object name is a letter then"):
        library_from_design(Design("IFC4", [], [], not_checked=[element]), load_library(), tmp_path / "prior")
    assert not (tmp_path / "prior").exists()


def test_a_design_that_crashes_the_geometry_engine_is_one_error_for_its_copies(tmp_path: Path,
                                                                              shared_data: Path) -> None:
    """An empty polyline makes IfcOpenShell's geometry divide by zero (SIGFPE): contained, nothing written."""
    from pipeline.bim.ifc import add_into, as_is_copy
    from pipeline.contained import NativeCrash

    text = (shared_data / "ifc" / "IfcOpenHouse_IFC4.ifc").read_text()
    assert "#55=IFCPOLYLINE((#45,#46,#47,#48,#49,#45));" in text
    design = tmp_path / "design.ifc"
    design.write_text(text.replace("#55=IFCPOLYLINE((#45,#46,#47,#48,#49,#45));", "#55=IFCPOLYLINE(());"))
    out = tmp_path / "out.ifc"
    detections = _detections()[:1]
    crash = r"^design.ifc: IfcOpenShell crashed reading this file \(SIGFPE\): the file is corrupt$"
    with pytest.raises(NativeCrash, match=crash):
        add_into(design, out, WALLS, detections, load_library())
    with pytest.raises(NativeCrash, match=crash):
        as_is_copy(design, out, [], WALLS, detections, load_library())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["design.ifc"]
