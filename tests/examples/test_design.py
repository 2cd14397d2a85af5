"""The federated as-designed model of the example building: two valid IFC2X3 files in their own units and
storeys, walls on their axes, devices off their faces by the planted distances, the frame applied, the planted
deviations where the design truth says, and the same bytes for the same seed."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import ifcopenshell
import ifcopenshell.geom
import ifcopenshell.util.element
import ifcopenshell.util.placement
import ifcopenshell.util.unit
import ifcopenshell.validate
import numpy as np
import pytest

from examples.building.house import make_house
from examples.building.house_truth import WALLS_TRUTH_FILE, building_truth, house_truth_objects
from examples.design import FederatedTruth, SiteFrame, read_truth, write_federated_design, write_large_federation
from examples.design.devices import (
    AXIS_MAX_M,
    CLEARANCE_M,
    FOUND_NOISE_M,
    MISSING_CLEAR_M,
    OFF_FACE_MIN_M,
    SHIFT_M,
)
from examples.design.families import UNCHECKED_KINDS
from examples.design.truth import DESIGN_TRUTH_FILE, DesignComponentTruth
from pipeline import atomic
from pipeline.bim.design import read_design
from pipeline.library import load_library
from pipeline.models import UNKNOWN, BuildingTruth, TruthFace

SEED = 0
FRAME = SiteFrame.yawed(-35.0, (42.5, -17.25, 1.2)).matrix
"""Tens of metres and tens of degrees away, and a little higher: a site frame."""
FILES = ("ARCH.ifc", "ELEC.ifc")
_TOLERANCE_M = 1e-6


def _write_example(folder: Path, seed: int) -> Path:
    """The truth files `asis example --building` writes, without scanning (the design needs no scans)."""
    house = make_house(seed)
    atomic.write_text(folder / "truth.json", json.dumps(house_truth_objects(house, np.zeros(3))))
    atomic.write_text(folder / WALLS_TRUTH_FILE, building_truth(house, np.zeros(3)).model_dump_json())
    return folder


@pytest.fixture(scope="module")
def example(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _write_example(tmp_path_factory.mktemp("example"), SEED)


@pytest.fixture(scope="module")
def design(example: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, FederatedTruth]:
    out = tmp_path_factory.mktemp("design")
    return out, write_federated_design(example, out, seed=SEED, frame=FRAME)


@pytest.fixture(scope="module")
def models(design) -> dict[str, ifcopenshell.file]:
    out, _ = design
    return {name: ifcopenshell.open(str(out / name)) for name in FILES}


@pytest.fixture(scope="module")
def shapes(models) -> dict[str, np.ndarray]:
    """World vertices (k, 3), metres, of every product with geometry in the two files, by GlobalId."""
    found: dict[str, np.ndarray] = {}
    settings = ifcopenshell.geom.settings()
    settings.set("use-world-coords", True)
    for model in models.values():
        iterator = ifcopenshell.geom.iterator(settings, model, 1, include=model.by_type("IfcProduct"))
        assert iterator.initialize()
        while True:
            shape = iterator.get()
            found[shape.guid] = np.asarray(shape.geometry.verts, float).reshape(-1, 3)
            if not iterator.next():
                break
    return found


@pytest.fixture(scope="module")
def boxes(shapes) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """World bounding box (low (3,), high (3,), metres) of every product with geometry, by GlobalId."""
    return {key: (vertices.min(axis=0), vertices.max(axis=0)) for key, vertices in shapes.items()}


def _building(example: Path) -> BuildingTruth:
    return BuildingTruth.model_validate_json((example / WALLS_TRUTH_FILE).read_text())


def _objects(example: Path) -> dict[str, dict]:
    objects = json.loads((example / "truth.json").read_text())["objects"]
    # no design schedules unknown objects, nor furniture as devices
    return {obj["id"]: obj for obj in objects if obj["type"] != UNKNOWN and obj.get("wall") is not None}


def _face_plane(face: TruthFace) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(origin, u, normal) of a truth face in design coordinates."""
    site = SiteFrame(FRAME)
    return (site.point(np.array(face.origin)), site.direction(np.array(face.u)),
            site.direction(np.array(face.normal)))


