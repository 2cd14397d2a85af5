"""A discipline model written as Revit's IFC2X3 exporter writes it, through `ifcopenshell.api` calls.

What is copied from real Revit exports: one IfcOwnerHistory naming Revit; IfcProject / IfcSite / IfcBuilding
and one IfcBuildingStorey per level (placed at, and with Elevation of, its level); straight walls as
IfcWallStandardCase typed by an IfcWallType whose IfcMaterialLayerSet gives the thickness, with an
IfcMaterialLayerSetUsage centred on the axis, an `Axis` polyline and an extruded `Body`; floors as IfcSlab,
rooms as IfcSpace (Name the number, LongName the room's name) aggregated into their storey; family instances
named `Family:Type:ElementId` (Tag the element id) with faceted-brep bodies, typed by one type object per family
type (see `examples.design.families`). Each discipline has its own project, storeys and GlobalIds, and its
own length unit: the electrical model is in feet, as a US template exports it.

Placements are written in design coordinates (the example's moved by the `SiteFrame`). A device either has a
placement whose axes give its facing (local Z out of the face, X along it) or an identity placement with the
facing baked into its body's vertices, as Revit writes family instances of either kind. GlobalIds derive from
the discipline and the element ids, and the export time is fixed, so a seed's files are the same bytes.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import ifcopenshell
import ifcopenshell.api.aggregate
import ifcopenshell.api.context
import ifcopenshell.api.geometry
import ifcopenshell.api.material
import ifcopenshell.api.owner
import ifcopenshell.api.project
import ifcopenshell.api.root
import ifcopenshell.api.spatial
import ifcopenshell.api.type
import ifcopenshell.api.unit
import ifcopenshell.util.unit
import numpy as np

from examples.design.building import GROUND_SLAB_M, DesignBuilding, DesignWall
from examples.design.devices import PlacedDevice
from examples.design.families import ARCH, ELEC, DesignFile
from examples.design.frame import SiteFrame
from pipeline.bim.ifc import _frame, _settle_ids, stable_guid

REVIT = "Autodesk Revit 2024 (ENU)"
EXPORT_TIME = 1715680800
"""2024-05-14 10:00 UTC: every owner history and the header carry it, so exports do not depend on the clock."""
Unit = Literal["metre", "foot"]
_Z = np.array([0.0, 0.0, 1.0])
_BOX_FACES = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]
"""Outward quads of the box whose vertex k has corner bits (x, y, z) = (k >> 2, k >> 1, k) & 1."""


@dataclass(frozen=True)
class Discipline:
    file: DesignFile
    project: str
    unit: Unit
    first_element_id: int
    """Revit element ids of this model count up from here."""
    storey_name: Callable[[int], str]
    """Level name from the storey's level (0 the lowest)."""
    organisation: str


ARCHITECTURE = Discipline(ARCH, "Example Building - Architecture", "metre", 311000,
                          lambda level: f"Level {level + 1}", "Architects")
ELECTRICAL = Discipline(ELEC, "Example Building - Electrical", "foot", 728000,
                        lambda level: "01 - Entry Level" if level == 0 else f"{level + 1:02d} - Floor",
                        "Electrical Engineers")


@dataclass(frozen=True)
class Written:
    """An element written, with what a reader sees of it."""

    global_id: str
    name: str
    ifc_class: str
    ifc_type: str | None
    type_name: str | None


