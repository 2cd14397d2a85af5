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

import multiprocessing
import re
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import ifcopenshell
import ifcopenshell.geom
import ifcopenshell.util.element
import ifcopenshell.util.placement
import ifcopenshell.util.unit
import numpy as np

from pipeline.bim.ifc import ifc_class_for
from pipeline.contained import preload, run_contained
from pipeline.errors import AsisError, first_line, os_cause, printable
from pipeline.library import Library
from pipeline.progress import Progress

COMPONENT_CLASSES = ("IfcOutlet", "IfcSwitchingDevice", "IfcAlarm", "IfcFireSuppressionTerminal", "IfcSign",
                     "IfcLightFixture", "IfcFlowTerminal", "IfcSensor", "IfcFurnishingElement",
                     "IfcBuildingElementProxy")
_SIZE_TOLERANCE_M = 0.05
STEP_SUFFIXES = (".ifc", ".stp", ".step")
"""IFC as STEP text (ISO 10303-21), the only form read: it must start with its header and end with its
`END-ISO-10303-21;` line (IfcOpenShell reads a file cut short without complaint)."""
_REACH_M = 1e8
"""As `pipeline.models.Metres`: georeferenced models reach ~10^7 m."""
READ_TIMEOUT_S = 900.0
"""A model that takes longer than this to read is taken as hanging the geometry engine (the largest real
model we know reads in ~5 s)."""
preload(__name__)  # a design read in a child costs ~0.05 s more than in-process instead of ~0.5 s

_DANGLING = re.compile(r"Instance reference #(\d+) used by instance #(\d+) at attribute index (\d+) not found")


@dataclass(frozen=True)
class DesignElement:
    global_id: str
    ifc_class: str
    predefined_type: str | None
    name: str
    center: np.ndarray
    """(3,) world metres, centre of the bounding box (or the placement without geometry)."""
    size: np.ndarray | None
    """(3,) bounding box extents, metres, when the element has geometry."""
    type: str
    """The library type it corresponds to, or CLASS.PREDEFINEDTYPE when none does."""
    colour: tuple[int, int, int] | None = None
    """Diffuse colour of its style, 0–255, when the model gives one."""
    storey: str | None = None
    """Name of the storey that contains it (through spaces and other containers), when the model says."""


@dataclass
class Design:
    """What `read_design` found in a model."""

    schema: str
    """As the file declares it: IFC2X3, IFC4, IFC4X3_ADD2, …"""
    components: list[DesignElement]
    """Wall components (COMPONENT_CLASSES), larger-than-component furniture and proxies left out."""
    walls: list[DesignElement]
    skipped: list[str] = field(default_factory=list)
    """Elements with neither geometry nor placement, one line each."""


def read_design(path: Path, library: Library, *, progress: Progress | None = None) -> Design:
    """The walls and wall components of an as-designed IFC model, in world metres.

    Args:
        path: an IFC file as STEP text (`.ifc`, `.stp`, `.step`; IFC2X3, IFC4 or IFC4X3), any length unit.
        library: the object library; each component gets the type of the library entry exported as its IFC
            class and predefined type (closest in size), else `CLASS.PREDEFINEDTYPE`.
        progress: passed to the child process that reads the model (Cancel stops it).

    Returns a `Design`: components (centre (3,) and bounding-box size (3,) in metres, type, colour 0–255) and
    walls, with elements that have neither geometry nor placement listed in `skipped`. Components larger
    than 1.5 m (kitchens, cupboards) are left out. Raises `AsisError` naming the file (and the entity) for a
    missing, truncated, unreadable or inconsistent model; a crash of IfcOpenShell itself is a `NativeCrash`.
    """
    path = Path(path)
    _check_file(path)
    return run_contained(_read_design, path, library, path=path, reader="IfcOpenShell", progress=progress,
                         timeout_s=READ_TIMEOUT_S)


def _read_design(path: Path, library: Library, *, progress: Progress | None = None) -> Design:
    """`read_design` in the child process; IfcOpenShell's own exceptions on malformed input become one line."""
    try:
        return _design_of(path, open_model(path), library)
    except AsisError:
        raise
    except Exception as error:  # IfcOpenShell's readers raise what the C++ and util code meet on bad input
        raise AsisError(f"{path.name}: not a readable IFC file ({type(error).__name__}: "
                        f"{first_line(error)})") from None