def _centre(boxes, component: DesignComponentTruth) -> np.ndarray:
    low, high = boxes[component.global_id]
    return (low + high) / 2


def test_both_files_open_and_validate_without_issues(design, models) -> None:
    """Our own exporter's files validate without issues (tests/pipeline/bim/test_ifc.py), so no new kind of
    issue means none at all."""
    for name, model in models.items():
        assert model.schema == "IFC2X3"
        logger = ifcopenshell.validate.json_logger()
        ifcopenshell.validate.validate(model, logger, express_rules=True)
        assert logger.statements == [], (name, logger.statements[:3])


def test_arch_is_in_metres_and_elec_in_feet(design, models) -> None:
    _, truth = design
    assert ifcopenshell.util.unit.calculate_unit_scale(models["ARCH.ifc"]) == 1.0
    assert ifcopenshell.util.unit.calculate_unit_scale(models["ELEC.ifc"]) == pytest.approx(0.3048, abs=1e-12)
    assert truth.length_unit_m == {"ARCH.ifc": 1.0, "ELEC.ifc": pytest.approx(0.3048)}
    length = next(u for u in models["ELEC.ifc"].by_type("IfcConversionBasedUnit") if u.UnitType == "LENGTHUNIT")
    assert length.Name.upper() == "FOOT"


def test_storeys_match_by_elevation_but_not_by_global_id_or_name(design, models, example) -> None:
    _, truth = design
    site = SiteFrame(FRAME)
    floors = sorted(s.floor_z for s in _building(example).storeys)
    elevations = {}
    for name, model in models.items():
        scale = ifcopenshell.util.unit.calculate_unit_scale(model)
        storeys = sorted(model.by_type("IfcBuildingStorey"), key=lambda s: s.Elevation)
        elevations[name] = [s.Elevation * scale for s in storeys]
        placed = [ifcopenshell.util.placement.get_local_placement(s.ObjectPlacement)[2, 3] * scale for s in storeys]
        np.testing.assert_allclose(placed, elevations[name], atol=_TOLERANCE_M)
    np.testing.assert_allclose(elevations["ARCH.ifc"], [site.height(z) for z in floors], atol=_TOLERANCE_M)
    np.testing.assert_allclose(elevations["ELEC.ifc"], elevations["ARCH.ifc"], atol=_TOLERANCE_M)
    arch, elec = ({(s.GlobalId, s.Name) for s in models[n].by_type("IfcBuildingStorey")} for n in FILES)
    assert not {g for g, _ in arch} & {g for g, _ in elec} and not {n for _, n in arch} & {n for _, n in elec}
    assert sorted(n for _, n in arch) == ["Level 1", "Level 2"]
    assert sorted(n for _, n in elec) == ["01 - Entry Level", "02 - Floor"]
    assert all(len(set(s.global_ids.values())) == 2 for s in truth.storeys)
    assert [p.GlobalId for p in models["ARCH.ifc"].by_type("IfcProject")] != [
        p.GlobalId for p in models["ELEC.ifc"].by_type("IfcProject")]


def test_walls_have_the_measured_thickness_and_their_real_faces(design, models, boxes, example) -> None:
    _, truth = design
    building = _building(example)
    faces = {face.id: face for face in building.faces}
    arch = models["ARCH.ifc"]
    walls = arch.by_type("IfcWallStandardCase")
    assert len(walls) == len(building.walls) == len(truth.walls) and not models["ELEC.ifc"].by_type("IfcWall")
    settings = ifcopenshell.geom.settings()
    settings.set("use-world-coords", True)
    for record in truth.walls:
        wall = arch.by_guid(record.global_id)
        material = ifcopenshell.util.element.get_material(wall)
        assert material.is_a("IfcMaterialLayerSetUsage")
        assert sum(layer.LayerThickness for layer in material.ForLayerSet.MaterialLayers) == pytest.approx(
            next(w.thickness for w in building.walls if w.id == record.wall))
        vertices = np.asarray(ifcopenshell.geom.create_shape(settings, wall).geometry.verts, float).reshape(-1, 3)
        for face_id in record.faces:  # the body ends on the face plane, behind it, across the face's width
            origin, u, normal = _face_plane(faces[face_id])
            depth, along = (vertices - origin) @ normal, (vertices - origin) @ u
            assert depth.max() == pytest.approx(0.0, abs=_TOLERANCE_M), face_id
            assert depth.min() == pytest.approx(-record.thickness_m, abs=_TOLERANCE_M), face_id
            assert along.min() <= _TOLERANCE_M and along.max() >= faces[face_id].width - _TOLERANCE_M
        low, high = boxes[record.global_id]
        storey = next(s for s in building.storeys if s.id == faces[record.faces[0]].storey)
        assert high[2] - low[2] == pytest.approx(storey.ceiling_z - storey.floor_z)


