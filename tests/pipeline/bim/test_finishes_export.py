"""Wall finishes in the exports: an IfcCovering per region with its material, valid with zero issues and on its
face; USD meshes bound to one material per finish, zero validation errors."""

from __future__ import annotations

from pathlib import Path

import ifcopenshell
import ifcopenshell.geom
import ifcopenshell.util.element
import ifcopenshell.validate
import numpy as np
import pytest
from pxr import Usd, UsdSemantics, UsdShade

from pipeline.bim.finishes import FINISH_PSET, OFFSET_M
from pipeline.bim.ifc import build_ifc, write_ifc
from pipeline.bim.usd import validation_errors, write_usd
from pipeline.finishes.record import FinishRegionRecord, FloorFinishes, WallFinishes
from pipeline.geometry import WallFrame
from pipeline.library import load_library
from tests.pipeline.bim.test_ifc import WALLS, _detections

FINISHES = [
    WallFinishes(wall="W1", cell_size_m=0.02, regions=[
        FinishRegionRecord(id=1, finish="wood", confidence=0.91, area_m2=4.0, rects=[(0.0, 0.0, 4.0, 1.0)]),
        FinishRegionRecord(id=2, finish="plaster", confidence=0.8, area_m2=6.8,
                           rects=[(0.0, 1.0, 4.0, 1.6), (0.0, 1.6, 1.0, 2.2), (2.0, 1.6, 4.0, 2.2),
                                  (0.0, 2.2, 4.0, 2.7)]),
        FinishRegionRecord(id=3, finish="glass", confidence=0.7, area_m2=0.6, reviewed=True,
                           rects=[(1.0, 1.6, 2.0, 2.2)])]),
    WallFinishes(wall="W2", cell_size_m=0.02, regions=[
        FinishRegionRecord(id=1, finish="tiles", confidence=0.95, area_m2=8.1, rects=[(0.0, 0.0, 3.0, 2.7)])]),
]


@pytest.fixture(params=["IFC4", "IFC4X3"])
def model(request, tmp_path: Path) -> ifcopenshell.file:
    path = tmp_path / "finishes.ifc"
    write_ifc(path, build_ifc(WALLS, _detections(), load_library(), schema=request.param, project_name="f",
                              finishes=FINISHES))
    return ifcopenshell.open(str(path))


def test_coverings_validate_with_zero_issues(model: ifcopenshell.file) -> None:
    logger = ifcopenshell.validate.json_logger()
    ifcopenshell.validate.validate(model, logger, express_rules=True)
    assert logger.statements == []


def test_one_covering_per_region_with_its_material_and_wall(model: ifcopenshell.file) -> None:
    coverings = model.by_type("IfcCovering")
    assert len(coverings) == 4 and all(c.PredefinedType == "CLADDING" for c in coverings)
    materials = {c.Name: ifcopenshell.util.element.get_material(c).Name for c in coverings}
    assert materials == {"W1 wood 1": "Wood panelling", "W1 plaster 2": "Painted plaster", "W1 glass 3": "Glass",
                         "W2 tiles 1": "Ceramic tiles"}
    assert len(model.by_type("IfcMaterial")) == 4
    covers = model.by_type("IfcRelCoversBldgElements")
    assert len(covers) == 2 and all(rel.RelatingBuildingElement.is_a("IfcWall") for rel in covers)
    assert sorted(len(rel.RelatedCoverings) for rel in covers) == [1, 3]
    glass = next(c for c in coverings if c.Name == "W1 glass 3")
    pset = ifcopenshell.util.element.get_psets(glass)[FINISH_PSET]
    assert pset["Finish"] == "glass" and pset["Reviewed"] is True and pset["Confidence"] == pytest.approx(0.7)
    assert ifcopenshell.util.element.get_container(glass) is not None


