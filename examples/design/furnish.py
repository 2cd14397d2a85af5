"""The example's furniture and mounted distractors added to a design file, as a designer who models them would.

The federated design (`examples.design.federated`) holds the devices of a schedule only; Scan-vs-BIM by size
(`pipeline.bim.objects`) needs designed furniture and proxies. `furnish` adds the truth's free-standing
objects as IfcFurnishingElement boxes and its `unknown` mounted objects as IfcBuildingElementProxy boxes standing
out of their face, each in the storey under its foot (ifcopenshell.api), moved by the design's frame.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import ifcopenshell
import ifcopenshell.api.geometry
import ifcopenshell.api.root
import ifcopenshell.api.spatial
import ifcopenshell.util.representation
import numpy as np

from pipeline.bim.ifc import write_ifc

_BOX_FACES = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]
_STOREY_SLACK_M = 0.3


def design_box(obj: dict, frame: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """A truth object's box in the design frame: centre (3,) metres, size along its own x, y and Z (3,), yaw
    (degrees). An unknown's box stands out of its face by its depth (its truth centre is on the face), its x
    along the face."""
    rotation, shift = frame[:3, :3], frame[:3, 3]
    turn = float(np.degrees(np.arctan2(frame[1, 0], frame[0, 0])))
    if obj.get("box") is not None:
        box = obj["box"]
        return rotation @ np.asarray(box["center"]) + shift, np.asarray(box["size"], float), box["yaw_deg"] + turn
    width, height, depth = obj["size"]
    normal = rotation @ np.asarray(obj["normal"], float)
    centre = rotation @ np.asarray(obj["center"], float) + shift + normal * depth / 2
    return centre, np.array([width, depth, height]), float(np.degrees(np.arctan2(-normal[0], normal[1])))


def furnish(path: Path, objects: list[dict], frame: np.ndarray) -> dict[str, str]:
    """Add `objects` (truth records with a `box`, or `unknown` ones with `normal` and `size`) to the IFC at
    `path`, rewritten in place; returns each one's GlobalId by truth id."""
    model = ifcopenshell.open(str(path))
    body = ifcopenshell.util.representation.get_context(model, "Model", "Body", "MODEL_VIEW")
    assert body is not None  # the federated design's export made it
    storeys: list[Any] = sorted(model.by_type("IfcBuildingStorey"), key=lambda s: s.Elevation)
    corners = np.array([[(k >> 2) & 1, (k >> 1) & 1, k & 1] for k in range(8)], float) - 0.5
    written = {}
    for obj in objects:
        centre, size, yaw = design_box(obj, frame)
        standing = obj.get("box") is not None
        element = ifcopenshell.api.root.create_entity(
            model, ifc_class="IfcFurnishingElement" if standing else "IfcBuildingElementProxy", name=obj["type"])
        turn = np.radians(yaw)
        rotation = np.array([[np.cos(turn), -np.sin(turn), 0.0], [np.sin(turn), np.cos(turn), 0.0], [0.0, 0.0, 1.0]])
        shape = ifcopenshell.api.geometry.add_mesh_representation(
            model, context=body, vertices=[((corners * size) @ rotation.T).tolist()], faces=[_BOX_FACES])
        ifcopenshell.api.geometry.assign_representation(model, product=element, representation=shape)
        foot = centre[2] - size[2] / 2
        under = [s for s in storeys if s.Elevation <= foot + _STOREY_SLACK_M]
        ifcopenshell.api.spatial.assign_container(model, products=[element], relating_structure=(under or storeys)[-1])
        matrix = np.eye(4)
        matrix[:3, 3] = centre
        ifcopenshell.api.geometry.edit_object_placement(model, product=element, matrix=matrix, is_si=True)
        written[obj["id"]] = element.GlobalId
    write_ifc(path, model)
    return written
