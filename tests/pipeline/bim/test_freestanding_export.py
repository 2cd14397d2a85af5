"""Free-standing objects in IFC and USD: their class, their box as body where the detection says, in their storey;
zero validation issues / errors."""

from __future__ import annotations

import json
from pathlib import Path

import ifcopenshell
import ifcopenshell.geom
import ifcopenshell.util.element
import ifcopenshell.validate
import numpy as np
import pytest
from pxr import Usd, UsdGeom

from pipeline.bim.ifc import build_ifc, write_ifc
from pipeline.bim.usd import validation_errors, write_usd
from pipeline.library import Library, load_library
from pipeline.models import Detection, OrientedBox
from tests.pipeline.bim.test_ifc import _building_walls

BOX = OrientedBox(center=(2.0, 1.0, 0.45), size=(0.5, 0.4, 0.9), yaw_deg=30.0)


def _library(folder: Path, *also: dict) -> Library:
    """A cabinet (free-standing) and a socket, and the entries `also` gives."""
    folder.mkdir()
    (folder / "library.json").write_text(json.dumps({"objects": [
        {"name": "cabinet", "ifc_class": "IfcFurniture", "predefined_type": "FILECABINET", "size_mm": [500, 900, 400],
         "free_standing": True},
        {"name": "socket", "ifc_class": "IfcOutlet", "predefined_type": "POWEROUTLET", "size_mm": [80, 80, 9],
         "depth": "socket.npy"}, *also]}))
    np.save(folder / "socket.npy", np.full((16, 16), 9.0, np.float32))
    return load_library(folder)


def _cabinet(storey: str = "S1") -> Detection:
    return Detection(id="d-free", type="cabinet", wall=None, center=BOX.center, u=0.0, v=0.0, width=0.5, height=0.9,
                     score=0.8, alpha=0.0, source="depth", status="confirmed", storey=storey, room="S1-R1", box=BOX)


@pytest.mark.parametrize("schema", ["IFC4", "IFC4X3"])
def test_ifc_furnishing_in_its_storey_with_its_box(tmp_path: Path, schema: str) -> None:
    path = tmp_path / "free.ifc"
    write_ifc(path, build_ifc(_building_walls(), [_cabinet()], _library(tmp_path / "lib"), schema=schema))
    model = ifcopenshell.open(str(path))
    logger = ifcopenshell.validate.json_logger()
    ifcopenshell.validate.validate(model, logger, express_rules=True)
    assert logger.statements == []
    (element,) = model.by_type("IfcFurniture")
    assert ifcopenshell.util.element.get_predefined_type(element) == "FILECABINET"
    container = ifcopenshell.util.element.get_container(element)
    assert container.is_a("IfcBuildingStorey") and container.Name == "S1"
    settings = ifcopenshell.geom.settings()
    settings.set("use-world-coords", True)
    vertices = np.asarray(ifcopenshell.geom.create_shape(settings, element).geometry.verts).reshape(-1, 3)
    np.testing.assert_allclose(vertices.mean(axis=0), BOX.center, atol=1e-3)
    turn = np.radians(BOX.yaw_deg)
    along = (vertices[:, :2] - BOX.center[:2]) @ np.array([[np.cos(turn), -np.sin(turn)], [np.sin(turn), np.cos(turn)]])
    np.testing.assert_allclose(along.max(axis=0) - along.min(axis=0), BOX.size[:2], atol=1e-3)
    assert np.ptp(vertices[:, 2]) == pytest.approx(BOX.size[2], abs=1e-3)


def test_usd_free_standing_box_where_the_detection_is(tmp_path: Path) -> None:
    path = tmp_path / "free.usda"
    write_usd(path, _building_walls(), [_cabinet()], _library(tmp_path / "lib"), project_name="p")
    assert validation_errors(path) == []
    stage = Usd.Stage.Open(str(path))
    prim = stage.GetPrimAtPath("/World/Elements/d_free")
    corners = UsdGeom.BBoxCache(Usd.TimeCode.Default(), ["default"]).ComputeWorldBound(prim).ComputeAlignedRange()
    np.testing.assert_allclose(np.array(corners.GetMidpoint()), BOX.center, atol=1e-4)
    assert prim.GetAttribute("asis:storey").Get() == "S1"
