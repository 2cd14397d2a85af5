"""IFC export of surveyed walls and components, written through `ifcopenshell.api` calls.

Faces are grouped by building (an `IfcBuilding` each when a survey holds several, as a terrace does), storey (an
`IfcBuildingStorey` each, at the height of its lowest floor) and room (an
`IfcSpace`, its outline extruded to the ceiling); the faces of one partition seen from both rooms become one
`IfcWall` as thick as measured between them, a face seen from one side an `IfcWall` behind it
(`pipeline.bim.structure`). Each component gets its library class and predefined type (IFC4 has no IfcSign:
signs become IfcBuildingElementProxy USERDEFINED "SAFETYSIGN"), placed on the wall face with a box body of
its size, contained in its room's space (its storey when the room is unknown), connected to its wall
(IfcRelConnectsElements), grouped in an IfcGroup "AS_IS_SURVEY", with the standard pset's Status EXISTING
and our own pset `ASIS_Survey`. Wall finishes become an IfcCovering per region with its IfcMaterial
(`pipeline.bim.finishes`). A free-standing object (no wall) gets its library class (`IfcFurniture`, …) with its
oriented box as body, contained in its storey. GlobalIds derive from the project name and the detection id, so
exporting the same project again gives the same ids.
"""

from __future__ import annotations

import io
import uuid
import zipfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Literal, get_args

import cv2
import ifcopenshell
import ifcopenshell.api.aggregate
import ifcopenshell.api.context
import ifcopenshell.api.geometry
import ifcopenshell.api.group
import ifcopenshell.api.owner
import ifcopenshell.api.project
import ifcopenshell.api.pset
import ifcopenshell.api.root
import ifcopenshell.api.spatial
import ifcopenshell.api.unit
import ifcopenshell.guid
import ifcopenshell.util.placement
import ifcopenshell.util.pset
import ifcopenshell.util.representation
import ifcopenshell.util.unit
import numpy as np

from pipeline import atomic
from pipeline.bim.finishes import add_finish_coverings, add_floor_coverings
from pipeline.bim.structure import PhysicalWall, StoreyPlan, plan_storeys, room_footprint
from pipeline.contained import preload, run_contained
from pipeline.errors import AsisError, first_line
from pipeline.finishes.record import FloorFinishes, WallFinishes
from pipeline.library import Library
from pipeline.models import Detection, OrientedBox

SURVEY_PSET = "ASIS_Survey"
SURVEY_GROUP = "AS_IS_SURVEY"
Schema = Literal["IFC4", "IFC4X3"]
SCHEMAS: tuple[Schema, ...] = get_args(Schema)
_USERDEFINED_NAMES = {"IfcFireSuppressionTerminal": "FIREEXTINGUISHER", "IfcSign": "SAFETYSIGN"}
_NAMESPACE = uuid.UUID("5f0c5a4e-8f0b-4b7e-9b4a-6173697301aa")
preload(__name__, "pipeline.bim.design")  # the design copies are built in a child (see `add_into`)


def stable_guid(*parts: str) -> str:
    """A compressed IFC GlobalId that depends only on `parts`."""
    return ifcopenshell.guid.compress(uuid.uuid5(_NAMESPACE, "|".join(parts)).hex)


def ifc_class_for(kind: str, library: Library, schema: str) -> tuple[str, str, str | None]:
    """(class, predefined type, ObjectType) of a detection type in `schema` (a schema identifier)."""
    entry = library.entry(kind)
    if entry is None:
        return "IfcBuildingElementProxy", "USERDEFINED", kind
    ifc_class, predefined = entry.ifc_class, entry.predefined_type
    if ifc_class == "IfcSign" and schema.startswith("IFC4") and not schema.startswith("IFC4X3"):
        return "IfcBuildingElementProxy", "USERDEFINED", "SAFETYSIGN"
    try:
        ifcopenshell.ifcopenshell_wrapper.schema_by_name(schema).declaration_by_name(ifc_class)
    except (RuntimeError, KeyError):
        return "IfcBuildingElementProxy", "USERDEFINED", kind
    object_type = _USERDEFINED_NAMES.get(ifc_class, kind.upper()) if predefined == "USERDEFINED" else None
    return ifc_class, predefined, object_type


