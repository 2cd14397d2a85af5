"""Reading as-designed IFC models (IFC2X3, IFC4, IFC4X3): walls and small components in world metres.

Geometry comes from `ifcopenshell.geom` with world coordinates (one iterator over all elements, far faster
than a shape each), in metres whatever the file's units. Elements without geometry fall back to their
placement; elements with neither are listed as skipped.

IfcOpenShell is C++ and trusts the file: a placement that refers to itself recurses until the stack overflows
(SIGSEGV), a reference to an entity the file does not define reads as nothing. So a model is checked in
Python first (truncation, dangling references, reference loops, placements without a position), and
`read_design` runs the whole native part in a child process (`pipeline.contained`), where any crash the
checks do not foresee becomes one error naming the file.
"""

from __future__ import annotations

import math
import multiprocessing
import re
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import cv2
import ifcopenshell
import ifcopenshell.geom
import ifcopenshell.util.element
import ifcopenshell.util.placement
import ifcopenshell.util.unit
import numpy as np

from pipeline.bim.typing import ElementFacts, Mapping, Typing, kind_name, type_element
from pipeline.contained import preload, run_contained
from pipeline.errors import AsisError, first_line, os_cause, printable
from pipeline.library import Library
from pipeline.progress import Progress

COMPONENT_CLASSES = ("IfcOutlet", "IfcSwitchingDevice", "IfcAlarm", "IfcFireSuppressionTerminal", "IfcSign",
                     "IfcLightFixture", "IfcFlowTerminal", "IfcSensor", "IfcFurnishingElement",
                     "IfcBuildingElementProxy", "IfcFlowController", "IfcDistributionControlElement")
"""Where designs put wall devices: Revit exports sockets and switches as IfcFlowTerminal, smoke detectors as
IfcFlowController, thermostats as IfcDistributionControlElement, telephone outlets as proxies."""
STEP_SUFFIXES = (".ifc", ".stp", ".step")
"""IFC as STEP text (ISO 10303-21), the only form read: it must start with its header and end with its
`END-ISO-10303-21;` line (IfcOpenShell reads a file cut short without complaint)."""
GeometryKernel = Literal["hybrid-cgal-simple-opencascade", "opencascade"]
_MAX_NESTING = 32
_MAX_WALL_THICKNESS_M = 1.0
_REACH_M = 1e8
"""As `pipeline.models.Metres`: georeferenced models reach ~10^7 m."""
READ_TIMEOUT_S = 900.0
"""A model that takes longer than this to read is taken as hanging the geometry engine (the largest real
model we know reads in ~5 s)."""
preload(__name__)  # a design read in a child costs ~0.05 s more than in-process instead of ~0.5 s

_DANGLING = re.compile(r"Instance reference #(\d+) used by instance #(\d+) at attribute index (\d+) not found")


@dataclass(frozen=True)
class DesignElement:
    """A designed wall component."""

    global_id: str
    ifc_class: str
    predefined_type: str | None
    name: str
    center: np.ndarray
    """(3,) world metres, centre of the bounding box (or the placement without geometry)."""
    size: np.ndarray | None
    """(3,) its oriented box, metres: longer and shorter side in plan, then height; None without geometry."""
    typing: Typing
    """Which library types it may be, by which rule and how sure (`pipeline.bim.typing`)."""
    kind: str = ""
    """What the design calls its kind, as a library object name (`pipeline.bim.typing.kind_name`): the name
    `asis library from-design` gives the entry it makes from it."""
    colour: tuple[int, int, int] | None = None
    """Diffuse colour of its style, 0–255, when the model gives one."""
    storey: str | None = None
    """Name of the storey that contains it (through spaces and other containers), when the model says."""
    file: str = ""
    """Name of the design file it comes from (a federated design has several)."""
    facing: np.ndarray | None = None
    """(3,) horizontal unit vector its placement faces (`_facing`: local Z of a face-based family, else local +Y of
    a turned placement); None for an unturned placement, which says nothing about the side it is seen from."""
    space_center: np.ndarray | None = None
    """(3,) centre of the IfcSpace that contains it, when the model puts it in one (world metres)."""
    on_wall: str | None = None
    """GlobalId of the designed wall it is mounted on (`pipeline.bim.federation.carry_to_faces`)."""
    face_normal: np.ndarray | None = None
    """(3,) the normal of that wall's face it is seen from, into the room; None when the model cannot say."""
    axis_offset_m: float | None = None
    """How far its design position stood off that face (off the wall's axis when no face is known)."""
    furnishing: bool = False
    """An IfcFurnishingElement (furniture) or IfcBuildingElementProxy: what the scans should show as an object of
    its size (`pipeline.bim.objects`), not a wall device."""

    @property
    def type(self) -> str:
        """Its best library type, else its `kind` (what `asis library from-design` names it)."""
        fallback = f"{self.ifc_class}.{self.predefined_type}" if self.predefined_type else self.ifc_class
        return self.typing.type or self.kind or fallback

    @property
    def types(self) -> tuple[str, ...]:
        return self.typing.types


