"""Wall and floor finishes in the IFC export: one `IfcCovering` (CLADDING) per finished region of a face, one
(FLOORING) per floor finish region of a storey.

Each covering is the region's rectangles (`WallFinishes`) as a tessellated surface 2 mm in front of its face,
placed in the face's frame, with the finish as its `IfcMaterial` (one per finish, shared), covering its
`IfcWall` (`IfcRelCoversBldgElements`, one per wall), contained where the wall's room is, with our
`ASIS_Finish` pset (finish, confidence, reviewed, area). GlobalIds derive from the project, wall and region, so a
re-export gives the same ids.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import ifcopenshell
import ifcopenshell.api.geometry
import ifcopenshell.api.material
import ifcopenshell.api.owner
import ifcopenshell.api.pset
import ifcopenshell.api.root
import ifcopenshell.guid
import numpy as np

from pipeline.finishes.classes import material_name
from pipeline.finishes.record import FloorFinishes, WallFinishes

FINISH_PSET = "ASIS_Finish"
OFFSET_M = 0.002
"""A covering's surface stands this far in front of its face, so it is drawn over the wall, not in it."""
_CATEGORY: dict[str, str] = {"plaster": "gypsum", "tiles": "ceramic", "wood": "wood", "glass": "glass",
                             "concrete": "concrete", "wallpaper": "paper", "floor_tiles": "ceramic",
                             "parquet": "wood", "carpet": "textile", "vinyl": "plastic",
                             "polished_concrete": "concrete"}


def add_finish_coverings(model: ifcopenshell.file, body, finishes: Sequence[WallFinishes], walls: Sequence[dict],
                         ifc_walls: dict[str, Any], project_name: str, guid) -> list[tuple[Any, str]]:
    """The coverings of every finished region, each with the id of the face it is on.

    Args:
        model: the model being built (`build_ifc`).
        body: its Body representation context.
        finishes: the detections file's finishes, per face.
        walls: the face records (frames), world metres.
        ifc_walls: face id → the IfcWall that face belongs to.
        project_name: seeds the GlobalIds, with `guid(project_name, ...)`.
        guid: the export's stable GlobalId function.
    """
    frames = {wall["id"]: wall for wall in walls}
    materials: dict[str, Any] = {}
    by_wall: dict[int, tuple[Any, list[Any]]] = {}
    out: list[tuple[Any, str]] = []
    for wall_finishes in finishes:
        face = frames.get(wall_finishes.wall)
        if face is None:
            continue
        for region in wall_finishes.regions:
            if not region.rects:
                continue
            covering = _covering(model, body, face, region, project_name, guid)
            _assign_material(model, covering, region.finish, materials)
            host = ifc_walls.get(face["id"])
            if host is not None:
                by_wall.setdefault(host.id(), (host, []))[1].append(covering)
            _pset(model, covering, region, host)
            out.append((covering, face["id"]))
    for host, coverings in by_wall.values():
        model.createIfcRelCoversBldgElements(ifcopenshell.guid.new(),
                                            OwnerHistory=ifcopenshell.api.owner.create_owner_history(model),
                                            RelatingBuildingElement=host, RelatedCoverings=coverings)
    return out


def _covering(model: ifcopenshell.file, body, face: dict, region, project_name: str, guid):
    name = f"{face['id']} {region.finish} {region.id}"
    u, normal = np.asarray(face["u"], float), np.asarray(face["normal"], float)
    return _surface(model, body, name, guid(project_name, "finish", face["id"], str(region.id)), "CLADDING",
                    np.asarray(region.rects, float), np.asarray(face["origin"], float),
                    (u, np.array([0.0, 0.0, 1.0]), normal))