def build_ifc(walls: Sequence[dict], detections: Sequence[Detection], library: Library, *,
              schema: Schema = "IFC4", project_name: str = "asis survey",
              finishes: Sequence[WallFinishes] = (), floors: Sequence[FloorFinishes] = ()) -> ifcopenshell.file:
    """An IFC model of the surveyed walls and components (see the module docstring for what each becomes).

    Args:
        walls: Wall records of a detections file (DESIGN.md §4.4): `id`, `origin` (3,) world metres of the
            wall's bottom-left corner, unit vectors `u` (3,) along and `normal` (3,) out of the face, `width`
            and `height` in metres. Each becomes an `IfcWall` 0.1 m thick behind its face.
        detections: The components to export (whatever their review status), each on the wall `wall` of
            `walls`, with `center` (3,) world metres on the face and `width`, `height` in metres.
        library: Gives each detection type its IFC class, predefined type and depth (`size_mm[2]`).
        schema: "IFC4" or "IFC4X3".
        project_name: Names the IfcProject and seeds every GlobalId, so the same project exported twice
            gives the same ids.
        finishes: Finish regions per face (a detections file's `finishes`): each becomes an IfcCovering with
            its IfcMaterial, covering the face's IfcWall (`pipeline.bim.finishes`).
        floors: Floor finish regions per storey (a detections file's `floors`): each becomes an IfcCovering
            (FLOORING) with its IfcMaterial, contained in its storey and covering the IfcSpace it lies in.

    Returns:
        The model, in metres, with one site, an IfcBuilding per building the walls are in (one when they
        name none) and their storeys; write it with `write_ifc`.

    Raises:
        AsisError: `schema` is not one of `SCHEMAS`.
    """
    if schema not in SCHEMAS:
        raise AsisError(f"unsupported IFC schema {schema!r}; use one of {', '.join(SCHEMAS)}")
    model = ifcopenshell.api.project.create_file(version=schema)
    project = ifcopenshell.api.root.create_entity(model, ifc_class="IfcProject", name=project_name)
    project.GlobalId = stable_guid(project_name, "project")
    metre = ifcopenshell.api.unit.add_si_unit(model, unit_type="LENGTHUNIT")
    square = ifcopenshell.api.unit.add_si_unit(model, unit_type="AREAUNIT")
    cubic = ifcopenshell.api.unit.add_si_unit(model, unit_type="VOLUMEUNIT")
    ifcopenshell.api.unit.assign_unit(model, units=[metre, square, cubic])
    model_context = ifcopenshell.api.context.add_context(model, context_type="Model")
    body = ifcopenshell.api.context.add_context(model, context_type="Model", context_identifier="Body",
                                               target_view="MODEL_VIEW", parent=model_context)
    site = _spatial(model, "IfcSite", "Site", project_name)
    ifcopenshell.api.aggregate.assign_object(model, products=[site], relating_object=project)
    plans = plan_storeys(walls)
    if not plans:
        plans = [StoreyPlan(None, 0.0)]
    buildings = {key: _building(model, key, project_name)  # in the walls' order: B1, B2…
                 for key in dict.fromkeys([wall.get("building") for wall in walls] or [None])}
    ifcopenshell.api.aggregate.assign_object(model, products=list(buildings.values()), relating_object=site)
    storeys: list[Any] = []
    spaces: dict[str, Any] = {}
    ifc_walls: dict[str, Any] = {}
    for plan in plans:
        storey = _storey(model, plan, project_name)
        storeys.append(storey)
        rooms = [_space(model, body, storey, plan, room, faces, project_name) for room, faces in plan.rooms.items()]
        if rooms:
            ifcopenshell.api.aggregate.assign_object(model, products=rooms, relating_object=storey)
        spaces.update(zip(plan.rooms, rooms))
        elements = [_wall(model, body, wall, project_name) for wall in plan.walls]
        for wall, element in zip(plan.walls, elements):
            ifc_walls.update({face["id"]: element for face in wall.faces})
        if elements:
            ifcopenshell.api.spatial.assign_container(model, products=elements, relating_structure=storey)
    for key, building in buildings.items():
        ifcopenshell.api.aggregate.assign_object(
            model, products=[storey for storey, plan in zip(storeys, plans) if plan.building == key],
            relating_object=building)
    storey_of = {face["id"]: storeys[k] for k, plan in enumerate(plans) for wall in plan.walls for face in wall.faces}
    room_of: dict[str, str] = {wall["id"]: wall["room"] for wall in walls if wall.get("room") is not None}
    storey_by_id = {plan.id: storeys[k] for k, plan in enumerate(plans)}
    components: list[Any] = []
    contents: dict[int, tuple[Any, list[Any]]] = {}
    for detection in detections:
        element = _component(model, body, detection, walls, ifc_walls, library, model.schema_identifier,
                             project_name)
        components.append(element)
        if detection.wall is None:  # free-standing: in its storey, as the issue asks, not in a room
            container = storey_by_id.get(detection.storey, storeys[0])
        else:
            room = room_of.get(detection.wall)
            container = spaces[room] if room in spaces else storey_of.get(detection.wall, storeys[0])
        contents.setdefault(container.id(), (container, []))[1].append(element)
    coverings = add_finish_coverings(model, body, finishes, walls, ifc_walls, project_name, stable_guid)
    for covering, face_id in coverings:
        room = room_of.get(face_id)
        container = spaces[room] if room in spaces else storey_of.get(face_id, storeys[0])
        contents.setdefault(container.id(), (container, []))[1].append(covering)
    floor_coverings = add_floor_coverings(model, body, floors, project_name, stable_guid)
    outlines = {room: room_footprint(faces) for plan in plans for room, faces in plan.rooms.items()}
    covered: dict[int, tuple[Any, list[Any]]] = {}
    for covering, storey_id, centre in floor_coverings:
        container = storey_by_id.get(storey_id, storeys[0])
        contents.setdefault(container.id(), (container, []))[1].append(covering)
        room = _room_at(outlines, centre)
        if room in spaces:
            covered.setdefault(spaces[room].id(), (spaces[room], []))[1].append(covering)
    for space, floor_regions in covered.values():
        model.createIfcRelCoversSpaces(ifcopenshell.guid.new(),
                                       OwnerHistory=ifcopenshell.api.owner.create_owner_history(model),
                                       RelatingSpace=space, RelatedCoverings=floor_regions)
    for container, elements in contents.values():  # one call per container: each call rewrites its list
        ifcopenshell.api.spatial.assign_container(model, products=elements, relating_structure=container)
    if components:
        survey = ifcopenshell.api.group.add_group(model, name=SURVEY_GROUP, description="asis as-is survey")
        survey.GlobalId = stable_guid(project_name, "group")
        ifcopenshell.api.group.assign_group(model, products=components, group=survey)
    products = [*ifc_walls.values(), *spaces.values(), *components, *(c for c, _ in coverings),
                *(c for c, _, _ in floor_coverings)]
    _settle_ids(model, project_name, {e.GlobalId for e in [project, site, *buildings.values(), *storeys, *products]})
    return model