def _design_of(path: Path, model: ifcopenshell.file, library: Library) -> Design:
    skipped: list[str] = []
    components = _of_classes(model, COMPONENT_CLASSES)
    walls = _of_classes(model, ("IfcWall",))
    colours: dict[int, tuple[int, int, int]] = {}
    boxes = _bounding_boxes(model, components + walls, colours)
    scale = ifcopenshell.util.unit.calculate_unit_scale(model)
    read_components: list[DesignElement] = []
    read_walls: list[DesignElement] = []
    for element, out in [(e, read_components) for e in components] + [(e, read_walls) for e in walls]:
        box = boxes.get(element.id())
        if box is not None:
            _check_reach(path, element, np.concatenate(box))
            center, size = (box[0] + box[1]) / 2, box[1] - box[0]
        elif element.ObjectPlacement is not None:
            center = ifcopenshell.util.placement.get_local_placement(element.ObjectPlacement)[:3, 3] * scale
            _check_reach(path, element, center)
            size = None
        else:
            skipped.append(f"{element.is_a()} {element.GlobalId} ({element.Name or 'unnamed'}): no placement or "
                           "geometry")
            continue
        predefined = ifcopenshell.util.element.get_predefined_type(element)
        kind = _library_type(element, predefined, size, library, model.schema_identifier)
        storey = ifcopenshell.util.element.get_container(element, ifc_class="IfcBuildingStorey")
        out.append(DesignElement(element.GlobalId, element.is_a(), predefined, element.Name or "", center, size, kind,
                                 colours.get(element.id()), None if storey is None else storey.Name))
    return Design(model.schema_identifier, [c for c in read_components if not _is_structure(c)], read_walls,
                  skipped)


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
    loop = _reference_loop([*elements, *(o for o in openings if o is not None)])
    if loop is not None:
        first = model.by_id(loop[0])
        if len(loop) == 1:
            raise AsisError(f"{path.name}: #{loop[0]} {first.is_a()} refers to itself")
        chain = " → ".join(f"#{k}" for k in [*loop, loop[0]])
        raise AsisError(f"{path.name}: #{loop[0]} {first.is_a()} is part of a loop of references ({chain})")


def _reference_loop(roots: list[ifcopenshell.entity_instance]) -> list[int] | None:
    """The ids of one loop among the references reachable from `roots`, or None (iterative depth-first)."""
    done: set[int] = set()
    for root in roots:
        if root.id() in done:
            continue
        path, on_path = [root.id()], {root.id()}
        stack: list[Iterator[ifcopenshell.entity_instance]] = [_referenced(root)]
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
                stack.append(_referenced(child))
    return None


def _referenced(entity: ifcopenshell.entity_instance) -> Iterator[ifcopenshell.entity_instance]:
    """The entities `entity`'s attributes refer to (inside lists and typed values too)."""
    pending = list(entity)
    while pending:
        value = pending.pop()
        if isinstance(value, ifcopenshell.entity_instance):
            if value.id():
                yield value
            else:  # a typed value such as IfcLengthMeasure(2.0) wraps its content
                pending.extend(value)
        elif isinstance(value, tuple):
            pending.extend(value)


def _check_placements(path: Path, model: ifcopenshell.file) -> None:
    """Every local placement has the relative placement and location that placement maths needs."""
    for placement in model.by_type("IfcLocalPlacement"):
        relative = placement.RelativePlacement
        if relative is None or getattr(relative, "Location", None) is None:
            raise AsisError(f"{path.name}: #{placement.id()} IfcLocalPlacement has no position (its relative "
                            "placement or location is missing)")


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


def _bounding_boxes(model: ifcopenshell.file, elements: list,
                    colours: dict[int, tuple[int, int, int]] | None = None) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """World bounding boxes (metres) by element id; fills `colours` with each shape's first style colour."""
    if not elements:
        return {}
    settings = ifcopenshell.geom.settings()
    settings.set("use-world-coords", True)
    boxes: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    iterator = ifcopenshell.geom.iterator(settings, model, max(1, multiprocessing.cpu_count()), include=elements)
    if not iterator.initialize():
        return boxes
    while True:
        shape = iterator.get()
        vertices = np.asarray(shape.geometry.verts, float).reshape(-1, 3)
        if len(vertices):
            boxes[shape.id] = (vertices.min(axis=0), vertices.max(axis=0))
        if colours is not None and shape.geometry.materials:
            rgb = shape.geometry.materials[0].diffuse.components
            red, green, blue = (int(round(255 * float(c))) for c in rgb[:3])
            colours[shape.id] = (red, green, blue)
        if not iterator.next():
            break
    return boxes


def _library_type(element, predefined: str | None, size: np.ndarray | None, library: Library, schema: str) -> str:
    """The library entry exported as this class and type (as `ifc_class_for` maps it), closest in size."""
    ifc_class = element.is_a()
    raw = getattr(element, "PredefinedType", None)
    # USERDEFINED says nothing by itself: the ObjectType names the kind
    written = getattr(element, "ObjectType", None) if raw == "USERDEFINED" else (raw or predefined)
    candidates = []
    for entry in library.entries:
        entry_class, entry_predefined, entry_object_type = ifc_class_for(entry.name, library, schema)
        entry_kind = entry_object_type if entry_predefined == "USERDEFINED" else entry_predefined
        if entry_class == ifc_class and (written is None or entry_kind == written):
            candidates.append(entry)
    if not candidates:
        return f"{ifc_class}.{predefined}" if predefined else ifc_class
    if size is None or len(candidates) == 1:
        return candidates[0].name
    extents = sorted(size, reverse=True)[:2]

    def mismatch(entry) -> float:
        wanted = sorted(np.asarray(entry.size_mm[:2]) / 1000, reverse=True)
        return float(np.abs(np.subtract(extents, wanted)).max())

    best = min(candidates, key=mismatch)
    return best.name if mismatch(best) <= _SIZE_TOLERANCE_M * 3 else candidates[0].name


def _is_structure(element: DesignElement) -> bool:
    """Proxies and furniture larger than a wall component (a kitchen, a cupboard) are not checked."""
    return element.size is not None and float(np.max(element.size)) > 1.5