def test_covering_surfaces_lie_on_their_face(model: ifcopenshell.file) -> None:
    settings = ifcopenshell.geom.settings()
    settings.set("use-world-coords", True)
    for covering in model.by_type("IfcCovering"):
        wall_id, finish, region_id = covering.Name.split()
        wall = next(w for w in WALLS if w["id"] == wall_id)
        region = next(r for f in FINISHES if f.wall == wall_id for r in f.regions if r.id == int(region_id))
        shape = ifcopenshell.geom.create_shape(settings, covering)
        vertices = np.asarray(shape.geometry.verts, float).reshape(-1, 3)
        s, t, depth = WallFrame.from_wall(wall).to_wall(vertices)
        np.testing.assert_allclose(depth, OFFSET_M, atol=1e-6)
        rects = np.asarray(region.rects)
        assert s.min() == pytest.approx(rects[:, 0].min()) and s.max() == pytest.approx(rects[:, 2].max())
        assert t.min() == pytest.approx(rects[:, 1].min()) and t.max() == pytest.approx(rects[:, 3].max())


def test_no_finishes_no_coverings() -> None:
    model = build_ifc(WALLS, _detections(), load_library(), project_name="f")
    assert not model.by_type("IfcCovering") and not model.by_type("IfcMaterial")


def test_usd_finish_meshes_bound_to_their_materials(tmp_path: Path) -> None:
    path = tmp_path / "finishes.usda"
    write_usd(path, WALLS, _detections(), load_library(), project_name="f", finishes=FINISHES)
    assert validation_errors(path) == []
    stage = Usd.Stage.Open(str(path))
    glass = stage.GetPrimAtPath("/World/Finishes/W1/glass_3")
    assert glass.IsValid() and glass.GetAttribute("asis:reviewed").Get() is True
    bound, _ = UsdShade.MaterialBindingAPI(glass).ComputeBoundMaterial()
    assert str(bound.GetPath()) == "/World/Materials/Finish_glass"
    assert list(UsdSemantics.LabelsAPI(glass, "class").GetLabelsAttr().Get()) == ["glass"]
    plaster = stage.GetPrimAtPath("/World/Finishes/W1/plaster_2")
    points = np.asarray(plaster.GetAttribute("points").Get())
    assert len(points) == 16
    _, _, depth = WallFrame.from_wall(WALLS[0]).to_wall(points.astype(float))
    np.testing.assert_allclose(depth, OFFSET_M, atol=1e-5)
    materials = [p.GetName() for p in stage.GetPrimAtPath("/World/Materials").GetChildren()]
    assert sorted(materials) == ["Finish_glass", "Finish_plaster", "Finish_tiles", "Finish_wood"]


ROOM = [{**wall, "storey": "S1", "room": "S1-R1"} for wall in [
    {"id": "W1", "origin": [4.0, 0.0, 0.0], "u": [-1.0, 0.0, 0.0], "normal": [0.0, 1.0, 0.0], "width": 4.0,
     "height": 2.7},
    {"id": "W2", "origin": [0.0, 0.0, 0.0], "u": [0.0, 1.0, 0.0], "normal": [1.0, 0.0, 0.0], "width": 3.0,
     "height": 2.7},
    {"id": "W3", "origin": [0.0, 3.0, 0.0], "u": [1.0, 0.0, 0.0], "normal": [0.0, -1.0, 0.0], "width": 4.0,
     "height": 2.7},
    {"id": "W4", "origin": [4.0, 3.0, 0.0], "u": [0.0, -1.0, 0.0], "normal": [-1.0, 0.0, 0.0], "width": 3.0,
     "height": 2.7}]]
FLOORS = [FloorFinishes(storey="S1", origin=(-0.05, -0.05, 0.0), cell_size_m=0.02, regions=[
    FinishRegionRecord(id=1, finish="parquet", confidence=0.9, area_m2=8.85, rects=[(0.05, 0.05, 3.0, 3.05)]),
    FinishRegionRecord(id=2, finish="carpet", confidence=0.8, area_m2=3.0, rects=[(3.0, 0.05, 4.05, 3.05)])])]