@dataclass(frozen=True)
class DesignWall:
    """A designed wall: its box and, for a straight wall, its axis in plan."""

    global_id: str
    name: str
    center: np.ndarray
    """(3,) world metres, centre of its bounding box."""
    size: np.ndarray | None
    """(3,) bounding box extents, metres."""
    storey: str | None = None
    file: str = ""
    axis: WallAxis | None = None


@dataclass(frozen=True)
class WallAxis:
    """A straight wall in plan: the rectangle of least area around its geometry (openings do not change it)."""

    middle: np.ndarray
    """(3,) world metres: the middle of its axis, at its foot."""
    along: np.ndarray
    """(3,) horizontal unit vector along the wall."""
    length: float
    thickness: float
    height: float

    @property
    def normal(self) -> np.ndarray:
        return np.array([-self.along[1], self.along[0], 0.0])


@dataclass(frozen=True)
class DesignStorey:
    global_id: str
    name: str
    elevation: float | None
    """Metres, from the storey's Elevation (else its placement), None when the model says neither."""


@dataclass
class Design:
    """What `read_design` found in a model (or `pipeline.bim.federation` in several)."""

    schema: str
    """As the file declares it: IFC2X3, IFC4, IFC4X3_ADD2, … (several joined by '+' for a federation)."""
    components: list[DesignElement]
    """Wall components of a library type (a mapping file, the class, type object, words or size said which)."""
    walls: list[DesignWall]
    skipped: list[str] = field(default_factory=list)
    """Elements with neither geometry nor placement, one line each."""
    not_checked: list[DesignElement] = field(default_factory=list)
    """Components no rule gives a library type (smoke detectors, thermostats, data outlets, …)."""
    storeys: list[DesignStorey] = field(default_factory=list)
    files: list[str] = field(default_factory=list)
    objects: list[DesignElement] = field(default_factory=list)
    """Every element of `COMPONENT_CLASSES` with geometry, large ones too (a cupboard, a desk): what unknown and
    free-standing detections are retrieved from by size (`pipeline.bim.objects`)."""


def read_design(path: Path, library: Library, *, mapping: Mapping | None = None, threads: int | None = None,
                progress: Progress | None = None) -> Design:
    """The walls and wall components of an as-designed IFC model, in world metres.

    Args:
        path: an IFC file as STEP text (`.ifc`, `.stp`, `.step`; IFC2X3, IFC4 or IFC4X3), any length unit.
        library: the object library; each component is typed to its entries by `pipeline.bim.typing`.
        mapping: the user's mapping file (`read_mapping`), which overrides the typing rules where it matches.
        threads: of IfcOpenShell's geometry (default: one per core; files read side by side share the cores).
        progress: passed to the child process that reads the model (Cancel stops it).

    Returns a `Design`: components (centre (3,) and oriented size (3,) in metres, typing, colour 0–255), the
    components of no library type (`not_checked`), walls with their axis, storeys with their elevation, and
    elements that have neither geometry nor placement in `skipped`. Components larger than 1.5 m (kitchens,
    cupboards) are left out. Raises `AsisError` naming the file (and the entity) for a missing, truncated,
    unreadable or inconsistent model or a length unit that is not a length; a crash of IfcOpenShell itself is a
    `NativeCrash`.
    """
    path = Path(path)
    _check_file(path)
    return run_contained(_read_design, path, library, mapping, threads, path=path, reader="IfcOpenShell",
                         progress=progress, timeout_s=READ_TIMEOUT_S)


