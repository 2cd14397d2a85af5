"""What `asis check` derives from a check result: the as-is moves, and the colour under each detection."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.bim.check import CheckResult, as_is_moves, detection_colours
from pipeline.bim.design import Design, DesignElement
from pipeline.models import DetectionsFile
from tests.pipeline.bim.test_ifc import WALLS, _detections


def _element(global_id: str, center: list[float]) -> DesignElement:
    return DesignElement(global_id, "IfcOutlet", None, "socket", np.array(center), None, "socket_1gang")


def test_moves_run_along_the_wall_face_and_extras_are_listed() -> None:
    detections = _detections()
    document = DetectionsFile(walls=WALLS, detections=detections)
    socket, switch = detections[0], detections[1]  # on W1, whose normal is +y
    design = Design("IFC4", [_element("g-socket", list(np.add(socket.center, [0.03, 0.04, -0.02]))),
                             _element("g-switch", list(np.add(switch.center, [-0.4, 0.0, 0.1])))], [])
    row = {"type": "socket_1gang", "d1_mm": 0, "d2_mm": 0}
    result = CheckResult(found=[row | {"global_id": "g-socket", "detection": socket.id}],
                         displaced=[row | {"global_id": "g-switch", "detection": switch.id}], missing=[],
                         extra=[{"detection": detections[2].id, "type": "extinguisher", "center": [0, 0, 0]}],
                         skipped=[])
    moves, extra = as_is_moves(result, design, document)
    assert [g for g, _ in moves] == ["g-socket", "g-switch"]
    np.testing.assert_allclose(moves[0][1], [-0.03, 0.0, 0.02], atol=1e-9)  # 4 cm off the face: dropped
    np.testing.assert_allclose(moves[1][1], [0.4, 0.0, -0.1], atol=1e-9)
    assert [d.id for d in extra] == [detections[2].id]


def test_colour_under_each_box() -> None:
    detections = _detections()
    pixel = 0.005
    image = np.full((int(2.7 / pixel), int(4.0 / pixel), 3), 200, np.uint8)  # W1, row 0 at its top
    socket = detections[0]
    rows = slice(int((2.7 - socket.v - socket.height / 2) / pixel), int((2.7 - socket.v + socket.height / 2) / pixel))
    columns = slice(int((socket.u - socket.width / 2) / pixel), int((socket.u + socket.width / 2) / pixel))
    image[rows, columns] = (250, 20, 30)
    colours = detection_colours(DetectionsFile(walls=WALLS, detections=detections), {"W1": image}, pixel)
    assert colours[socket.id] == pytest.approx((250, 20, 30), abs=1)
    assert colours[detections[1].id] == (200, 200, 200)  # the switch: plain wall
    assert set(colours) == {d.id for d in detections if d.wall == "W1"}  # no image for W2
