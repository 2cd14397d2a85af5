"""Federated designs: an architecture file with the walls, a services file in feet with the devices."""

from __future__ import annotations

import json
from pathlib import Path

import ifcopenshell
import ifcopenshell.api.root
import ifcopenshell.util.unit
import numpy as np
import pytest

from pipeline.bim.check import check
from pipeline.bim.design import DesignElement, DesignWall, WallAxis
from pipeline.bim.federation import carry_to_faces, read_federation
from pipeline.bim.ifc import build_ifc, write_ifc
from pipeline.bim.typing import Typing
from pipeline.errors import AsisError
from pipeline.library import load_library
from pipeline.models import Detection, DetectionsFile
from tests.pipeline.bim.test_ifc import _building_walls


def _devices() -> list[Detection]:
    rows = [("socket_1gang", "W3", (4.12, 1.5, 0.3)), ("switch_1gang", "W1", (2.0, 0.0, 1.05)),
            ("socket_2gang", "W6", (8.0, 1.0, 3.3))]
    library = load_library()
    devices = []
    for k, (kind, wall, centre) in enumerate(rows):
        entry = library.entry(kind)
        assert entry is not None
        devices.append(Detection(id=f"d-{k}", type=kind, wall=wall, center=centre, u=0.0, v=0.0,
                                 width=entry.size_mm[0] / 1000, height=entry.size_mm[1] / 1000, score=0.9, alpha=1.0,
                                 source="both", status="confirmed"))
    return devices


def _architecture(folder: Path) -> Path:
    path = folder / "ARCH.ifc"
    write_ifc(path, build_ifc(_building_walls(), [], load_library(), project_name="architecture"))
    return path


def _services(folder: Path, *, lift_m: float = 0.0, name: str = "ELEC.ifc") -> Path:
    """The devices in a file of their own, in feet, with storeys of other GlobalIds and names."""
    walls = [{**w, "origin": list(np.add(w["origin"], [0, 0, lift_m]))} for w in _building_walls()]
    devices = [d.model_copy(update={"center": tuple(np.add(d.center, [0, 0, lift_m]))}) for d in _devices()]
    model = build_ifc(walls, devices, load_library(), project_name="electrical")
    for wall in model.by_type("IfcWall"):
        ifcopenshell.api.root.remove_product(model, product=wall)
    for storey in model.by_type("IfcBuildingStorey"):
        storey.Name = f"Level {storey.Name}"
    path = folder / name
    write_ifc(path, ifcopenshell.util.unit.convert_file_length_units(model, "FOOT"))
    return path


def test_devices_of_a_services_file_in_feet_are_checked_on_the_architecture_walls(tmp_path: Path) -> None:
    services = _services(tmp_path)
    assert ifcopenshell.util.unit.calculate_unit_scale(ifcopenshell.open(str(services))) == pytest.approx(0.3048)
    design = read_federation([_architecture(tmp_path), services], load_library())
    assert design.files == ["ARCH.ifc", "ELEC.ifc"] and len(design.walls) == 5 and not design.not_checked
    assert {e.file for e in design.components} == {"ELEC.ifc"}
    assert sorted(e.storey for e in design.components) == ["S1", "S1", "S2"], "storeys matched by elevation"
    by_type = {e.type: e for e in design.components}
    assert by_type["socket_1gang"].center == pytest.approx([4.12, 1.5, 0.3], abs=1e-3), "in metres, on the face"
    assert by_type["socket_1gang"].on_wall is not None
    result = check(design, DetectionsFile(walls=_building_walls(), detections=_devices()))
    assert len(result.found) == 3 and not result.missing and not result.extra
    assert {row["file"] for row in result.found} == {"ELEC.ifc"}
    assert all(abs(row["d1_mm"]) < 1 and abs(row["d2_mm"]) < 1 for row in result.found)