def _room_at(outlines: dict[str, np.ndarray | None], point: tuple[float, float]) -> str | None:
    """The room whose plan outline holds `point` (world x, y), None when none does."""
    for room, outline in outlines.items():
        if outline is not None and cv2.pointPolygonTest(outline.astype(np.float32), point, False) >= 0:
            return room
    return None


def _settle_ids(model: ifcopenshell.file, project_name: str, fixed: set[str]) -> None:
    """Give every other rooted entity (relationships, property sets) an id derived from what it links."""
    seen: dict[str, int] = {}
    roots = model.by_type("IfcRoot")
    # relationships last: their ids derive from the (by then settled) ids of what they relate
    for entity in sorted(roots, key=lambda e: e.is_a("IfcRelationship")):
        if entity.GlobalId in fixed:
            continue
        linked = sorted(_linked_ids(entity))
        key = "|".join([entity.is_a(), str(getattr(entity, "Name", "") or ""), *linked])
        seen[key] = seen.get(key, 0) + 1
        entity.GlobalId = stable_guid(project_name, key, str(seen[key]))


def _linked_ids(entity) -> list[str]:
    ids = []
    for value in entity:
        items = value if isinstance(value, tuple) else (value,)
        ids += [v.GlobalId for v in items if isinstance(v, ifcopenshell.entity_instance) and v.is_a("IfcRoot")]
    if entity.is_a("IfcPropertySet"):
        ids += [o.GlobalId for rel in entity.DefinesOccurrence for o in rel.RelatedObjects]
    return ids