@pytest.fixture(params=["IFC4", "IFC4X3"])
def floored(request, tmp_path: Path) -> ifcopenshell.file:
    path = tmp_path / "floors.ifc"
    write_ifc(path, build_ifc(ROOM, [], load_library(), schema=request.param, project_name="f", finishes=FINISHES,
                              floors=FLOORS))
    return ifcopenshell.open(str(path))


def test_floor_coverings_validate_with_zero_issues(floored: ifcopenshell.file) -> None:
    logger = ifcopenshell.validate.json_logger()
    ifcopenshell.validate.validate(floored, logger, express_rules=True)
    assert logger.statements == []


def test_one_flooring_per_floor_region_in_its_storey_covering_its_space(floored: ifcopenshell.file) -> None:
    flooring = [c for c in floored.by_type("IfcCovering") if c.PredefinedType == "FLOORING"]
    assert sorted(c.Name for c in flooring) == ["S1 floor carpet 2", "S1 floor parquet 1"]
    materials = {c.Name: ifcopenshell.util.element.get_material(c).Name for c in flooring}
    assert materials == {"S1 floor parquet 1": "Wood parquet", "S1 floor carpet 2": "Carpet"}
    for covering in flooring:
        container = ifcopenshell.util.element.get_container(covering)
        assert container.is_a("IfcBuildingStorey")
    covers = floored.by_type("IfcRelCoversSpaces")
    assert len(covers) == 1 and covers[0].RelatingSpace.Name == "S1-R1"
    assert {c.Name for c in covers[0].RelatedCoverings} == {c.Name for c in flooring}
    carpet = next(c for c in flooring if "carpet" in c.Name)
    assert ifcopenshell.util.element.get_psets(carpet)[FINISH_PSET]["Finish"] == "carpet"


def test_floor_covering_surfaces_lie_on_their_floor(floored: ifcopenshell.file) -> None:
    settings = ifcopenshell.geom.settings()
    settings.set("use-world-coords", True)
    for covering in (c for c in floored.by_type("IfcCovering") if c.PredefinedType == "FLOORING"):
        region = next(r for r in FLOORS[0].regions if r.id == int(covering.Name.split()[-1]))
        vertices = np.asarray(ifcopenshell.geom.create_shape(settings, covering).geometry.verts).reshape(-1, 3)
        np.testing.assert_allclose(vertices[:, 2], OFFSET_M, atol=1e-6)
        x0, y0, x1, y1 = region.rects[0]
        assert vertices[:, 0].min() == pytest.approx(x0 - 0.05) and vertices[:, 0].max() == pytest.approx(x1 - 0.05)
        assert vertices[:, 1].min() == pytest.approx(y0 - 0.05) and vertices[:, 1].max() == pytest.approx(y1 - 0.05)


def test_usd_floor_meshes_bound_to_their_materials(tmp_path: Path) -> None:
    path = tmp_path / "floors.usda"
    write_usd(path, ROOM, [], load_library(), project_name="f", floors=FLOORS)
    assert validation_errors(path) == []
    stage = Usd.Stage.Open(str(path))
    carpet = stage.GetPrimAtPath("/World/Floors/S1/carpet_2")
    assert carpet.IsValid()
    bound, _ = UsdShade.MaterialBindingAPI(carpet).ComputeBoundMaterial()
    assert str(bound.GetPath()) == "/World/Materials/Finish_carpet"
    assert list(UsdSemantics.LabelsAPI(carpet, "class").GetLabelsAttr().Get()) == ["carpet"]
    points = np.asarray(carpet.GetAttribute("points").Get(), float)
    np.testing.assert_allclose(points[:, 2], OFFSET_M, atol=1e-6)
    assert points[:, 0].min() == pytest.approx(2.95) and points[:, 0].max() == pytest.approx(4.0)