def test_check_command_takes_several_designs(tmp_path: Path) -> None:
    from app.cli import main

    detections = tmp_path / "d.json"
    detections.write_text(DetectionsFile(walls=_building_walls(), detections=_devices()[1:]).model_dump_json())
    out = tmp_path / "report.json"
    assert main(["check", "--design", str(_architecture(tmp_path)), "--design", str(_services(tmp_path)),
                 "--detections", str(detections), "--out", str(out)]) == 0
    report = json.loads(out.read_text())
    assert len(report["found"]) == 2 and [row["file"] for row in report["missing"]] == ["ELEC.ifc"]
    assert report["summary"]["S1"]["S1-R2"] == {"missing": 1}
    assert {row["global_id"] for row in report["coverage"]} and all(0 <= row["seen_share"] <= 1
                                                                  for row in report["coverage"])


def _not_a_length(folder: Path) -> Path:
    path = _architecture(folder)
    text = path.read_text()
    assert "IFCSIUNIT(*,.LENGTHUNIT.,$,.METRE.)" in text
    path.write_text(text.replace("IFCSIUNIT(*,.LENGTHUNIT.,$,.METRE.)", "IFCSIUNIT(*,.LENGTHUNIT.,$,.GRAM.)"))
    return path


def _truncated(folder: Path) -> Path:
    path = _services(folder)
    path.write_bytes(path.read_bytes()[:3000])
    return path