def test_slabs_and_spaces_cover_the_storeys_rooms(models, boxes, example) -> None:
    building = _building(example)
    arch = models["ARCH.ifc"]
    slabs = Counter(slab.PredefinedType for slab in arch.by_type("IfcSlab"))
    assert slabs == {"FLOOR": len(building.storeys), "ROOF": 1}
    spaces = arch.by_type("IfcSpace")
    assert sorted(s.LongName + " " + s.Name for s in spaces) == sorted(r.name for r in building.rooms)
    for space in spaces:
        storey = ifcopenshell.util.element.get_aggregate(space)
        assert storey.is_a("IfcBuildingStorey")
    site = SiteFrame(FRAME)
    top = max(building.storeys, key=lambda s: s.floor_z)
    roof = next(s for s in arch.by_type("IfcSlab") if s.PredefinedType == "ROOF")
    assert boxes[roof.GlobalId][0][2] == pytest.approx(site.height(top.ceiling_z))


_CLASSES = {  # kind: (file, occurrence class, type class, type predefined type)
    "socket_1gang": ("ELEC.ifc", "IfcFlowTerminal", "IfcOutletType", "POWEROUTLET"),
    "socket_2gang": ("ELEC.ifc", "IfcFlowTerminal", "IfcOutletType", "POWEROUTLET"),
    "socket_3gang": ("ELEC.ifc", "IfcFlowTerminal", "IfcOutletType", "POWEROUTLET"),
    "switch_1gang": ("ELEC.ifc", "IfcFlowTerminal", "IfcLightFixtureType", "NOTDEFINED"),
    "switch_3gang": ("ELEC.ifc", "IfcFlowTerminal", "IfcLightFixtureType", "NOTDEFINED"),
    "extinguisher": ("ARCH.ifc", "IfcFlowTerminal", "IfcFireSuppressionTerminalType", "USERDEFINED"),
    "call_point": ("ARCH.ifc", "IfcDistributionControlElement", "IfcAlarmType", "MANUALPULLBOX"),
    "exit_sign": ("ARCH.ifc", "IfcBuildingElementProxy", "IfcBuildingElementProxyType", "NOTDEFINED"),
    "extinguisher_sign": ("ARCH.ifc", "IfcBuildingElementProxy", "IfcBuildingElementProxyType", "NOTDEFINED"),
    "call_point_sign": ("ARCH.ifc", "IfcBuildingElementProxy", "IfcBuildingElementProxyType", "NOTDEFINED"),
    "smoke_detector": ("ELEC.ifc", "IfcFlowController", "IfcProtectiveDeviceType", "USERDEFINED"),
    "data_outlet": ("ELEC.ifc", "IfcBuildingElementProxy", "IfcBuildingElementProxyType", "NOTDEFINED"),
    "thermostat": ("ELEC.ifc", "IfcDistributionControlElement", None, None),
}