def _read_design(path: Path, library: Library, mapping: Mapping | None, threads: int | None = None, *,
                 progress: Progress | None = None) -> Design:
    """`read_design` in the child process; IfcOpenShell's own exceptions on malformed input become one line."""
    try:
        model = open_model(path)
        _check_length_unit(path, model)
        return _design_of(path, model, library, mapping, threads)
    except AsisError:
        raise
    except Exception as error:  # IfcOpenShell's readers raise what the C++ and util code meet on bad input
        raise AsisError(f"{path.name}: not a readable IFC file ({type(error).__name__}: "
                        f"{first_line(error)})") from None


def _design_of(path: Path, model: ifcopenshell.file, library: Library, mapping: Mapping | None,
               threads: int | None = None) -> Design:
    skipped: list[str] = []
    components = _of_classes(model, COMPONENT_CLASSES)
    walls = _of_classes(model, ("IfcWall",))
    colours: dict[int, tuple[int, int, int]] = {}
    containers = _Containers(model)
    spaces = {space.id(): space for element in components if (space := containers.space(element)) is not None}
    shapes = _shapes(model, components + walls + list(spaces.values()), colours, threads)
    space_centres = {key: (shapes[key].min(axis=0) + shapes[key].max(axis=0)) / 2 for key in spaces if key in shapes}
    scale = ifcopenshell.util.unit.calculate_unit_scale(model)
    read_components: list[DesignElement] = []
    read_walls: list[DesignWall] = []
    placements: dict[int, np.ndarray] = {}
    kinds = _type_facts(model)
    for element in components + walls:
        vertices = shapes.get(element.id())
        placement = None if element.ObjectPlacement is None else _placement(element.ObjectPlacement, placements)
        if vertices is not None:
            _check_reach(path, element, vertices)
            low, high = vertices.min(axis=0), vertices.max(axis=0)
            center = (low + high) / 2
        elif placement is not None:
            center = placement[:3, 3] * scale
            _check_reach(path, element, center)
        else:
            skipped.append(f"{element.is_a()} {element.GlobalId} ({element.Name or 'unnamed'}): no placement or "
                           "geometry")
            continue
        storey = containers.storey(element)
        storey_name = None if storey is None else storey.Name
        if element.is_a("IfcWall"):
            read_walls.append(DesignWall(element.GlobalId, element.Name or "", center,
                                         None if vertices is None else high - low, storey_name, path.name,
                                         None if vertices is None else _wall_axis(vertices)))
            continue
        size = None if vertices is None else _oriented_size(vertices)
        facts = _facts(element, size, model.schema_identifier, kinds.get(element.id(), (None, None, None, None)))
        space = containers.space(element)
        space_center = None if space is None else space_centres.get(space.id())
        read_components.append(DesignElement(
            element.GlobalId, element.is_a(), facts.predefined_type, element.Name or "", center, size,
            type_element(facts, library, mapping), kind_name(facts), colours.get(element.id()), storey_name, path.name,
            None if placement is None else _facing(placement), space_center,
            furnishing=element.is_a("IfcFurnishingElement") or element.is_a("IfcBuildingElementProxy")))
    # free-standing types (a cabinet) are checked by size with the objects, not as devices on a wall face
    kept = [c for c in read_components if not _is_structure(c) and not _free_standing(c, library)]
    return Design(model.schema_identifier, [c for c in kept if c.types], read_walls, skipped,
                  [c for c in kept if not c.types], _storeys(model, scale), [path.name],
                  [c for c in read_components if c.size is not None])


class _Containers:
    """Which spatial structure holds each element, and its storey, from the containment relations read once
    (IfcOpenShell's `get_container` climbs the hierarchy for every element: 0.3 ms each)."""

    def __init__(self, model: ifcopenshell.file) -> None:
        self._direct = {element.id(): relation.RelatingStructure
                        for relation in model.by_type("IfcRelContainedInSpatialStructure")
                        for element in relation.RelatedElements or ()}
        self._storeys: dict[int, ifcopenshell.entity_instance | None] = {}

    def space(self, element: ifcopenshell.entity_instance) -> ifcopenshell.entity_instance | None:
        direct = self._direct.get(element.id())
        return direct if direct is not None and direct.is_a("IfcSpace") else None

    def storey(self, element: ifcopenshell.entity_instance) -> ifcopenshell.entity_instance | None:
        direct = self._direct.get(element.id())
        if direct is None:  # nested in another element, or not contained: IfcOpenShell's own search
            return ifcopenshell.util.element.get_container(element, ifc_class="IfcBuildingStorey")
        if direct.id() not in self._storeys:
            self._storeys[direct.id()] = _storey_above(direct)
        return self._storeys[direct.id()]