@dataclass
class RevitExport:
    """One discipline model being written: build it, add walls, slabs, spaces and devices, then `finish`."""

    discipline: Discipline
    building: DesignBuilding
    frame: SiteFrame
    key: str
    """Seeds every GlobalId (with the discipline's file name)."""
    model: ifcopenshell.file = field(init=False)
    storeys: dict[str, Any] = field(init=False, default_factory=dict)
    """The IfcBuildingStorey of each truth storey (its level's), by truth storey id."""
    _body: Any = field(init=False)
    _axis: Any = field(init=False)
    _next_id: int = field(init=False)
    _types: dict[str, Any] = field(init=False, default_factory=dict)
    _fixed: set[str] = field(init=False, default_factory=set)

    def __post_init__(self) -> None:
        self.key = f"{self.key}|{self.discipline.file}"
        self._next_id = self.discipline.first_element_id
        model = ifcopenshell.api.project.create_file(version="IFC2X3")
        self.model = model
        _owner(model, self.discipline.organisation)
        project = self._rooted("IfcProject", self.discipline.project, "project")
        units = _units(model, self.discipline.unit)
        ifcopenshell.api.unit.assign_unit(model, units=units)
        project.UnitsInContext.Units = units  # in a fixed order (the api's comes from a set)
        context = ifcopenshell.api.context.add_context(model, context_type="Model")
        self._body = ifcopenshell.api.context.add_context(model, context_type="Model", context_identifier="Body",
                                                          target_view="MODEL_VIEW", parent=context)
        self._axis = ifcopenshell.api.context.add_context(model, context_type="Model", context_identifier="Axis",
                                                          target_view="GRAPH_VIEW", parent=context)
        site = self._rooted("IfcSite", "Default", "site")
        building = self._rooted("IfcBuilding", self.discipline.project.split(" - ")[0], "building")
        ifcopenshell.api.aggregate.assign_object(model, products=[site], relating_object=project)
        ifcopenshell.api.aggregate.assign_object(model, products=[building], relating_object=site)
        for element in (site, building):
            ifcopenshell.api.geometry.edit_object_placement(model, product=element, matrix=np.eye(4))
        levels: dict[int, float] = {}
        for storey in self.building.storeys:
            levels[storey.level] = min(levels.get(storey.level, storey.floor_z), storey.floor_z)
        elevations = {level: self.frame.height(floor) for level, floor in sorted(levels.items())}
        storeys = {level: self._level(level, elevation) for level, elevation in elevations.items()}
        ifcopenshell.api.aggregate.assign_object(model, products=list(storeys.values()), relating_object=building)
        for level, element in storeys.items():  # placed once aggregated (see `_contain`)
            matrix = np.eye(4)
            matrix[2, 3] = elevations[level]
            ifcopenshell.api.geometry.edit_object_placement(model, product=element, matrix=matrix)
        self.storeys = {storey.id: storeys[storey.level] for storey in self.building.storeys}

    @property
    def scale(self) -> float:
        """Metres per length unit of the model."""
        return float(ifcopenshell.util.unit.calculate_unit_scale(self.model))

    def add_walls(self, walls: Sequence[DesignWall]) -> dict[str, Written]:
        """An IfcWallStandardCase per wall, by wall id."""
        written: dict[str, Written] = {}
        by_type: dict[str, list[Any]] = {}
        by_storey: dict[str, list[Any]] = {}
        placements = []
        for wall in walls:
            wall_type = self._wall_type(wall.thickness, wall.outer)
            element = self._element("IfcWallStandardCase", wall_type.Name)
            body = ifcopenshell.api.geometry.add_wall_representation(
                self.model, context=self._body, length=wall.length, height=wall.height, thickness=wall.thickness,
                offset=-wall.thickness / 2)
            axis = ifcopenshell.api.geometry.add_axis_representation(self.model, context=self._axis,
                                                                     axis=((0.0, 0.0), (wall.length, 0.0)))
            for representation in (axis, body):
                ifcopenshell.api.geometry.assign_representation(self.model, product=element,
                                                                representation=representation)
            direction = self.frame.direction(wall.direction)
            placements.append((element, _frame(self.frame.point(wall.start), direction, np.cross(_Z, direction))))
            by_type.setdefault(wall_type.Name, []).append(element)
            by_storey.setdefault(wall.storey, []).append(element)
            written[wall.id] = Written(element.GlobalId, element.Name, element.is_a(), "IfcWallType", wall_type.Name)
        for elements in by_type.values():
            for element in elements:  # one at a time: the api makes each usage in the order of a set
                self._assign_type([element], self._types[element.ObjectType])
                # the usage centres the layers on the axis, as the body is
                usage = next(r.RelatingMaterial for r in element.HasAssociations
                             if r.is_a("IfcRelAssociatesMaterial"))
                thickness = sum(layer.LayerThickness for layer in usage.ForLayerSet.MaterialLayers)
                ifcopenshell.api.material.edit_layer_usage(self.model, usage=usage, attributes={
                    "OffsetFromReferenceLine": -thickness / 2})
        self._contain(by_storey, placements)
        return written

    def add_slabs(self) -> None:
        """A floor slab under each storey's rooms (its top the floor) and a roof slab over each storey that none
        stands on."""
        by_storey: dict[str, list[Any]] = {}
        placements = []
        slabs = [(s, s.floor_z - s.slab_m, s.slab_m, "FLOOR") for s in self.building.storeys]
        slabs += [(s, s.ceiling_z, GROUND_SLAB_M, "ROOF") for s in self.building.storeys if s.roof]
        for storey, bottom, depth, predefined in slabs:
            if not any(room.storey == storey.id for room in self.building.rooms):
                continue
            name = f"Floor:{'Roof' if predefined == 'ROOF' else 'Generic'} {round(depth * 1000)}mm"
            slab_type = self._type("IfcSlabType", name, predefined, None)
            element = self._element("IfcSlab", slab_type.Name)
            outline = self._plan(self.building.slab_outline(storey.id))
            origin = np.append(outline.min(axis=0), self.frame.height(bottom))
            shape = ifcopenshell.api.geometry.add_slab_representation(
                self.model, context=self._body, depth=depth,
                polyline=[(float(x), float(y)) for x, y in outline - origin[:2]])
            ifcopenshell.api.geometry.assign_representation(self.model, product=element, representation=shape)
            placements.append((element, _frame(origin, np.array([1.0, 0, 0]), np.array([0, 1.0, 0]))))
            element.PredefinedType = predefined
            self._assign_type([element], slab_type)
            by_storey.setdefault(storey.id, []).append(element)
        self._contain(by_storey, placements)

    def add_spaces(self) -> None:
        """An IfcSpace per room: its outline extruded floor to ceiling, aggregated into its storey."""
        by_storey: dict[str, list[Any]] = {}
        placements = []
        for room in self.building.rooms:
            storey = self.building.storey(room.storey)
            space = self._rooted("IfcSpace", room.number, "space", room.id)
            space.LongName = room.long_name
            space.InteriorOrExteriorSpace = "INTERNAL"
            outline = self._plan(room.polygon)
            origin = np.append(outline.min(axis=0), self.frame.height(storey.floor_z))
            shape = ifcopenshell.api.geometry.add_slab_representation(
                self.model, context=self._body, depth=storey.ceiling_z - storey.floor_z,
                polyline=[(float(x), float(y)) for x, y in outline - origin[:2]])
            ifcopenshell.api.geometry.assign_representation(self.model, product=space, representation=shape)
            placements.append((space, _frame(origin, np.array([1.0, 0, 0]), np.array([0, 1.0, 0]))))
            by_storey.setdefault(room.storey, []).append(space)
        for storey, spaces in self._by_level(by_storey):
            ifcopenshell.api.aggregate.assign_object(self.model, products=spaces, relating_object=storey)
        self._place(placements)

    def add_devices(self, devices: Sequence[PlacedDevice]) -> list[Written]:
        """An element per device (its family's classes and names), with a box body of its size, in its storey."""
        written = []
        scale = self.scale
        by_type: dict[str, list[Any]] = {}
        by_storey: dict[str, list[Any]] = {}
        placements = []
        for device in devices:
            family, intent = device.family, device.intent
            element = self._element(family.ifc_class, family.name)
            if family.object_type is not None:
                element.ObjectType = family.object_type
            normal, along = self.frame.direction(intent.normal), self.frame.direction(intent.u)
            facing = np.column_stack([along, np.cross(normal, along), normal])  # X along, Y up the face, Z out
            corners = (np.array([[(k >> 2) & 1, (k >> 1) & 1, k & 1] for k in range(8)], float) - 0.5) * [
                intent.size[0], intent.size[1], device.depth]
            centre = self.frame.point(device.center)
            if device.facing:
                matrix = np.eye(4)
                matrix[:3, :3], vertices = facing, corners
            else:
                matrix, vertices = np.eye(4), corners @ facing.T
            matrix[:3, 3] = centre
            shape = ifcopenshell.api.geometry.add_mesh_representation(
                self.model, context=self._body, vertices=[vertices.tolist()], faces=[_BOX_FACES], unit_scale=scale)
            ifcopenshell.api.geometry.assign_representation(self.model, product=element, representation=shape)
            placements.append((element, matrix))
            if family.type_class is not None:
                self._type(family.type_class, family.name, family.predefined_type,
                           family.element_type or family.type_name)
                by_type.setdefault(family.name, []).append(element)
            by_storey.setdefault(intent.storey, []).append(element)
            written.append(Written(element.GlobalId, element.Name, element.is_a(), family.type_class,
                                   family.name if family.type_class else None))
        for name, elements in by_type.items():
            self._assign_type(elements, self._types[name])
        self._contain(by_storey, placements)
        return written

    def storey_ids(self) -> dict[str, tuple[str, str]]:
        """(GlobalId, Name) of each truth storey's IfcBuildingStorey (its level's), by truth storey id."""
        return {key: (storey.GlobalId, storey.Name) for key, storey in self.storeys.items()}

    def finish(self) -> ifcopenshell.file:
        """The model with settled GlobalIds, one owner history and a fixed export time."""
        _sort_sets(self.model)
        _settle_ids(self.model, self.key, self._fixed)
        _one_owner_history(self.model)
        header = self.model.header.file_name
        header.name = self.discipline.file
        header.time_stamp = time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(EXPORT_TIME))
        header.author = ("",)
        header.organization = (self.discipline.organisation,)
        header.originating_system = REVIT
        header.authorization = ""
        self.model.header.file_description.description = ("ViewDefinition [CoordinationView_V2.0]",)
        return self.model

    def _plan(self, outline: np.ndarray) -> np.ndarray:
        """(k, 2) plan points in design coordinates (a rotation about Z keeps a plan a plan)."""
        return self.frame.point(np.column_stack([outline, np.zeros(len(outline))]))[:, :2]

    def _rooted(self, ifc_class: str, name: str, *key: str):
        element = ifcopenshell.api.root.create_entity(self.model, ifc_class=ifc_class, name=name)
        element.GlobalId = stable_guid(self.key, *key)
        self._fixed.add(element.GlobalId)
        return element

    def _element(self, ifc_class: str, type_name: str):
        """An occurrence named and tagged as Revit names family instances."""
        element_id = self._next_id
        self._next_id += 1
        element = self._rooted(ifc_class, f"{type_name}:{element_id}", "element", str(element_id))
        element.ObjectType = type_name
        element.Tag = str(element_id)
        return element

    def _level(self, level: int, elevation: float):
        """The IfcBuildingStorey of a level at `elevation` (design metres)."""
        element = self._rooted("IfcBuildingStorey", self.discipline.storey_name(level), "level", str(level))
        element.Elevation = elevation / self.scale
        return element

    def _type(self, ifc_class: str, name: str, predefined: str | None, element_type: str | None):
        if name not in self._types:
            kind = ifcopenshell.api.root.create_entity(self.model, ifc_class=ifc_class, name=name,
                                                       predefined_type=predefined)
            kind.ElementType = element_type if element_type is not None else name.partition(":")[2]
            self._types[name] = kind
        return self._types[name]

    def _wall_type(self, thickness: float, outer: bool):
        millimetres = round(thickness * 1000)
        name = f"Basic Wall:{'Exterior' if outer else 'Interior - Partition'} {millimetres}mm"
        if name in self._types:
            return self._types[name]
        wall_type = self._type("IfcWallType", name, "STANDARD", None)
        layers = ifcopenshell.api.material.add_material_set(self.model, name=name.partition(":")[2],
                                                            set_type="IfcMaterialLayerSet")
        material = ifcopenshell.api.material.add_material(self.model, name="Masonry" if outer else "Gypsum Wall Board")
        layer = ifcopenshell.api.material.add_layer(self.model, layer_set=layers, material=material)
        ifcopenshell.api.material.edit_layer(self.model, layer=layer, attributes={
            "LayerThickness": thickness / self.scale})
        ifcopenshell.api.material.assign_material(self.model, products=[wall_type], type="IfcMaterialLayerSet",
                                                  material=layers)
        return wall_type

    def _assign_type(self, elements: list[Any], relating_type: Any) -> None:
        """Type `elements`, keeping their ObjectType and PredefinedType: the api empties them when the type
        has a predefined type (IFC4's rule against typing twice); Revit's IFC2X3 occurrences carry both."""
        kept = [(element.ObjectType, getattr(element, "PredefinedType", None)) for element in elements]
        ifcopenshell.api.type.assign_type(self.model, related_objects=elements, relating_type=relating_type)
        for element, (object_type, predefined) in zip(elements, kept):
            element.ObjectType = object_type
            if predefined is not None:
                element.PredefinedType = predefined

    def _contain(self, by_storey: dict[str, list[Any]], placements: list[tuple[Any, np.ndarray]]) -> None:
        """Put elements in their storeys, then place them: placed first, each would be placed again relative
        to its new container (the api's assign_container does that, at ~2 ms an element)."""
        for storey, elements in self._by_level(by_storey):  # one call per storey: each call rewrites its list
            ifcopenshell.api.spatial.assign_container(self.model, products=elements, relating_structure=storey)
        self._place(placements)

    def _by_level(self, by_storey: dict[str, list[Any]]) -> list[tuple[Any, list[Any]]]:
        """(IfcBuildingStorey, elements) from elements by truth storey: storeys on one level together."""
        merged: dict[int, tuple[Any, list[Any]]] = {}
        for storey_id, elements in by_storey.items():
            storey = self.storeys[storey_id]
            merged.setdefault(storey.id(), (storey, []))[1].extend(elements)
        return list(merged.values())

    def _place(self, placements: list[tuple[Any, np.ndarray]]) -> None:
        """Place each element at its design-coordinates matrix (metres), relative to its container."""
        for element, matrix in placements:
            ifcopenshell.api.geometry.edit_object_placement(self.model, product=element, matrix=matrix)