def test_devices_are_exported_as_revit_exports_them(design, models) -> None:
    _, truth = design
    assert {c.kind for c in truth.components} == set(_CLASSES)
    for component in truth.components:
        file, ifc_class, type_class, predefined = _CLASSES[component.kind]
        element = models[file].by_guid(component.global_id)
        assert component.file == file and element.is_a() == ifc_class
        kind = ifcopenshell.util.element.get_type(element)
        assert (kind.is_a() if kind else None) == type_class
        if kind is not None:
            assert kind.PredefinedType == predefined and kind.Name == component.type_name
            assert element.Name == f"{kind.Name}:{element.Tag}"
        assert ifcopenshell.util.element.get_container(element).is_a("IfcBuildingStorey")
    named = {c.kind: models[c.file].by_guid(c.global_id) for c in truth.components}
    assert named["socket_1gang"].Name.startswith("Duplex Receptacle:Standard:")
    assert named["extinguisher"].IsDefinedBy[0].RelatingType.ElementType == "Fire Extinguisher"
    assert ifcopenshell.util.element.get_type(named["call_point"]).Name.startswith("Manual Call Point")
    assert named["exit_sign"].ObjectType == "EXIT_SIGN"
    assert named["extinguisher_sign"].ObjectType == "Fire extinguisher sign"
    assert "3 Gang" in ifcopenshell.util.element.get_type(named["switch_3gang"]).Name
    in_files = {p.GlobalId for m in models.values() for p in m.by_type("IfcElement") if not p.is_a("IfcWall")
                and not p.is_a("IfcSlab")}
    assert in_files == {c.global_id for c in truth.components}, "the truth lists every device and only them"


def test_device_bodies_are_boxes_of_their_size_along_their_face(design, shapes, boxes, example) -> None:
    """Facing or not, each body is a box of the built object's width and height, square to its face, with a
    back box's depth for sockets and switches."""
    _, truth = design
    objects = _objects(example)
    faces = {face.id: face for face in _building(example).faces}
    for component in truth.components:
        assert np.allclose(_centre(boxes, component), component.center, atol=_TOLERANCE_M), component.name
        if component.face is None:
            continue
        _, u, normal = _face_plane(faces[component.face])
        vertices = shapes[component.global_id]
        extents = [float(np.ptp(vertices @ axis)) for axis in (u, np.array([0.0, 0, 1]), normal)]
        if component.truth_id is not None:
            width, height, _ = objects[component.truth_id]["size"]
            np.testing.assert_allclose(extents[:2], [width, height], atol=_TOLERANCE_M)
        assert len(np.unique(np.round(vertices @ normal, 6))) == 2, "square to its face"
        if component.kind.startswith(("socket", "switch")):
            assert 0.04 <= extents[2] <= 0.06


def test_devices_lie_off_their_faces_by_the_planted_distances_from_the_wall_axis(design, models, boxes,
                                                                                  example) -> None:
    _, truth = design
    faces = {face.id: face for face in _building(example).faces}
    wall_of_face = {face: wall for wall in truth.walls for face in wall.faces}
    arch = models["ARCH.ifc"]
    distances = []
    for component in truth.components:
        if component.face is None:  # a smoke detector hangs under the ceiling
            continue
        wall = wall_of_face[component.face]
        axis = ifcopenshell.util.placement.get_local_placement(arch.by_guid(wall.global_id).ObjectPlacement)
        origin, _, normal = _face_plane(faces[component.face])
        centre = _centre(boxes, component)
        from_axis = float((centre - axis[:3, 3]) @ normal)
        off_face = float((centre - origin) @ normal)
        assert from_axis == pytest.approx(component.axis_distance_m, abs=_TOLERANCE_M)
        assert off_face == pytest.approx(from_axis - wall.thickness_m / 2, abs=_TOLERANCE_M)
        assert abs(off_face) >= OFF_FACE_MIN_M - _TOLERANCE_M, "never on the face"
        distances.append(from_axis)
    assert 0.0 < min(distances) and max(distances) <= AXIS_MAX_M + _TOLERANCE_M
    assert 0.045 <= float(np.median(distances)) <= 0.075
    inside = [d for c, d in zip([c for c in truth.components if c.face], distances)
              if d < wall_of_face[c.face].thickness_m / 2]
    assert 0 < len(inside) < len(distances), "some devices inside their wall, some in front"