def _storey_above(structure: ifcopenshell.entity_instance) -> ifcopenshell.entity_instance | None:
    """The storey a spatial structure is (or is part of, through aggregation: a space in its storey)."""
    node: ifcopenshell.entity_instance | None = structure
    for _ in range(_MAX_NESTING):  # a model may aggregate in a loop
        if node is None or node.is_a("IfcBuildingStorey"):
            return node
        node = ifcopenshell.util.element.get_aggregate(node)
    return None


def _placement(placement: ifcopenshell.entity_instance, known: dict[int, np.ndarray]) -> np.ndarray:
    """The 4 × 4 matrix of a placement in file units, each shared parent computed once (a model's thousands of
    devices hang off a few storey placements)."""
    key = placement.id()
    if key not in known:
        parent = getattr(placement, "PlacementRelTo", None)
        if not placement.is_a("IfcLocalPlacement") or parent is None:
            known[key] = ifcopenshell.util.placement.get_local_placement(placement)
        else:
            local = ifcopenshell.util.placement.get_axis2placement(placement.RelativePlacement)
            known[key] = _placement(parent, known) @ local
    return known[key]


def _facts(element: ifcopenshell.entity_instance, size: np.ndarray | None, schema: str,
           kind: tuple[str | None, str | None, str | None, str | None]) -> ElementFacts:
    """What a person reads about a component: its class, predefined type, words, and its type object's
    (`_type_facts`)."""
    type_class, type_name, type_predefined, type_element_type = kind
    return ElementFacts(
        ifc_class=element.is_a(), predefined_type=getattr(element, "PredefinedType", None),
        object_type=getattr(element, "ObjectType", None), name=element.Name or "",
        description=getattr(element, "Description", None), type_class=type_class, type_name=type_name,
        type_predefined=type_predefined, type_element_type=type_element_type,
        size=None if size is None else (float(size[0]), float(size[2]), float(size[1])), schema=schema)


def _type_facts(model: ifcopenshell.file) -> dict[int, tuple[str | None, str | None, str | None, str | None]]:
    """Element id → its type object's class, name, predefined type and ElementType, each type read once (a
    model has thousands of devices of a few types)."""
    facts = {}
    for relation in model.by_type("IfcRelDefinesByType"):
        kind = relation.RelatingType
        read = (kind.is_a(), kind.Name, getattr(kind, "PredefinedType", None), getattr(kind, "ElementType", None))
        for element in relation.RelatedObjects or ():
            facts[element.id()] = read
    return facts


def _oriented_size(vertices: np.ndarray) -> np.ndarray:
    """Longer and shorter side of the least-area rectangle around the plan of `vertices`, then their height:
    the size of a box whatever the building's yaw (an axis-aligned box of a plate on a wall turned by 37° is
    a third larger)."""
    (_, sides, _) = cv2.minAreaRect(vertices[:, :2].astype(np.float32))
    long_side, short_side = max(sides), min(sides)
    return np.array([long_side, short_side, float(np.ptp(vertices[:, 2]))])


def _wall_axis(vertices: np.ndarray) -> WallAxis | None:
    """The axis of a straight wall: the least-area rectangle of its plan, when the plan fills it (an L-shaped or
    curved wall has none) and it is thinner than a wall can be."""
    plan = vertices[:, :2].astype(np.float32)
    (cx, cy), (width, depth), angle = cv2.minAreaRect(plan)
    length, thickness = float(max(width, depth)), float(min(width, depth))
    if thickness > _MAX_WALL_THICKNESS_M or cv2.contourArea(cv2.convexHull(plan)) < 0.9 * length * thickness:
        return None
    theta = np.radians(angle if width >= depth else angle + 90.0)
    along = np.array([np.cos(theta), np.sin(theta), 0.0])
    return WallAxis(np.array([cx, cy, float(vertices[:, 2].min())]), along, length, thickness,
                    float(np.ptp(vertices[:, 2])))