def write_ifc(path: Path, model: ifcopenshell.file) -> None:
    """Write `model` to `path` (`.ifc`, or `.ifczip` zipped) atomically: a reader never sees half a model.

    The model is serialised in memory and written by `pipeline.atomic`, not by IfcOpenShell, whose writer
    reports a full disk as "An unknown error occurred" and leaves its `.tmp` behind.

    Args:
        path: The IFC file to write; its folder is created if missing.
        model: The model, e.g. from `build_ifc`.

    Raises:
        WriteError: The file could not be written (full disk, read-only, permission); nothing is left behind.
    """
    path = Path(path)
    atomic.write_bytes(path, _serialised(path, model))


def _serialised(path: Path, model: ifcopenshell.file) -> bytes:
    """The bytes of `model` as the file `path` holds them: STEP text, zipped for `.ifczip`."""
    data = model.to_string().encode("utf-8")
    if path.suffix.lower() == ".ifczip":
        buffer = io.BytesIO()
        with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_DEFLATED) as archive:
            archive.writestr(path.with_suffix(".ifc").name, data)
        data = buffer.getvalue()
    return data


def _spatial(model: ifcopenshell.file, ifc_class: str, name: str, project_name: str):
    element = ifcopenshell.api.root.create_entity(model, ifc_class=ifc_class, name=name)
    element.GlobalId = stable_guid(project_name, ifc_class)
    return element


def _building(model: ifcopenshell.file, building: str | None, project_name: str):
    """The IfcBuilding of a survey's only building (None), or of one of several ("B2")."""
    if building is None:
        return _spatial(model, "IfcBuilding", "Building", project_name)
    element = ifcopenshell.api.root.create_entity(model, ifc_class="IfcBuilding", name=building)
    element.GlobalId = stable_guid(project_name, "IfcBuilding", building)
    return element


def _storey(model: ifcopenshell.file, plan: StoreyPlan, project_name: str):
    name = plan.id or "Storey"
    storey = ifcopenshell.api.root.create_entity(model, ifc_class="IfcBuildingStorey", name=name)
    storey.GlobalId = stable_guid(project_name, "IfcBuildingStorey", *([] if plan.id is None else [plan.id]))
    storey.Elevation = round(plan.elevation, 4)
    ifcopenshell.api.geometry.edit_object_placement(model, product=storey,
                                                    matrix=_frame(np.array([0.0, 0.0, plan.elevation]),
                                                                  np.array([1.0, 0, 0]), np.array([0, 1.0, 0])),
                                                    is_si=True)
    return storey


