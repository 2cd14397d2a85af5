"""USD export: zero UsdValidation errors, Z up in metres, boxes where the detections are, labels and ids."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from pxr import Usd, UsdGeom, UsdSemantics

from pipeline.bim.ifc import stable_guid
from pipeline.bim.usd import validation_errors, write_usd
from pipeline.library import load_library
from tests.pipeline.bim.test_ifc import WALLS, _detections


@pytest.mark.parametrize("suffix", [".usda", ".usdz"])
def test_valid_stage_with_walls_and_elements(tmp_path: Path, suffix: str) -> None:
    texture = np.zeros((54, 80, 3), np.uint8)
    texture[:, :40] = (200, 30, 30)
    rng = np.random.default_rng(0)
    points = (rng.uniform(0, 3, (500, 3)), rng.integers(0, 255, (500, 3)))
    path = tmp_path / f"survey{suffix}"
    write_usd(path, WALLS, _detections(), load_library(), textures={"W1": texture}, points=points,
              project_name="p")
    assert validation_errors(path) == []
    stage = Usd.Stage.Open(str(path))
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z and UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert stage.GetPrimAtPath("/World/Walls/W1").IsA(UsdGeom.Mesh)
    assert len(UsdGeom.Points(stage.GetPrimAtPath("/World/Scan")).GetPointsAttr().Get()) == 500
    cache = UsdGeom.BBoxCache(Usd.TimeCode.Default(), ["default"])
    for detection in _detections():
        prim = stage.GetPrimAtPath(f"/World/Elements/{detection.id.replace('-', '_')}")
        assert prim.GetAttribute("asis:globalId").Get() == stable_guid("p", "element", detection.id)
        assert prim.GetAttribute("asis:status").Get() == "confirmed"
        assert "." in prim.GetAttribute("asis:ifcClass").Get()
        assert list(UsdSemantics.LabelsAPI(prim, "class").GetLabelsAttr().Get()) == [detection.type]
        box = cache.ComputeWorldBound(prim).ComputeAlignedRange()
        size = np.array(box.GetSize())
        centre = np.array(box.GetMidpoint())
        wall = next(w for w in WALLS if w["id"] == detection.wall)
        on_face = centre - np.asarray(wall["normal"]) * (np.asarray(wall["normal"]) @ (centre - detection.center))
        np.testing.assert_allclose(on_face, detection.center, atol=1e-4)
        assert max(size) == pytest.approx(max(detection.width, detection.height,
                                              (size @ np.abs(wall["normal"]))), abs=1e-4)


def test_wrong_suffix_is_a_clear_error(tmp_path: Path) -> None:
    from pipeline.errors import AsisError

    with pytest.raises(AsisError, match="must end in .usda"):
        write_usd(tmp_path / "x.obj", WALLS, [], load_library())


def test_faces_and_elements_carry_storey_room_and_thickness(tmp_path: Path) -> None:
    from tests.pipeline.bim.test_ifc import _building_walls

    walls = _building_walls()
    socket = _detections()[0].model_copy(update={"wall": "W3", "center": (4.12, 1.5, 0.3)})
    path = tmp_path / "building.usda"
    write_usd(path, walls, [socket], load_library(), project_name="p")
    assert validation_errors(path) == []
    stage = Usd.Stage.Open(str(path))
    face = stage.GetPrimAtPath("/World/Walls/W3")
    assert (face.GetAttribute("asis:storey").Get(), face.GetAttribute("asis:room").Get()) == ("S1", "S1-R2")
    assert face.GetAttribute("asis:thickness").Get() == pytest.approx(0.12)
    element = stage.GetPrimAtPath(f"/World/Elements/{socket.id.replace('-', '_')}")
    assert element.GetAttribute("asis:room").Get() == "S1-R2"
    assert not stage.GetPrimAtPath("/World/Walls/W1").GetAttribute("asis:thickness").IsValid()
    assert not face.GetAttribute("asis:building").IsValid(), "a survey of one building names none"
    terrace = tmp_path / "terrace.usda"
    write_usd(terrace, [{**w, "building": "B2"} for w in walls], [socket], load_library(), project_name="p")
    stage = Usd.Stage.Open(str(terrace))
    assert stage.GetPrimAtPath("/World/Walls/W3").GetAttribute("asis:building").Get() == "B2"
    element = stage.GetPrimAtPath(f"/World/Elements/{socket.id.replace('-', '_')}")
    assert element.GetAttribute("asis:building").Get() == "B2"