def _facing(placement: np.ndarray) -> np.ndarray | None:
    """Where a placement says the element faces, in plan: its local Z when that is horizontal (a face-based
    family stands on the wall face, Z out of it), else its local +Y when the placement is turned about the
    vertical (a wall-hosted family's facing orientation); None for an unturned placement."""
    local_z, local_y = placement[:3, 2], placement[:3, 1]
    if abs(local_z[2]) < 0.3:
        return np.array([local_z[0], local_z[1], 0.0]) / float(np.linalg.norm(local_z[:2]))
    if abs(local_y[2]) < 0.3 and abs(local_y[1] - 1.0) > 1e-9:  # +Y turned away from the world's Y
        return np.array([local_y[0], local_y[1], 0.0]) / float(np.linalg.norm(local_y[:2]))
    return None


def _storeys(model: ifcopenshell.file, scale: float) -> list[DesignStorey]:
    found = []
    for storey in model.by_type("IfcBuildingStorey"):
        elevation = storey.Elevation
        if elevation is None and storey.ObjectPlacement is not None:
            elevation = ifcopenshell.util.placement.get_local_placement(storey.ObjectPlacement)[2, 3]
        found.append(DesignStorey(storey.GlobalId, storey.Name or "", None if elevation is None
                                  else float(elevation) * scale))
    return found


def open_model(path: Path) -> ifcopenshell.file:
    """Open an IFC model, refusing truncated, unreadable or inconsistent files and unsupported schemas with
    one line naming the file (and the entity at fault). Runs in the calling process: `read_design` calls it
    contained; the exporters that edit a design (`pipeline.bim.ifc`) rely on its checks."""
    path = Path(path)
    _check_file(path)
    ifcopenshell.get_log()  # empties the log, so what follows is this file's
    try:
        model = ifcopenshell.open(str(path))
    except Exception as error:  # ifcopenshell raises several error types for unreadable files
        logged = _logged_errors(ifcopenshell.get_log())
        reason = logged[0] if logged else first_line(error)
        raise AsisError(f"{path.name}: not a readable IFC file ({reason[:160]})") from None
    if model.schema_identifier.split("_")[0] not in ("IFC2X3", "IFC4", "IFC4X3"):
        raise AsisError(f"{path.name}: unsupported IFC schema {model.schema_identifier}")
    _check_references(path, model, _logged_errors(ifcopenshell.get_log()))
    _check_placements(path, model)
    return model


def wall_boxes(model: ifcopenshell.file) -> list[tuple[object, tuple[np.ndarray, np.ndarray]]]:
    """Each IfcWall of a model opened with `open_model`, with its world bounding box: ((3,) low, (3,) high)
    in metres. Runs IfcOpenShell's geometry in this process."""
    walls = _of_classes(model, ("IfcWall",))
    boxes = _bounding_boxes(model, walls)
    return [(wall, boxes[wall.id()]) for wall in walls if wall.id() in boxes]


def _check_file(path: Path) -> None:
    """A STEP text file that is complete: its header at the start and `END-ISO-10303-21;` at its end."""
    if not path.is_file():
        raise AsisError(f"{path}: {'a folder, not an IFC file' if path.is_dir() else 'no such IFC file'}")
    if path.suffix.lower() not in STEP_SUFFIXES:
        raise AsisError(f"{path.name}: not an IFC file name (IFC is read as STEP text: "
                        f"{', '.join(STEP_SUFFIXES)})")
    try:
        with open(path, "rb") as stream:
            start = stream.read(64)
            stream.seek(max(0, path.stat().st_size - 256))
            end = stream.read()
    except OSError as error:
        raise AsisError(f"{path.name}: cannot read this IFC file ({os_cause(error)})") from None
    if not start.lstrip(b"\xef\xbb\xbf \t\r\n").startswith(b"ISO-10303-21;"):
        raise AsisError(f"{path.name}: not a readable IFC file (no ISO-10303-21 header at its start)")
    if b"END-ISO-10303-21;" not in end:
        raise AsisError(f"{path.name}: not a readable IFC file (truncated: no END-ISO-10303-21 at its end)")