def _space(model: ifcopenshell.file, body, storey, plan: StoreyPlan, room: str, faces: list[dict],
           project_name: str):
    """An IfcSpace for a room: its outline (the hull of its faces) extruded to its faces' height."""
    space = ifcopenshell.api.root.create_entity(model, ifc_class="IfcSpace", name=room, predefined_type="INTERNAL")
    space.GlobalId = stable_guid(project_name, "space", room)
    space.LongName = room
    outline = room_footprint(faces)
    origin = np.array([0.0, 0.0, plan.elevation])
    if outline is not None:
        origin[:2] = outline.min(axis=0)
        height = max(float(face["height"]) for face in faces)
        shape = ifcopenshell.api.geometry.add_slab_representation(
            model, context=body, depth=height, polyline=[tuple(p) for p in (outline - origin[:2]).tolist()])
        ifcopenshell.api.geometry.assign_representation(model, product=space, representation=shape)
    ifcopenshell.api.geometry.edit_object_placement(
        model, product=space, matrix=_frame(origin, np.array([1.0, 0, 0]), np.array([0, 1.0, 0])), is_si=True)
    return space


def _wall(model: ifcopenshell.file, body, wall: PhysicalWall, project_name: str):
    """An IfcWall behind its first face, as long as all its faces and as thick as measured between them."""
    face = wall.placing
    element = ifcopenshell.api.root.create_entity(model, ifc_class="IfcWall", name=wall.id)
    element.GlobalId = stable_guid(project_name, "wall", face["id"])
    height = max(float(f["height"]) for f in wall.faces)
    shape = ifcopenshell.api.geometry.add_wall_representation(
        model, context=body, length=wall.length, height=height, thickness=wall.thickness)
    ifcopenshell.api.geometry.assign_representation(model, product=element, representation=shape)
    u, normal = np.asarray(face["u"], float), np.asarray(face["normal"], float)
    origin = np.asarray(face["origin"], float) + u * wall.start
    ifcopenshell.api.geometry.edit_object_placement(model, product=element, matrix=_frame(origin, u, -normal),
                                                    is_si=True)
    if wall.measured:
        pset = ifcopenshell.api.pset.add_pset(model, product=element, name=SURVEY_PSET)
        ifcopenshell.api.pset.edit_pset(model, pset=pset, properties={
            "MeasuredThickness": round(wall.thickness, 4), "Faces": ", ".join(f["id"] for f in wall.faces)})
    return element


def _frame(origin: np.ndarray, x_axis: np.ndarray, y_axis: np.ndarray) -> np.ndarray:
    """A right-handed placement matrix with the given X and Y axes (Z = X × Y)."""
    matrix = np.eye(4)
    matrix[:3, 0], matrix[:3, 1], matrix[:3, 2], matrix[:3, 3] = x_axis, y_axis, np.cross(x_axis, y_axis), origin
    return matrix


