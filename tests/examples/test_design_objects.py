"""Scan-vs-BIM by size on the example building's federated design (IFC2X3, in a site frame), its architecture
model furnished (`examples.design.furnish`) with the truth's free-standing objects as IfcFurnishingElement and
its unknown mounted objects as proxies, with planted deviations (one 8 cm taller, one not designed, one
designed but not built)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from examples.building.house_truth import WALLS_TRUTH_FILE
from examples.design import write_federated_design
from examples.design.built import built_detections
from examples.design.furnish import design_box, furnish
from pipeline.bim.check import check
from pipeline.bim.federation import read_federation
from pipeline.bim.objects import OBJECT_REACH_M
from pipeline.geometry import WallFrame
from pipeline.library import load_library
from pipeline.models import UNKNOWN, BuildingTruth, Detection, OrientedBox
from tests.examples.test_design import FRAME, _write_example


def _scanned(walls: BuildingTruth, objects: list[dict]) -> list[Detection]:
    """The truth's free-standing and unknown objects as confirmed detections in the design frame."""
    rotation, shift = FRAME[:3, :3], FRAME[:3, 3]
    faces = {face.id: face for face in walls.faces}
    found = []
    for obj in objects:
        centre, size, yaw = design_box(obj, FRAME)
        common = {"id": obj["id"], "type": obj["type"], "score": 1.0, "alpha": 1.0, "source": "both",
                  "status": "confirmed"}
        if obj.get("box") is not None:
            box = OrientedBox(center=tuple(centre), size=tuple(size), yaw_deg=(yaw + 180) % 360 - 180)
            found.append(Detection(**common, wall=None, center=box.center, u=0.0, v=0.0, width=size[0],
                                   height=size[2], box=box))
            continue
        face = faces[obj["wall"]]
        frame = WallFrame.from_wall({"origin": list(rotation @ np.asarray(face.origin) + shift),
                                     "u": list(rotation @ np.asarray(face.u)), "v": [0, 0, 1],
                                     "normal": list(rotation @ np.asarray(face.normal))})
        on_face = rotation @ np.asarray(obj["center"], float) + shift
        along, up, _ = frame.to_wall(on_face)
        found.append(Detection(**common, wall=face.id, center=tuple(on_face), u=float(along), v=float(up),
                               width=size[0], height=size[2], depth=size[1]))
    return found


def _apart(objects: list[dict], reach_m: float) -> list[dict]:
    """Free-standing objects with no other of `objects` within `reach_m`: a deviation planted at one
    cannot pair with a neighbour."""
    centres = np.array([o["center"] for o in objects], float)
    return [o for k, o in enumerate(objects) if o.get("box") is not None
            and np.sort(np.linalg.norm(centres - centres[k], axis=1))[1] > reach_m]


def test_the_example_design_furnished_reports_each_planted_deviation(tmp_path: Path) -> None:
    example = _write_example(tmp_path / "example", 0)
    out = tmp_path / "design"
    truth = write_federated_design(example, out, seed=0, frame=FRAME)
    objects = json.loads((example / "truth.json").read_text())["objects"]
    measured = [o for o in objects if o.get("box") is not None or o["type"] == UNKNOWN]
    assert sum(o["type"] == UNKNOWN for o in measured) >= 5 and sum(o.get("box") is not None for o in measured) >= 10
    taller, undesigned, unbuilt = _apart(measured, OBJECT_REACH_M + 0.1)[:3]
    designed = [dict(o) for o in measured if o is not undesigned]
    tall = next(o for o in designed if o["id"] == taller["id"])
    size = [*tall["box"]["size"][:2], tall["box"]["size"][2] + 0.08]
    centre = [*tall["box"]["center"][:2], tall["box"]["center"][2] + 0.04]
    tall["box"] = tall["box"] | {"size": size, "center": centre}
    global_ids = furnish(out / "ARCH.ifc", designed, FRAME)
    walls = BuildingTruth.model_validate_json((example / WALLS_TRUTH_FILE).read_text())
    detections = built_detections(walls, objects, FRAME)
    detections.detections += [d for d in _scanned(walls, measured) if d.id != unbuilt["id"]]
    design = read_federation([out / "ARCH.ifc", out / "ELEC.ifc"], load_library())
    report = check(design, detections).report()["objects"]
    mismatched = {row["detection"]: row for row in report["size_mismatched"]}
    assert set(mismatched) == {taller["id"]}
    assert mismatched[taller["id"]]["size_difference_mm"][2] == pytest.approx(-80.0, abs=1.0)
    assert [row["detection"] for row in report["missing_from_design"]] == [undesigned["id"]]
    # the design's data outlets (proxies of no library type) were never built: not found in the scan either
    outlets = {c.global_id for c in truth.components if c.ifc_class == "IfcBuildingElementProxy"
               and c.status == "not_checked"}
    assert outlets, "the example designs data outlets as proxies"
    assert {row["global_id"] for row in report["not_found_in_scan"]} == outlets | {global_ids[unbuilt["id"]]}
    matched = {row["detection"]: row for row in report["matched"]}
    assert set(matched) == {o["id"] for o in measured} - {taller["id"], undesigned["id"], unbuilt["id"]}
    assert all(row["global_id"] == global_ids[key] for key, row in matched.items())
    assert max(np.abs(row["size_difference_mm"]).max() for row in matched.values()) <= 1.0
    assert max(row["distance_mm"] for row in matched.values()) <= 1.0
    assert {row["ifc_class"] for row in matched.values()} == {"IfcFurnishingElement", "IfcBuildingElementProxy"}