def _owner(model: ifcopenshell.file, organisation: str) -> None:
    """The application and user every IFC2X3 rooted entity's owner history names."""
    autodesk = ifcopenshell.api.owner.add_organisation(model, identification="Autodesk", name="Autodesk")
    ifcopenshell.api.owner.add_application(model, application_developer=autodesk, version="2024",
                                           application_full_name=REVIT, application_identifier="Revit")
    person = ifcopenshell.api.owner.add_person(model, identification="designer", family_name="", given_name="")
    company = ifcopenshell.api.owner.add_organisation(model, identification=organisation, name=organisation)
    ifcopenshell.api.owner.add_person_and_organisation(model, person=person, organisation=company)


def _units(model: ifcopenshell.file, unit: Unit) -> list[Any]:
    if unit == "foot":
        return [ifcopenshell.api.unit.add_conversion_based_unit(model, name=name)
                for name in ("foot", "square foot", "cubic foot")]
    return [ifcopenshell.api.unit.add_si_unit(model, unit_type=kind) for kind in ("LENGTHUNIT", "AREAUNIT",
                                                                                 "VOLUMEUNIT")]


def _sort_sets(model: ifcopenshell.file) -> None:
    """Relationships' sets in the order their members were made: the api builds them from Python sets, whose
    order changes from run to run, and a seed must give the same bytes."""
    for relationship in model.by_type("IfcRelationship"):
        for attribute in ("RelatedObjects", "RelatedElements"):
            members = getattr(relationship, attribute, None)
            if members:
                setattr(relationship, attribute, sorted(members, key=lambda entity: entity.id()))


def _one_owner_history(model: ifcopenshell.file) -> None:
    """The api gives each rooted entity its own owner history stamped with the clock; Revit writes one."""
    histories = model.by_type("IfcOwnerHistory")
    if not histories:
        return
    shared = histories[0]
    shared.CreationDate = shared.LastModifiedDate = EXPORT_TIME
    shared.ChangeAction = "NOCHANGE"
    for entity in model.by_type("IfcRoot"):
        entity.OwnerHistory = shared
    for history in histories[1:]:
        model.remove(history)
