"""Reading as-designed IFC models (IFC2X3, IFC4, IFC4X3): walls and small components in world metres.

Geometry comes from `ifcopenshell.geom` with world coordinates (one iterator over all elements, far faster
than a shape each), in metres whatever the file's units. Elements without geometry fall back to their
placement; elements with neither are listed as skipped.
"""

from __future__ import annotations

import multiprocessing
from dataclasses import dataclass, field
from pathlib import Path

import ifcopenshell
import ifcopenshell.geom
import ifcopenshell.util.element
import ifcopenshell.util.placement
import ifcopenshell.util.unit
import numpy as np

from pipeline.bim.ifc import ifc_class_for
from pipeline.errors import AsisError
from pipeline.library import Library

COMPONENT_CLASSES = ("IfcOutlet", "IfcSwitchingDevice", "IfcAlarm", "IfcFireSuppressionTerminal", "IfcSign",
                     "IfcLightFixture", "IfcFlowTerminal", "IfcSensor", "IfcFurnishingElement",
                     "IfcBuildingElementProxy")
_SIZE_TOLERANCE_M = 0.05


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


@dataclass
class Design:
    schema: str
    components: list[DesignElement]
    walls: list[DesignElement]
    skipped: list[str] = field(default_factory=list)


def read_design(path: Path, library: Library) -> Design:
    model = open_model(path)
    skipped: list[str] = []
    components = _of_classes(model, COMPONENT_CLASSES)
    walls = _of_classes(model, ("IfcWall",))
    colours: dict[int, tuple[int, int, int]] = {}
    boxes = _bounding_boxes(model, components + walls, colours)
    scale = ifcopenshell.util.unit.calculate_unit_scale(model)
    read_components, read_walls = [], []
    for element, out in [(e, read_components) for e in components] + [(e, read_walls) for e in walls]:
        box = boxes.get(element.id())
        if box is not None:
            center, size = (box[0] + box[1]) / 2, box[1] - box[0]
        elif element.ObjectPlacement is not None:
            center = ifcopenshell.util.placement.get_local_placement(element.ObjectPlacement)[:3, 3] * scale
            size = None
        else:
            skipped.append(f"{element.is_a()} {element.GlobalId} ({element.Name or 'unnamed'}): no placement or "
                           "geometry")
            continue
        predefined = ifcopenshell.util.element.get_predefined_type(element)
        kind = _library_type(element, predefined, size, library, model.schema_identifier)
        out.append(DesignElement(element.GlobalId, element.is_a(), predefined, element.Name or "", center, size, kind,
                                 colours.get(element.id())))
    return Design(model.schema_identifier, [c for c in read_components if not _is_structure(c)], read_walls,
                  skipped)


def open_model(path: Path) -> ifcopenshell.file:
    """Open an IFC model, refusing truncated or unreadable files and unsupported schemas with one line."""
    path = Path(path)
    if not path.is_file():
        raise AsisError(f"{path}: no such IFC file")
    if path.suffix.lower() == ".ifc" and not _ends_properly(path):
        raise AsisError(f"{path.name}: not a readable IFC file (truncated: no END-ISO-10303-21 at its end)")
    try:
        model = ifcopenshell.open(str(path))
    except Exception as error:  # ifcopenshell raises several error types for unreadable files
        raise AsisError(f"{path.name}: not a readable IFC file ({str(error).splitlines()[0][:120]})") from None
    if model.schema_identifier.split("_")[0] not in ("IFC2X3", "IFC4", "IFC4X3"):
        raise AsisError(f"{path.name}: unsupported IFC schema {model.schema_identifier}")
    return model


def wall_boxes(model: ifcopenshell.file) -> list[tuple[object, tuple[np.ndarray, np.ndarray]]]:
    """Each IfcWall with its world bounding box in metres."""
    walls = _of_classes(model, ("IfcWall",))
    boxes = _bounding_boxes(model, walls)
    return [(wall, boxes[wall.id()]) for wall in walls if wall.id() in boxes]


def _ends_properly(path: Path) -> bool:
    """STEP files end with END-ISO-10303-21; a file cut short does not (ifcopenshell reads what is there)."""
    with open(path, "rb") as stream:
        stream.seek(max(0, path.stat().st_size - 256))
        return b"END-ISO-10303-21" in stream.read()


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
    boxes = {}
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
            colours[shape.id] = tuple(int(round(255 * float(c))) for c in rgb)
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
