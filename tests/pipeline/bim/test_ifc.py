"""IFC export: valid against the schema and its rules, positions round-trip, ids stable, IDS satisfied."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path

import ifcopenshell
import ifcopenshell.util.element
import ifcopenshell.util.placement
import ifcopenshell.validate
import numpy as np
import pytest

from pipeline.bim.ifc import SURVEY_GROUP, SURVEY_PSET, build_ifc, write_ifc
from pipeline.library import load_library
from pipeline.models import Detection

WALLS = [
    {"id": "W1", "origin": [4.0, 0.0, 0.0], "u": [-1.0, 0.0, 0.0], "v": [0, 0, 1], "normal": [0.0, 1.0, 0.0],
     "width": 4.0, "height": 2.7},
    {"id": "W2", "origin": [0.0, 0.0, 0.0], "u": [0.0, 1.0, 0.0], "v": [0, 0, 1], "normal": [1.0, 0.0, 0.0],
     "width": 3.0, "height": 2.7},
]


def _detections() -> list[Detection]:
    rows = [("socket_1gang", "W1", 1.2, 0.3), ("switch_1gang", "W1", 2.5, 1.05), ("extinguisher", "W2", 1.0, 0.7),
            ("exit_sign", "W2", 2.0, 2.2), ("call_point", "W2", 0.5, 1.4), ("smoke_detector", "W1", 3.0, 2.0)]
    detections = []
    library = load_library()
    for k, (kind, wall_id, u, v) in enumerate(rows):
        wall = next(w for w in WALLS if w["id"] == wall_id)
        centre = np.add(wall["origin"], np.multiply(u, wall["u"])) + np.array([0, 0, v])
        entry = library.entry(kind)
        width, height = (entry.size_mm[0] / 1000, entry.size_mm[1] / 1000) if entry else (0.1, 0.1)
        detections.append(Detection(id=f"d-{k}", type=kind, wall=wall_id, center=tuple(centre), u=u, v=v,
                                    width=width, height=height, score=0.9, rho_depth=0.9, rho_colour=0.8, alpha=1.0,
                                    source="both", status="confirmed"))
    return detections


@pytest.fixture(params=["IFC4", "IFC4X3"])
def exported(request, tmp_path: Path):
    path = tmp_path / "survey.ifc"
    write_ifc(path, build_ifc(WALLS, _detections(), load_library(), schema=request.param, project_name="test"))
    return request.param, path


def test_zero_validation_issues(exported) -> None:
    _, path = exported
    logger = ifcopenshell.validate.json_logger()
    ifcopenshell.validate.validate(ifcopenshell.open(str(path)), logger, express_rules=True)
    assert logger.statements == []


def test_classes_relationships_and_psets(exported) -> None:
    schema, path = exported
    model = ifcopenshell.open(str(path))
    outlet = model.by_type("IfcOutlet")[0]
    assert outlet.PredefinedType == "POWEROUTLET"
    assert model.by_type("IfcSwitchingDevice")[0].PredefinedType == "TOGGLESWITCH"
    assert model.by_type("IfcAlarm")[0].PredefinedType == "BREAKGLASSBUTTON"
    extinguisher = model.by_type("IfcFireSuppressionTerminal")[0]
    assert extinguisher.PredefinedType == "USERDEFINED" and extinguisher.ObjectType == "FIREEXTINGUISHER"
    if schema == "IFC4X3":
        assert model.by_type("IfcSign")[0].PredefinedType == "PICTORAL"
    else:
        sign = [p for p in model.by_type("IfcBuildingElementProxy") if p.ObjectType == "SAFETYSIGN"]
        assert sign and sign[0].PredefinedType == "USERDEFINED"
    unknown = [p for p in model.by_type("IfcBuildingElementProxy") if p.ObjectType == "smoke_detector"]
    assert len(unknown) == 1
    components = [e for e in model.by_type("IfcElement") if not e.is_a("IfcWall")]
    assert len(components) == 6
    group = [g for g in model.by_type("IfcGroup") if g.Name == SURVEY_GROUP][0]
    members = {e.GlobalId for rel in group.IsGroupedBy for e in rel.RelatedObjects}
    assert members == {e.GlobalId for e in components}
    for element in components:
        assert ifcopenshell.util.element.get_container(element).is_a("IfcBuildingStorey")
        psets = ifcopenshell.util.element.get_psets(element)
        assert SURVEY_PSET in psets and psets[SURVEY_PSET]["ReviewStatus"] == "confirmed"
        assert any(name.startswith("Pset_") and values.get("Status") == ["EXISTING"] for name, values in psets.items())
        connections = [r for r in model.by_type("IfcRelConnectsElements") if r.RelatedElement == element]
        assert len(connections) == 1 and connections[0].RelatingElement.is_a("IfcWall")
        assert psets[SURVEY_PSET]["HostWallGlobalId"] == connections[0].RelatingElement.GlobalId


def test_positions_read_back_within_a_millimetre(exported) -> None:
    _, path = exported
    model = ifcopenshell.open(str(path))
    by_id = {d.id: d for d in _detections()}
    for element in model.by_type("IfcElement"):
        if element.is_a("IfcWall"):
            continue
        detection = by_id[ifcopenshell.util.element.get_psets(element)[SURVEY_PSET]["DetectionId"]]
        matrix = ifcopenshell.util.placement.get_local_placement(element.ObjectPlacement)
        wall = next(w for w in WALLS if w["id"] == detection.wall)
        centre = matrix[:3, 3] + np.multiply(detection.width / 2, wall["u"]) + [0, 0, detection.height / 2]
        assert np.abs(centre - detection.center).max() < 0.001


def test_global_ids_are_stable(tmp_path: Path) -> None:
    first = build_ifc(WALLS, _detections(), load_library(), project_name="same")
    again = build_ifc(WALLS, _detections(), load_library(), project_name="same")
    ids = sorted(e.GlobalId for e in first.by_type("IfcRoot"))
    assert ids == sorted(e.GlobalId for e in again.by_type("IfcRoot"))
    other = build_ifc(WALLS, _detections(), load_library(), project_name="other")
    assert not set(ids) & {e.GlobalId for e in other.by_type("IfcElement")}


def test_our_ids_passes(exported) -> None:
    from ifctester import ids, reporter

    schema, path = exported
    specification = ids.Ids(title="asis survey components")
    survey = ids.Specification(name="survey provenance and status", ifcVersion=[schema])
    survey.applicability.append(ids.PartOf(name="IFCGROUP", relation="IFCRELASSIGNSTOGROUP"))
    for name in ("Confidence", "ReviewStatus", "Source", "HostWallGlobalId"):
        survey.requirements.append(ids.Property(propertySet=SURVEY_PSET, baseName=name, cardinality="required"))
    survey.requirements.append(ids.Property(propertySet=ids.Restriction(options={"pattern": "Pset_.*Common"}),
                                            baseName="Status", value="EXISTING", cardinality="required"))
    specification.specifications.append(survey)
    specification.validate(ifcopenshell.open(str(path)))
    report = reporter.Json(specification).report()
    assert report["status"] is True, report
    assert survey.applicable_entities and len(survey.applicable_entities) == 6


def _python_calls(work: Callable[[], object]) -> int:
    """Function calls (Python and C) `work` makes: a measure of its work that does not depend on the machine."""
    count = 0

    def counter(frame: object, event: str, arg: object) -> None:
        nonlocal count
        count += event in ("call", "c_call")

    sys.setprofile(counter)
    try:
        work()
    finally:
        sys.setprofile(None)
    return count


def test_export_work_per_element_does_not_grow_with_their_number(shared_data: Path) -> None:
    """Each element costs the same however many came before (connecting each to its wall searched the wall's
    connections, and containing each in its storey rewrote the storey's list: 8,000 took 225 s)."""
    from pipeline.bim.design import open_model
    from pipeline.bim.ifc import _add_elements

    library, base = load_library(), _detections()

    def many(n: int) -> list[Detection]:
        return [base[k % len(base)].model_copy(update={"id": f"d-{k}"}) for k in range(n)]

    design = shared_data / "ifc" / "IfcOpenHouse_IFC4.ifc"
    exports: dict[str, Callable[[list[Detection]], object]] = {
        "build_ifc": lambda detections: build_ifc(WALLS, detections, library),
        "add_into": lambda detections: _add_elements(open_model(design), design, WALLS, detections, library, "p"),
    }
    for name, export in exports.items():
        export(many(6))  # caches (schema templates, declarations) fill on the first call
        first, second, third = (_python_calls(lambda: export(many(n))) for n in (60, 180, 300))
        growth = (third - second) / (second - first)
        assert growth < 1.02, f"{name}: the second 120 elements cost {growth:.2f}× the first 120"


def _building_walls() -> list[dict]:
    """Two storeys; on the ground floor rooms R1 and R2 share a 0.12 m partition at x = 4 (faces W2 and W3).

    Frames as DESIGN.md §3 has them: u = Z × normal, the origin at the face's bottom-left seen from its room.
    """
    def face(wall_id, storey, room, origin, u, normal, width, height, **extra):
        return {"id": wall_id, "storey": storey, "room": room, "origin": origin, "u": u, "v": [0, 0, 1],
                "normal": normal, "width": width, "height": height, **extra}
    return [
        face("W1", "S1", "S1-R1", [4.0, 0.0, 0.0], [-1, 0, 0], [0, 1, 0], 4.0, 2.7),
        face("W2", "S1", "S1-R1", [4.0, 3.0, 0.0], [0, -1, 0], [-1, 0, 0], 3.0, 2.7, thickness=0.12, partner="W3"),
        face("W3", "S1", "S1-R2", [4.12, 0.0, 0.0], [0, 1, 0], [1, 0, 0], 3.0, 2.7, thickness=0.12, partner="W2"),
        face("W4", "S1", "S1-R1", [0.0, 0.0, 0.0], [0, 1, 0], [1, 0, 0], 3.0, 2.7),
        face("W5", "S2", "S2-R1", [8.0, 0.0, 3.0], [-1, 0, 0], [0, 1, 0], 8.0, 2.6),
        face("W6", "S2", "S2-R1", [8.0, 3.0, 3.0], [0, -1, 0], [-1, 0, 0], 3.0, 2.6),
    ]


def test_storeys_spaces_and_one_wall_per_partition(tmp_path: Path) -> None:
    walls = _building_walls()
    socket = Detection(id="d-1", type="socket_1gang", wall="W3", center=(4.12, 1.5, 0.3), u=1.5, v=0.3,
                       width=0.08, height=0.08, score=0.9, alpha=0.5, source="depth", status="confirmed",
                       storey="S1", room="S1-R2")
    path = tmp_path / "building.ifc"
    write_ifc(path, build_ifc(walls, [socket], load_library(), project_name="house"))
    model = ifcopenshell.open(str(path))
    logger = ifcopenshell.validate.json_logger()
    ifcopenshell.validate.validate(model, logger, express_rules=True)
    assert logger.statements == []
    storeys = sorted(model.by_type("IfcBuildingStorey"), key=lambda s: s.Elevation)
    assert [(s.Name, s.Elevation) for s in storeys] == [("S1", 0.0), ("S2", 3.0)]
    spaces = {s.Name: s for s in model.by_type("IfcSpace")}
    assert set(spaces) == {"S1-R1", "S1-R2", "S2-R1"}
    assert ifcopenshell.util.element.get_aggregate(spaces["S2-R1"]).Name == "S2"
    ifc_walls = {w.Name: w for w in model.by_type("IfcWall")}
    assert set(ifc_walls) == {"W1", "W2+W3", "W4", "W5", "W6"}  # the partition once, from both its faces
    partition = ifc_walls["W2+W3"]
    assert ifcopenshell.util.element.get_psets(partition)[SURVEY_PSET]["MeasuredThickness"] == pytest.approx(0.12)
    extrusion = partition.Representation.Representations[0].Items[0]
    corners = np.array(extrusion.SweptArea.OuterCurve.Points.CoordList)
    assert np.ptp(corners, axis=0) == pytest.approx([3.0, 0.12])
    placement = ifcopenshell.util.placement.get_local_placement(partition.ObjectPlacement)
    assert placement[:3, 3] == pytest.approx([4.0, 3.0, 0.0]) and placement[:3, 1] == pytest.approx([1, 0, 0])
    outlet = model.by_type("IfcOutlet")[0]
    assert ifcopenshell.util.element.get_container(outlet) == spaces["S1-R2"]
    host = outlet.ConnectedFrom[0].RelatingElement
    assert host == partition
    assert ifcopenshell.util.element.get_container(ifc_walls["W6"]).Name == "S2"


def test_each_building_of_a_survey_is_an_ifc_building_with_its_own_storeys(tmp_path: Path) -> None:
    """A terrace of two houses: two IfcBuildings in the site, each aggregating its own storeys at its own
    elevations; a survey of one building keeps its one IfcBuilding."""
    def prefixed(building: str, rise: float, shift: float) -> list[dict]:
        return [{**w, "id": f"{building}-{w['id']}", "storey": f"{building}-{w['storey']}",
                 "room": f"{building}-{w['room']}", "building": building,
                 "origin": [w["origin"][0] + shift, w["origin"][1], w["origin"][2] + rise],
                 **({"partner": f"{building}-{w['partner']}"} if "partner" in w else {})} for w in _building_walls()]

    path = tmp_path / "terrace.ifc"
    write_ifc(path, build_ifc(prefixed("B1", 0.0, 0.0) + prefixed("B2", 0.3, 10.3), [], load_library(),
                              project_name="terrace"))
    model = ifcopenshell.open(str(path))
    logger = ifcopenshell.validate.json_logger()
    ifcopenshell.validate.validate(model, logger, express_rules=True)
    assert logger.statements == []
    buildings = {b.Name: b for b in model.by_type("IfcBuilding")}
    assert set(buildings) == {"B1", "B2"}
    assert {ifcopenshell.util.element.get_aggregate(b).is_a() for b in buildings.values()} == {"IfcSite"}
    for name, rise in (("B1", 0.0), ("B2", 0.3)):
        storeys = sorted(ifcopenshell.util.element.get_parts(buildings[name]), key=lambda s: s.Elevation)
        assert [(s.Name, s.Elevation) for s in storeys] == [(f"{name}-S1", rise), (f"{name}-S2", 3.0 + rise)]
    single = tmp_path / "house.ifc"
    write_ifc(single, build_ifc(_building_walls(), [], load_library(), project_name="house"))
    assert [b.Name for b in ifcopenshell.open(str(single)).by_type("IfcBuilding")] == ["Building"]