def _check_references(path: Path, model: ifcopenshell.file, logged: list[str]) -> None:
    """Refuse what IfcOpenShell logged as an error while parsing (an unknown entity, a reference to an entity
    the file does not define: it reads on without them), and loops of references among what geometry and
    placement follow from the walls and components (placements, representations, openings), which
    IfcOpenShell follows until the stack overflows."""
    if logged:
        dangling = _DANGLING.search(logged[0])
        if dangling is None:
            raise AsisError(f"{path.name}: not a readable IFC file ({logged[0][:160]})")
        missing, user, _ = dangling.groups()
        raise AsisError(f"{path.name}: #{user} {_class_of(model, int(user))} refers to #{missing}, which the file "
                        "does not define")
    elements = _of_classes(model, (*COMPONENT_CLASSES, "IfcWall"))
    openings = [rel.RelatedOpeningElement for element in elements
                for rel in getattr(element, "HasOpenings", None) or ()]
    loop = _reference_loop(model, [*elements, *(o for o in openings if o is not None)])
    if loop is not None:
        first = model.by_id(loop[0])
        if len(loop) == 1:
            raise AsisError(f"{path.name}: #{loop[0]} {first.is_a()} refers to itself")
        chain = " → ".join(f"#{k}" for k in [*loop, loop[0]])
        raise AsisError(f"{path.name}: #{loop[0]} {first.is_a()} is part of a loop of references ({chain})")


def _reference_loop(model: ifcopenshell.file, roots: list[ifcopenshell.entity_instance]) -> list[int] | None:
    """The ids of one loop among the references reachable from `roots`, or None (iterative depth-first)."""
    done: set[int] = set()
    for root in roots:
        if root.id() in done:
            continue
        path, on_path = [root.id()], {root.id()}
        stack: list[Iterator[ifcopenshell.entity_instance]] = [_referenced(model, root)]
        while stack:
            child = next(stack[-1], None)
            if child is None:
                stack.pop()
                finished = path.pop()
                on_path.discard(finished)
                done.add(finished)
                continue
            key = child.id()
            if key in on_path:
                return path[path.index(key):]
            if key not in done:
                path.append(key)
                on_path.add(key)
                stack.append(_referenced(model, child))
    return None


def _referenced(model: ifcopenshell.file, entity: ifcopenshell.entity_instance
                ) -> Iterator[ifcopenshell.entity_instance]:
    """The entities `entity`'s attributes refer to (inside lists and typed values too), by IfcOpenShell's own
    one-level traversal (faster than walking the attributes in Python; typed values such as IfcLengthMeasure
    hold no references). It leaves out the entity itself: a placement that refers to itself is
    `_check_placements`' to refuse."""
    return (child for child in model.traverse(entity, max_levels=1)[1:] if child.id())


def _check_placements(path: Path, model: ifcopenshell.file) -> None:
    """Every local placement has the relative placement and location that placement maths needs, and is not
    placed relative to itself (IfcOpenShell would recurse until the stack overflows)."""
    for placement in model.by_type("IfcLocalPlacement"):
        if placement.PlacementRelTo == placement:
            raise AsisError(f"{path.name}: #{placement.id()} IfcLocalPlacement refers to itself")
        relative = placement.RelativePlacement
        if relative is None or getattr(relative, "Location", None) is None:
            raise AsisError(f"{path.name}: #{placement.id()} IfcLocalPlacement has no position (its relative "
                            "placement or location is missing)")


def _check_length_unit(path: Path, model: ifcopenshell.file) -> None:
    """The project's length unit is a length (metres, or a conversion of metres by a positive factor): a model
    whose LENGTHUNIT is a gram or a square foot would read at a wrong scale without complaint."""
    for project in model.by_type("IfcProject"):
        for unit in getattr(project.UnitsInContext, "Units", None) or ():
            if getattr(unit, "UnitType", None) != "LENGTHUNIT":
                continue
            if unit.is_a("IfcSIUnit"):
                if unit.Name != "METRE":
                    raise AsisError(f"{path.name}: its length unit is {unit.Name}, which is not a length")
                continue
            factor = getattr(unit, "ConversionFactor", None)
            base = getattr(factor, "UnitComponent", None)
            dimensions = getattr(unit, "Dimensions", None)
            exponents = None if dimensions is None else tuple(dimensions)
            value = getattr(getattr(factor, "ValueComponent", None), "wrappedValue", None)
            if (base is None or not base.is_a("IfcSIUnit") or base.Name != "METRE"
                    or exponents not in (None, (1, 0, 0, 0, 0, 0, 0))):
                what = "unknown" if base is None else getattr(base, "Name", None) or base.is_a()
                raise AsisError(f"{path.name}: its length unit {getattr(unit, 'Name', '?')} is defined from "
                                f"{what}, which is not a length")
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise AsisError(f"{path.name}: its length unit {getattr(unit, 'Name', '?')} has conversion "
                                f"factor {value!r}, not a positive number of metres")