def test_the_frame_moves_every_device_from_where_it_was_built(design, example, tmp_path: Path) -> None:
    """Against an identity-frame design of the same seed: each device is FRAME · its position there, and a found
    or displaced device is FRAME · its truth centre, moved along its face by `shift_m`, ± a few mm."""
    _, truth = design
    plain = write_federated_design(example, tmp_path, seed=SEED)
    site = SiteFrame(FRAME)
    framed = {c.global_id: c for c in truth.components}
    assert set(framed) == {c.global_id for c in plain.components}
    for component in plain.components:
        np.testing.assert_allclose(framed[component.global_id].center, site.point(np.array(component.center)),
                                   atol=_TOLERANCE_M)
    objects = _objects(example)
    faces = {face.id: face for face in _building(example).faces}
    for component in truth.components:
        if component.truth_id is None:
            continue
        _, u, normal = _face_plane(faces[component.face or ""])
        offset = np.array(component.on_face) - site.point(np.array(objects[component.truth_id]["center"]))
        assert abs(offset @ normal) < _TOLERANCE_M, "on the built object's face plane"
        along, up = float(offset @ u), float(offset[2])
        assert abs(up) <= FOUND_NOISE_M + _TOLERANCE_M
        if component.status == "found":
            assert abs(along) <= FOUND_NOISE_M + _TOLERANCE_M
        else:
            assert abs(along) == pytest.approx(component.shift_m, abs=_TOLERANCE_M)


def test_half_the_devices_face_out_of_their_face_and_half_have_no_facing(design, models) -> None:
    _, truth = design
    facing = [c for c in truth.components if c.facing]
    assert abs(2 * len(facing) - len(truth.components)) <= 1
    for component in truth.components:
        model = models[component.file]
        matrix = ifcopenshell.util.placement.get_local_placement(model.by_guid(component.global_id).ObjectPlacement)
        if component.facing:
            np.testing.assert_allclose(matrix[:3, 2], component.normal, atol=_TOLERANCE_M)
            assert abs(matrix[2, 0]) < _TOLERANCE_M, "X along the face, horizontal"
        else:
            np.testing.assert_allclose(matrix[:3, :3], np.eye(3), atol=_TOLERANCE_M)


def test_planted_deviations(design, example) -> None:
    _, truth = design
    objects = _objects(example)
    site = SiteFrame(FRAME)
    statuses = Counter(c.status for c in truth.components)
    assert statuses["missing"] >= 2 and statuses["displaced"] >= 2 and len(truth.extra) >= 2
    built = [c.truth_id for c in truth.components if c.truth_id is not None]
    assert len(built) == len(set(built)) and sorted([*built, *truth.extra]) == sorted(objects)
    centres = site.point(np.array([obj["center"] for obj in objects.values()]))
    for component in truth.components:
        if component.status == "not_checked":
            assert component.type is None and component.kind in UNCHECKED_KINDS and component.truth_id is None
        else:
            assert component.type == component.kind and component.kind not in UNCHECKED_KINDS
        if component.status == "missing":
            assert component.truth_id is None and component.shift_m is None
            assert np.linalg.norm(centres - component.on_face, axis=1).min() >= CLEARANCE_M - _TOLERANCE_M
            same = [c for c, o in zip(centres, objects.values()) if o["type"] == component.type]
            assert np.linalg.norm(np.array(same) - component.on_face, axis=1).min() >= MISSING_CLEAR_M - 1e-6
        if component.status == "displaced":
            assert SHIFT_M[0] <= (component.shift_m or 0.0) <= SHIFT_M[1]
            same = [site.point(np.array(o["center"])) for key, o in objects.items()
                    if o["type"] == component.type and key != component.truth_id]
            assert min(np.linalg.norm(np.array(same) - component.on_face, axis=1)) >= 1.0


def test_same_seed_same_bytes_other_seed_other_design(design, example, tmp_path: Path) -> None:
    out, truth = design
    again = write_federated_design(example, tmp_path / "again", seed=SEED, frame=FRAME)
    for name in (*FILES, DESIGN_TRUTH_FILE):
        assert (tmp_path / "again" / name).read_bytes() == (out / name).read_bytes(), name
    assert again == truth == read_truth(out / DESIGN_TRUTH_FILE)
    other = write_federated_design(example, tmp_path / "other", seed=SEED + 1, frame=FRAME)
    assert other.extra != truth.extra
    assert {c.global_id for c in other.components}.isdisjoint({c.global_id for c in truth.components})


def test_read_design_gives_the_components_in_world_metres_whatever_the_unit(design) -> None:
    out, truth = design
    expected = {c.global_id: c for c in truth.components}
    for name in FILES:
        read = read_design(out / name, load_library())
        assert len(read.components) >= 20
        for element in read.components:
            np.testing.assert_allclose(element.center, expected[element.global_id].center, atol=1e-5)