def in_plane_axes(u: np.ndarray, normal: np.ndarray, roll_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """A wall element's width and height axes (3,) each: the wall's `u` and up (normal × u), turned `roll_deg`
    counter-clockwise as seen from the room (an unknown hung askew, `Detection.roll_deg`)."""
    roll = np.radians(roll_deg)
    level_up = np.cross(normal, u)
    return u * np.cos(roll) + level_up * np.sin(roll), level_up * np.cos(roll) - u * np.sin(roll)


def element_depth_m(detection: Detection, library: Library) -> float:
    """How far an element stands out of its wall, metres: its library type's depth, else the depth measured
    (an unknown object's box, `pipeline.unknowns`), else 2 cm."""
    entry = library.entry(detection.type)
    if entry is not None:
        return entry.size_mm[2] / 1000
    return detection.depth if detection.depth is not None else 0.02
def _box_body(model, body, box: OrientedBox) -> tuple[Any, np.ndarray]:
    """A free-standing object's body (an extruded rectangle of its box) and its placement: the box's corner
    at its footprint's lowest x and y, X along the box's yaw, Z up."""
    yaw = np.radians(box.yaw_deg)
    x_axis, y_axis = np.array([np.cos(yaw), np.sin(yaw), 0.0]), np.array([-np.sin(yaw), np.cos(yaw), 0.0])
    size = np.asarray(box.size, float)
    corner = np.asarray(box.center, float) - x_axis * size[0] / 2 - y_axis * size[1] / 2 - np.array([0, 0, size[2] / 2])
    shape = ifcopenshell.api.geometry.add_wall_representation(
        model, context=body, length=max(size[0], 0.001), height=max(size[2], 0.001), thickness=max(size[1], 0.001))
    return shape, _frame(corner, x_axis, y_axis)


def _component(model, body, detection: Detection, walls: Sequence[dict],
               ifc_walls: dict[str, Any] | Callable[[Detection], Any], library: Library, schema: str,
               project_name: str):
    ifc_class, predefined, object_type = ifc_class_for(detection.type, library, schema)
    declaration = ifcopenshell.ifcopenshell_wrapper.schema_by_name(schema).declaration_by_name(ifc_class)
    entity = declaration.as_entity()
    has_predefined = entity is not None and "PredefinedType" in [a.name() for a in entity.all_attributes()]
    element = ifcopenshell.api.root.create_entity(model, ifc_class=ifc_class, name=detection.type,
                                                  predefined_type=predefined if has_predefined else None)
    element.GlobalId = stable_guid(project_name, "element", detection.id)
    if object_type is not None:
        element.ObjectType = object_type
    if detection.box is not None:
        shape, placement = _box_body(model, body, detection.box)
    else:
        depth = element_depth_m(detection, library)
        wall = next((w for w in walls if w["id"] == detection.wall), None)
        normal = np.asarray(wall["normal"], float) if wall else np.array([0.0, -1.0, 0.0])
        across, up = in_plane_axes(np.asarray(wall["u"], float) if wall else np.array([1.0, 0.0, 0.0]), normal,
                                   detection.roll_deg)
        corner = np.asarray(detection.center, float) - across * detection.width / 2 - up * detection.height / 2
        # X along the normal (depth out of the wall), Y along its width, Z along its height: right-handed
        shape = ifcopenshell.api.geometry.add_wall_representation(
            model, context=body, length=max(depth, 0.001), height=detection.height, thickness=detection.width)
        placement = _frame(corner, normal, across)
    ifcopenshell.api.geometry.assign_representation(model, product=element, representation=shape)
    ifcopenshell.api.geometry.edit_object_placement(model, product=element, matrix=placement, is_si=True)
    if detection.wall is None:
        host = None
    else:
        host = ifc_walls.get(detection.wall) if isinstance(ifc_walls, dict) else ifc_walls(detection)
    if host is not None:
        _connect(model, host, element)
    _status_pset(model, element, schema)
    survey = ifcopenshell.api.pset.add_pset(model, product=element, name=SURVEY_PSET)
    properties = {"Confidence": float(detection.score), "Alpha": float(detection.alpha),
                  "Source": detection.source, "ReviewStatus": detection.status,
                  "DetectionId": detection.id, "HostWallGlobalId": host.GlobalId if host is not None else "",
                  "Reviewer": "", "ReviewedAt": "", "ScansSeenIn": ""}
    if detection.rho_depth is not None:
        properties["RhoDepth"] = float(detection.rho_depth)
    if detection.rho_colour is not None:
        properties["RhoColour"] = float(detection.rho_colour)
    ifcopenshell.api.pset.edit_pset(model, pset=survey, properties=properties)
    return element


def add_into(design: Path, out: Path, walls: Sequence[dict], detections: Sequence[Detection], library: Library,
             *, project_name: str = "asis survey") -> int:
    """Write a copy of `design` with the detections added as as-is elements, in its storeys and units.

    Each element goes to the storey whose elevation is the highest below it, is connected to the design wall
    whose bounding box it touches, and joins the AS_IS_SURVEY group.

    Args:
        design: The as-designed IFC to copy (read, never written).
        out: The IFC file to write, atomically (see `write_ifc`).
        walls: Wall records (DESIGN.md §4.4) giving each detection its face frame.
        detections: The components to add, world metres.
        library: Gives each type its IFC class and depth.
        project_name: Seeds the new elements' GlobalIds.

    Returns:
        The number of elements added.

    Raises:
        AsisError: `design` is unreadable or inconsistent (see `pipeline.bim.design.open_model`), or
            IfcOpenShell crashed on it (`NativeCrash`: the copy is built in a child process); nothing is written.
    """
    data, added = _contained_copy(_into_copy, Path(design), Path(out), walls, detections, library, project_name)
    atomic.write_bytes(Path(out), data)
    return added


def _into_copy(design: Path, out: Path, walls: Sequence[dict], detections: Sequence[Detection],
               library: Library, project_name: str) -> tuple[bytes, int]:
    """`add_into` in the child process: the copy's bytes and the number of elements added."""
    from pipeline.bim.design import open_model

    model = open_model(design)
    added = _add_elements(model, design, walls, detections, library, project_name)
    return _serialised(out, model), added


def _contained_copy(build: Callable[..., tuple[bytes, int]], design: Path, *args: Any) -> tuple[bytes, int]:
    """`build(design, *args)` in a child process, where IfcOpenShell's geometry cannot crash the caller.

    IfcOpenShell's own exceptions on a malformed design become one line naming it, as `read_design` does.
    """
    from pipeline.bim.design import READ_TIMEOUT_S

    return run_contained(_one_line_errors, build, design, *args, path=design, reader="IfcOpenShell",
                         timeout_s=READ_TIMEOUT_S)


def _one_line_errors(build: Callable[..., tuple[bytes, int]], design: Path, *args: Any) -> tuple[bytes, int]:
    try:
        return build(design, *args)
    except AsisError:
        raise
    except Exception as error:  # IfcOpenShell's readers raise what the C++ and util code meet on bad input
        raise AsisError(f"{design.name}: not a readable IFC file ({type(error).__name__}: "
                        f"{first_line(error)})") from None


def as_is_copy(design: Path, out: Path, moves: Sequence[tuple[str, np.ndarray]], walls: Sequence[dict],
               extra: Sequence[Detection], library: Library, *, project_name: str = "asis survey") -> None:
    """Write a copy of `design` with its elements moved to where they were measured, and extras added.

    Args:
        design: The as-designed IFC to copy (read, never written).
        out: The IFC file to write, atomically (see `write_ifc`).
        moves: (GlobalId, world offset (3,) in metres) per element to move, from
            `pipeline.bim.check.as_is_moves`.
        walls: Wall records (DESIGN.md §4.4) giving the extra detections their face frame.
        extra: Detections the design lacks, added as new elements as `add_into` does.
        library: Gives each type its IFC class and depth.
        project_name: Seeds the new elements' GlobalIds.

    Raises:
        AsisError: As `add_into`; nothing is written.
    """
    data, _ = _contained_copy(_as_is_copy, Path(design), Path(out), moves, walls, extra, library, project_name)
    atomic.write_bytes(Path(out), data)


def _as_is_copy(design: Path, out: Path, moves: Sequence[tuple[str, np.ndarray]], walls: Sequence[dict],
                extra: Sequence[Detection], library: Library, project_name: str) -> tuple[bytes, int]:
    """`as_is_copy` in the child process: the copy's bytes and the number of elements added."""
    from pipeline.bim.design import open_model

    model = open_model(design)
    scale = ifcopenshell.util.unit.calculate_unit_scale(model)
    for global_id, offset in moves:
        element = model.by_guid(global_id)
        if element.ObjectPlacement is None:
            continue
        matrix = ifcopenshell.util.placement.get_local_placement(element.ObjectPlacement).copy()
        matrix[:3, 3] = matrix[:3, 3] * scale + np.asarray(offset, float)
        ifcopenshell.api.geometry.edit_object_placement(model, product=element, matrix=matrix, is_si=True)
    added = _add_elements(model, design, walls, extra, library, project_name)
    return _serialised(out, model), added


def _add_elements(model: ifcopenshell.file, design: Path, walls: Sequence[dict], detections: Sequence[Detection],
                  library: Library, project_name: str) -> int:
    from pipeline.bim.design import wall_boxes

    if not detections:
        return 0
    schema = model.schema_identifier
    body = ifcopenshell.util.representation.get_context(model, "Model", "Body", "MODEL_VIEW")
    if body is None:
        parent = ifcopenshell.util.representation.get_context(model, "Model") or ifcopenshell.api.context.add_context(
            model, context_type="Model")
        body = ifcopenshell.api.context.add_context(model, context_type="Model", context_identifier="Body",
                                                   target_view="MODEL_VIEW", parent=parent)
    storeys = sorted(model.by_type("IfcBuildingStorey"),
                     key=ifcopenshell.util.placement.get_storey_elevation)
    if not storeys:
        raise AsisError(f"{design.name}: the model has no IfcBuildingStorey to put the elements in")
    scale = ifcopenshell.util.unit.calculate_unit_scale(model)
    boxes = wall_boxes(model)

    def host_of(detection: Detection):
        centre = np.asarray(detection.center, float)
        touching = [(float(np.linalg.norm(centre - (low + high) / 2)), wall) for wall, (low, high) in boxes
                    if np.all(centre >= low - 0.3) and np.all(centre <= high + 0.3)]
        return min(touching, key=lambda pair: pair[0])[1] if touching else None

    added = []
    # one assign_container per storey: each call rewrites the storey's whole list of elements
    contents: dict[int, tuple[Any, list]] = {}
    for detection in detections:
        element = _component(model, body, detection, walls, host_of, library, schema, project_name)
        elevation = detection.center[2]
        storey = storeys[0]
        for candidate in storeys:
            if ifcopenshell.util.placement.get_storey_elevation(candidate) * scale <= elevation + 0.05:
                storey = candidate
        contents.setdefault(storey.id(), (storey, []))[1].append(element)
        added.append(element)
    for storey, elements in contents.values():
        ifcopenshell.api.spatial.assign_container(model, products=elements, relating_structure=storey)
    survey = ifcopenshell.api.group.add_group(model, name=SURVEY_GROUP, description="asis as-is survey")
    survey.GlobalId = stable_guid(project_name, "group")
    ifcopenshell.api.group.assign_group(model, products=added, group=survey)
    return len(added)


def _connect(model: ifcopenshell.file, host, element) -> None:
    """The IfcRelConnectsElements `api.geometry.connect_element` makes, without its search of the host's
    connections for one to replace: the element is new, and that search made the export quadratic."""
    model.createIfcRelConnectsElements(ifcopenshell.guid.new(),
                                       OwnerHistory=ifcopenshell.api.owner.create_owner_history(model),
                                       Description="HOSTED_ON_WALL", RelatingElement=host, RelatedElement=element)


def _status_pset(model, element, schema: str) -> None:
    """Status EXISTING in the first standard Common pset of the class that defines Status."""
    template = ifcopenshell.util.pset.get_template(schema)
    for candidate in template.get_applicable(element.is_a(), pset_only=True):
        if candidate.Name.endswith("Common") and any(p.Name == "Status" for p in candidate.HasPropertyTemplates):
            pset = ifcopenshell.api.pset.add_pset(model, product=element, name=candidate.Name)
            ifcopenshell.api.pset.edit_pset(model, pset=pset, properties={"Status": ["EXISTING"]})
            return