def _check_reach(path: Path, element: ifcopenshell.entity_instance, coordinates: np.ndarray) -> None:
    """World coordinates beyond Earth-sized bounds (or not finite) are a corrupt model, not a building."""
    if not (np.isfinite(coordinates).all() and np.abs(coordinates).max() <= _REACH_M):
        raise AsisError(f"{path.name}: #{element.id()} {element.is_a()} lies at {np.abs(coordinates).max():.3g} m "
                        f"from the origin; coordinates beyond {_REACH_M:.0e} m are not a building")


def _class_of(model: ifcopenshell.file, key: int) -> str:
    try:
        return model.by_id(key).is_a()
    except RuntimeError:
        return "entity"


def _logged_errors(log: str) -> list[str]:
    """IfcOpenShell's logged errors without their level and time stamp (`[error] [2026-…] text`)."""
    return [printable(re.sub(r"^(\[[^\]]*\] )+", "", line)) for line in log.splitlines()
            if line.startswith("[error]")]


def _of_classes(model: ifcopenshell.file, classes: tuple[str, ...]) -> list:
    found = {}
    for name in classes:
        try:
            for element in model.by_type(name):
                found[element.id()] = element
        except RuntimeError:  # the class does not exist in this schema (IfcSign before IFC4X3)
            continue
    return list(found.values())


def _bounding_boxes(model: ifcopenshell.file, elements: list) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """World bounding boxes (metres) by element id."""
    return {key: (vertices.min(axis=0), vertices.max(axis=0)) for key, vertices in _shapes(model, elements).items()}


def _shapes(model: ifcopenshell.file, elements: list, colours: dict[int, tuple[int, int, int]] | None = None,
            threads: int | None = None) -> dict[int, np.ndarray]:
    """The world vertices (n, 3) in metres of each element's shape by element id; fills `colours` with each
    shape's first style colour."""
    shapes: dict[int, np.ndarray] = {}
    for shape in world_shapes(model, elements, threads=threads):
        vertices = np.asarray(shape.geometry.verts, float).reshape(-1, 3)
        if len(vertices):
            shapes[shape.id] = vertices
        if colours is not None and shape.geometry.materials:
            rgb = shape.geometry.materials[0].diffuse.components
            red, green, blue = (int(round(255 * float(c))) for c in rgb[:3])
            colours[shape.id] = (red, green, blue)
    return shapes


def world_shapes(model: ifcopenshell.file, elements: list, *,
                 kernel: GeometryKernel = "hybrid-cgal-simple-opencascade", threads: int | None = None
                 ) -> Iterator[Any]:
    """IfcOpenShell's triangulated shapes of `elements` in world metres, in the order its threads finish.

    The hybrid kernel (CGAL's simple extrusions, OpenCascade for the rest) gives the same boxes as OpenCascade
    alone on every model we have, 5× faster (5,000 Revit-like devices: 1.9 s instead of 10.7 s); its faces of
    layered walls differ, so surfaces for alignment take OpenCascade. Only vertices and triangles are used
    (boxes, axes, planes): no normals, and openings do not move a wall's faces. `threads` defaults to one per
    core (a second thread slows simple models down by a third, and speeds up ones of booleans by a half).
    """
    if not elements:
        return
    settings = ifcopenshell.geom.settings()
    settings.set("use-world-coords", True)
    settings.set("no-normals", True)
    settings.set("disable-opening-subtractions", True)
    iterator = ifcopenshell.geom.iterator(settings, model, threads or max(1, multiprocessing.cpu_count()),
                                          include=elements, geometry_library=kernel)
    if not iterator.initialize():
        return
    while True:
        yield iterator.get()
        if not iterator.next():
            break


def _free_standing(element: DesignElement, library: Library) -> bool:
    """Every library type the element may be stands on the floor (`"free_standing": true` entries)."""
    entries = [library.entry(kind) for kind in element.types]
    return bool(entries) and all(entry is not None and entry.free_standing for entry in entries)


def _is_structure(element: DesignElement) -> bool:
    """Proxies and furniture larger than a wall component (a kitchen, a cupboard) are not checked."""
    return element.size is not None and float(np.max(element.size)) > 1.5