def _surface(model: ifcopenshell.file, body, name: str, global_id: str, predefined_type: str, rects: np.ndarray,
             origin: np.ndarray, axes: tuple[np.ndarray, np.ndarray, np.ndarray]):
    """An IfcCovering of `rects` (n, 4: a0, b0, a1, b1 along the first two of `axes`) `OFFSET_M` along the
    third, placed at `origin` (world metres)."""
    covering = ifcopenshell.api.root.create_entity(model, ifc_class="IfcCovering", name=name,
                                                   predefined_type=predefined_type)
    covering.GlobalId = global_id
    corners = np.stack([rects[:, [0, 1]], rects[:, [2, 1]], rects[:, [2, 3]], rects[:, [0, 3]]], axis=1)
    vertices = np.concatenate([corners.reshape(-1, 2), np.full((4 * len(rects), 1), OFFSET_M)], axis=1)
    faces = np.arange(4 * len(rects)).reshape(-1, 4).tolist()
    shape = ifcopenshell.api.geometry.add_mesh_representation(model, context=body, vertices=[vertices.tolist()],
                                                              faces=[faces])
    ifcopenshell.api.geometry.assign_representation(model, product=covering, representation=shape)
    matrix = np.eye(4)
    matrix[:3, 0], matrix[:3, 1], matrix[:3, 2] = axes
    matrix[:3, 3] = origin
    ifcopenshell.api.geometry.edit_object_placement(model, product=covering, matrix=matrix, is_si=True)
    return covering


def add_floor_coverings(model: ifcopenshell.file, body, floors: Sequence[FloorFinishes], project_name: str, guid
                        ) -> list[tuple[Any, str, tuple[float, float]]]:
    """The coverings (FLOORING) of every floor finish region, each with the id of its storey and the world (x, y)
    its space is looked up at (`region_centre`).

    Each is the region's rectangles on the storey's floor plane, `OFFSET_M` above it, with its finish's
    IfcMaterial and the `ASIS_Finish` pset; the caller contains it in its storey and relates it to the spaces
    it covers.

    Args:
        model: the model being built (`build_ifc`).
        body: its Body representation context.
        floors: the detections file's floors, per storey.
        project_name: seeds the GlobalIds, with `guid(project_name, ...)`.
        guid: the export's stable GlobalId function.
    """
    materials: dict[str, Any] = {}
    out: list[tuple[Any, str, tuple[float, float]]] = []
    axes = (np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0]))
    for floor in floors:
        for region in floor.regions:
            if not region.rects:
                continue
            covering = _surface(model, body, f"{floor.storey} floor {region.finish} {region.id}",
                                guid(project_name, "floor", floor.storey, str(region.id)), "FLOORING",
                                np.asarray(region.rects, float), np.asarray(floor.origin, float), axes)
            _assign_material(model, covering, region.finish, materials)
            _pset(model, covering, region, None)
            out.append((covering, floor.storey, region_centre(floor, region)))
    return out


def region_centre(floor: FloorFinishes, region) -> tuple[float, float]:
    """World (x, y) of the centre of a floor region's largest rectangle: where its space is looked up."""
    x0, y0, x1, y1 = max(region.rects, key=lambda r: (r[2] - r[0]) * (r[3] - r[1]))
    return floor.origin[0] + (x0 + x1) / 2, floor.origin[1] + (y0 + y1) / 2


def _assign_material(model: ifcopenshell.file, covering, finish: str, materials: dict[str, Any]) -> None:
    """The finish's IfcMaterial on `covering`, made on first use and kept in `materials` (one per finish)."""
    if finish not in materials:
        materials[finish] = ifcopenshell.api.material.add_material(model, name=material_name(finish),
                                                                   category=_CATEGORY[finish])
    ifcopenshell.api.material.assign_material(model, products=[covering], type="IfcMaterial",
                                              material=materials[finish])


def _pset(model: ifcopenshell.file, covering, region, host) -> None:
    pset = ifcopenshell.api.pset.add_pset(model, product=covering, name=FINISH_PSET)
    ifcopenshell.api.pset.edit_pset(model, pset=pset, properties={
        "Finish": region.finish, "Confidence": float(region.confidence), "Reviewed": bool(region.reviewed),
        "AreaM2": float(region.area_m2), "RegionId": int(region.id),
        "HostWallGlobalId": host.GlobalId if host is not None else ""})
