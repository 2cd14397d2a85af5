"""Unknown objects confirmed without a type export as `IfcBuildingElementProxy` boxes of their measured size
(valid IFC, 0 issues) and as USD boxes of that size in their scanned colour (0 validation errors)."""

from __future__ import annotations

from pathlib import Path

import ifcopenshell
import ifcopenshell.geom
import ifcopenshell.validate
import numpy as np
import pytest
from pxr import Usd, UsdGeom

from pipeline.bim.ifc import build_ifc, write_ifc
from pipeline.bim.usd import validation_errors, write_usd
from pipeline.library import load_library
from pipeline.models import UNKNOWN, Detection
from tests.pipeline.bim.test_ifc import WALLS, _detections

SIZE = (0.12, 0.08, 0.04)


def _unknown(roll_deg: float = 0.0) -> Detection:
    wall = WALLS[0]
    u, v = 1.7, 1.5
    centre = np.add(wall["origin"], np.multiply(u, wall["u"])) + np.array([0, 0, v])
    return Detection(id="d-unknown", type=UNKNOWN, wall="W1", center=tuple(centre), u=u, v=v, width=SIZE[0],
                     height=SIZE[1], depth=SIZE[2], colour=(40, 90, 160), score=0.9, alpha=0.5, source="depth",
                     status="confirmed", roll_deg=roll_deg)


@pytest.mark.parametrize("schema", ["IFC4", "IFC4X3"])
def test_an_unknown_is_a_proxy_with_its_measured_box(tmp_path: Path, schema: str) -> None:
    path = tmp_path / "survey.ifc"
    write_ifc(path, build_ifc(WALLS, [*_detections(), _unknown()], load_library(), schema=schema,
                              project_name="test"))
    model = ifcopenshell.open(str(path))
    logger = ifcopenshell.validate.json_logger()
    ifcopenshell.validate.validate(model, logger, express_rules=True)
    assert logger.statements == []
    proxy = next(e for e in model.by_type("IfcBuildingElementProxy") if e.Name == UNKNOWN)
    assert proxy.PredefinedType == "USERDEFINED" and proxy.ObjectType == UNKNOWN
    settings = ifcopenshell.geom.settings()
    settings.set("use-world-coords", True)
    vertices = np.asarray(ifcopenshell.geom.create_shape(settings, proxy).geometry.verts).reshape(-1, 3)
    extent = vertices.max(axis=0) - vertices.min(axis=0)  # W1 runs along x, faces +y
    np.testing.assert_allclose(extent, (SIZE[0], SIZE[2], SIZE[1]), atol=1e-6)
    np.testing.assert_allclose(vertices.min(axis=0)[1], WALLS[0]["origin"][1], atol=1e-6)  # on the face


def test_an_unknown_is_a_usd_box_of_its_size_and_colour(tmp_path: Path) -> None:
    path = tmp_path / "survey.usda"
    write_usd(path, WALLS, [*_detections(), _unknown()], load_library(), project_name="p")
    assert validation_errors(path) == []
    stage = Usd.Stage.Open(str(path))
    prim = stage.GetPrimAtPath("/World/Elements/d_unknown")
    size = np.array(UsdGeom.BBoxCache(Usd.TimeCode.Default(), ["default"]).ComputeWorldBound(prim)
                    .ComputeAlignedRange().GetSize())
    np.testing.assert_allclose(size, (SIZE[0], SIZE[2], SIZE[1]), atol=1e-6)
    colour = UsdGeom.Gprim(prim).GetDisplayColorAttr().Get()[0]
    np.testing.assert_allclose(tuple(colour), (40 / 255, 90 / 255, 160 / 255), atol=1e-6)


def _turned_extent(roll_deg: float) -> np.ndarray:
    """The world extent (x, y, z) of the SIZE box turned `roll_deg` on W1 (along x, facing +y)."""
    roll = np.radians(roll_deg)
    return np.array([SIZE[0] * np.cos(roll) + SIZE[1] * np.sin(roll), SIZE[2],
                     SIZE[0] * np.sin(roll) + SIZE[1] * np.cos(roll)])


def test_an_unknown_hung_turned_exports_turned(tmp_path: Path) -> None:
    """The proxy and the USD box carry the measured turn: the right end (seen from the room) lifted."""
    turned = _unknown(roll_deg=30.0)
    path = tmp_path / "survey.ifc"
    write_ifc(path, build_ifc(WALLS, [turned], load_library(), schema="IFC4", project_name="test"))
    model = ifcopenshell.open(str(path))
    logger = ifcopenshell.validate.json_logger()
    ifcopenshell.validate.validate(model, logger, express_rules=True)
    assert logger.statements == []
    proxy = next(e for e in model.by_type("IfcBuildingElementProxy") if e.Name == UNKNOWN)
    settings = ifcopenshell.geom.settings()
    settings.set("use-world-coords", True)
    vertices = np.asarray(ifcopenshell.geom.create_shape(settings, proxy).geometry.verts).reshape(-1, 3)
    np.testing.assert_allclose(vertices.max(axis=0) - vertices.min(axis=0), _turned_extent(30.0), atol=1e-6)
    np.testing.assert_allclose(vertices.mean(axis=0)[[0, 2]], np.asarray(turned.center)[[0, 2]], atol=1e-6)
    highest = vertices[vertices[:, 2].argmax()]
    along = (highest - np.asarray(turned.center)) @ np.asarray(WALLS[0]["u"], float)
    assert along > 0, "counter-clockwise as seen from the room lifts the right end"
    usd = tmp_path / "survey.usda"
    write_usd(usd, WALLS, [turned], load_library(), project_name="p")
    assert validation_errors(usd) == []
    stage = Usd.Stage.Open(str(usd))
    bound = UsdGeom.BBoxCache(Usd.TimeCode.Default(), ["default"]).ComputeWorldBound(
        stage.GetPrimAtPath("/World/Elements/d_unknown"))
    np.testing.assert_allclose(np.array(bound.ComputeAlignedRange().GetSize()), _turned_extent(30.0), atol=1e-6)