@pytest.mark.parametrize("matrix", [np.diag([2.0, 2.0, 2.0, 1.0]), SiteFrame.yawed(0, (0, 0, 0)).matrix[[1, 0, 2, 3]],
                                    np.array([[1, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1.0]])])
def test_a_frame_must_be_a_rotation_about_z_and_a_shift(example, tmp_path: Path, matrix: np.ndarray) -> None:
    with pytest.raises(ValueError, match="frame must"):
        write_federated_design(example, tmp_path, frame=matrix)
    assert not list(tmp_path.iterdir()), "nothing written"


def test_a_terrace_shares_its_levels_and_has_a_slab_and_a_roof_per_house(tmp_path: Path) -> None:
    from examples.building.terrace import terrace_houses

    objects, truths = [], []
    for placed in terrace_houses(2, SEED):  # the truth files `asis example --terrace` writes, without scans
        shifted = house_truth_objects(placed.house, placed.shift)["objects"]
        objects += [{**o, "id": placed.prefix + o["id"]} for o in shifted]
        truths.append(building_truth(placed.house, placed.shift))
    merged = BuildingTruth(storeys=[s for t in truths for s in t.storeys], rooms=[r for t in truths for r in t.rooms],
                           faces=[f for t in truths for f in t.faces], walls=[w for t in truths for w in t.walls])
    atomic.write_text(tmp_path / "example" / "truth.json", json.dumps({"objects": objects}))
    atomic.write_text(tmp_path / "example" / WALLS_TRUTH_FILE, merged.model_dump_json())
    truth = write_federated_design(tmp_path / "example", tmp_path / "design", seed=SEED)
    arch = ifcopenshell.open(str(tmp_path / "design" / "ARCH.ifc"))
    assert sorted(s.Name for s in arch.by_type("IfcBuildingStorey")) == ["Level 1", "Level 2"]
    assert len({s.global_ids["ELEC.ifc"] for s in truth.storeys}) == 2 < len(truth.storeys)
    slabs = arch.by_type("IfcSlab")
    assert Counter(s.PredefinedType for s in slabs) == {"FLOOR": 4, "ROOF": 2}
    settings = ifcopenshell.geom.settings()
    settings.set("use-world-coords", True)
    houses = [np.concatenate([r.polygon for r in t.rooms]) for t in truths]
    for slab in slabs:  # each covers one house, not the gap between them
        x = np.asarray(ifcopenshell.geom.create_shape(settings, slab).geometry.verts).reshape(-1, 3)[:, 0]
        assert sum(x.min() >= h[:, 0].min() - 1e-6 and x.max() <= h[:, 0].max() + 1e-6 for h in houses) == 1


def test_large_federation_has_the_walls_and_components_asked(tmp_path: Path) -> None:
    truth = write_large_federation(tmp_path, walls=60, components=400, seed=3)
    models = {name: ifcopenshell.open(str(tmp_path / name)) for name in FILES}
    walls = models["ARCH.ifc"].by_type("IfcWallStandardCase")
    assert len(walls) == len(truth.walls) and abs(len(walls) - 60) <= 0.02 * 60
    devices = [p for m in models.values() for p in m.by_type("IfcElement") if not p.is_a("IfcWall")
               and not p.is_a("IfcSlab")]
    assert len(devices) == len(truth.components) == 400
    assert len(models["ELEC.ifc"].by_type("IfcBuildingStorey")) >= 1
    assert ifcopenshell.util.unit.calculate_unit_scale(models["ELEC.ifc"]) == pytest.approx(0.3048)
    kinds = Counter(c.kind for c in truth.components)
    assert set(kinds) == set(_CLASSES) and {c.status for c in truth.components} == {"found", "not_checked"}
    objects = json.loads((tmp_path / "truth.json").read_text())["objects"]
    assert sorted(o["id"] for o in objects) == sorted(c.truth_id for c in truth.components if c.truth_id)
    BuildingTruth.model_validate_json((tmp_path / WALLS_TRUTH_FILE).read_text())
    for name, model in models.items():
        logger = ifcopenshell.validate.json_logger()
        ifcopenshell.validate.validate(model, logger)
        assert logger.statements == [], name
    with pytest.raises(ValueError, match="do not fit"):
        write_large_federation(tmp_path / "crowded", walls=8, components=5000)