@pytest.mark.parametrize(("make", "message"), [
    (lambda folder: [_services(folder)], "ELEC.ifc: no walls in this design; give the architecture model too"),
    (lambda folder: [_architecture(folder), _services(folder, lift_m=10.0)],
     "ELEC.ifc: storey 'Level S1' at 10.00 m matches no storey of ARCH.ifc \\('S1' at 0.00 m, 'S2' at 3.00 m\\)"),
    (lambda folder: [_not_a_length(folder), _services(folder)], "ARCH.ifc: its length unit is GRAM, which is not "
                                                                "a length"),
    (lambda folder: [_architecture(folder), _truncated(folder)], "ELEC.ifc: not a readable IFC file \\(truncated"),
    (lambda folder: [_architecture(folder), _services(folder), folder / "ELEC.ifc"], "ELEC.ifc: given twice"),
])
def test_bad_federations_are_one_line_and_exit_2_writing_nothing(tmp_path: Path, make, message: str,
                                                                 capsys: pytest.CaptureFixture[str]) -> None:
    from app.cli import main

    designs = make(tmp_path)
    with pytest.raises(AsisError, match=message):
        read_federation(designs, load_library())
    detections = tmp_path / "d.json"
    detections.write_text(DetectionsFile(walls=_building_walls(), detections=_devices()).model_dump_json())
    out = tmp_path / "report.json"
    arguments = [part for path in designs for part in ("--design", str(path))]
    assert main(["check", *arguments, "--detections", str(detections), "--out", str(out)]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1 and not out.exists()


def _element(center: tuple[float, float, float], facing: tuple[float, float, float] | None = None,
             space: tuple[float, float, float] | None = None) -> DesignElement:
    return DesignElement("g", "IfcFlowTerminal", None, "", np.array(center), None,
                         Typing(("socket_1gang",), "type object", 0.95, ""),
                         facing=None if facing is None else np.array(facing),
                         space_center=None if space is None else np.array(space))


def test_a_device_on_the_wall_axis_goes_to_the_face_it_is_seen_from() -> None:
    """A 0.2 m wall along x at y = 0: devices 6 cm and 28 cm off its axis, on the axis facing −y, and one 2 cm
    on the +y side of the axis in a room on the −y side."""
    wall = DesignWall("w", "", np.array([2.0, 0.0, 1.35]), None,
                      axis=WallAxis(np.array([2.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]), 4.0, 0.2, 2.7))
    near, far, facing, elsewhere, in_room = carry_to_faces(
        [_element((1.0, 0.06, 0.3)), _element((1.5, -0.28, 0.3)), _element((3.0, 0.0, 1.1), (0.0, -1.0, 0.0)),
         _element((1.0, 2.0, 0.3)), _element((2.0, 0.02, 0.3), space=(2.0, -2.5, 1.3))], [wall])
    assert in_room.center == pytest.approx([2.0, -0.1, 0.3]) and in_room.face_normal == pytest.approx([0, -1, 0])
    assert near.center == pytest.approx([1.0, 0.1, 0.3]) and near.face_normal == pytest.approx([0, 1, 0])
    assert near.axis_offset_m == pytest.approx(-0.04)
    assert far.center == pytest.approx([1.5, -0.1, 0.3]) and far.face_normal == pytest.approx([0, -1, 0])
    assert facing.center == pytest.approx([3.0, -0.1, 1.1]) and facing.face_normal == pytest.approx([0, -1, 0])
    assert elsewhere.on_wall is None and elsewhere.center == pytest.approx([1.0, 2.0, 0.3])


@pytest.mark.parametrize("seed", [0, 3])
def test_a_revit_like_federated_design_is_checked_exactly(tmp_path: Path, seed: int) -> None:
    """The example building's federated design (ARCH in metres, ELEC in feet, devices off their wall faces,
    back-to-back switches on partitions, planted deviations) against what was built, in a site frame 35° and
    tens of metres away: every status the design truth plants, no more, no fewer."""
    from examples.building.house import make_house
    from examples.building.house_truth import WALLS_TRUTH_FILE, building_truth, house_truth_objects
    from examples.design import SiteFrame, built_detections, write_federated_design

    house = make_house(seed)
    objects = house_truth_objects(house, np.zeros(3))
    walls = building_truth(house, np.zeros(3))
    (tmp_path / "truth.json").write_text(json.dumps(objects))
    (tmp_path / WALLS_TRUTH_FILE).write_text(walls.model_dump_json())
    frame = SiteFrame.yawed(-35.0, (42.5, -17.25, 1.2)).matrix
    truth = write_federated_design(tmp_path, tmp_path / "design", seed=seed, frame=frame)
    design = read_federation([tmp_path / "design" / "ARCH.ifc", tmp_path / "design" / "ELEC.ifc"], load_library())
    result = check(design, built_detections(walls, objects["objects"], frame))
    reported = {row["global_id"]: outcome for outcome in ("found", "displaced", "missing", "not_seen", "not_checked")
                for row in getattr(result, outcome)}
    assert reported == {c.global_id: c.status for c in truth.components}
    assert sorted(row["detection"] for row in result.extra) == sorted(truth.extra)
    sockets_and_switches = [c for c in truth.components if c.type and c.type.startswith(("socket", "switch"))]
    assert len(sockets_and_switches) > 40
    typed = {e.global_id: e.types for e in design.components}
    assert all(c.type in typed[c.global_id] for c in sockets_and_switches)
    rows = {row["global_id"]: row for row in result.found}
    offsets = [abs(rows[c.global_id]["axis_offset_mm"]) for c in truth.components if c.global_id in rows]
    assert max(offsets) > 50, "devices stood off their faces in the design and were carried onto them"
    assert all(abs(rows[g]["d1_mm"]) < 10 and abs(rows[g]["d2_mm"]) < 10 for g in rows)


def test_scans_in_another_frame_than_the_design_are_refused(tmp_path: Path) -> None:
    """Checked before aligning, every designed device would be 'not seen' and the check would say nothing."""
    shifted = [{**w, "origin": list(np.add(w["origin"], [40.0, -25.0, 0.0]))} for w in _building_walls()]
    devices = [d.model_copy(update={"center": tuple(np.add(d.center, [40.0, -25.0, 0.0]))}) for d in _devices()]
    design = read_federation([_architecture(tmp_path), _services(tmp_path)], load_library())
    with pytest.raises(AsisError, match="none of the 6 scanned walls lies on a designed wall: the scans are not in "
                                        "the design's coordinates"):
        check(design, DetectionsFile(walls=shifted, detections=devices))
