"""A federated design: several IFC files (architecture, electrical, fire safety, …) read as one model.

Each discipline exports its own file, in its own units and schema, with its own storeys: Revit's electrical
model of a house has storeys of other GlobalIds and names than the architecture's, and its file is in feet.
So storeys are matched by elevation (then by name when a file gives no elevation) to those of the first file
that has walls; walls come from the files that have them, components from all, each remembering its file.

Services models place a wall device by its family origin, a few cm from the wall's *axis* (a median 6 cm, up to
28 cm on a real model), not on the face a scanner sees. `carry_to_faces` moves each component near a wall axis
onto the face it is seen from: the one its placement faces, else the one towards the IfcSpace that contains it,
else the side of the axis it stands on; on the axis itself the face is left for the check to take from the
scans.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from pipeline.bim.design import Design, DesignElement, DesignStorey, DesignWall, read_design
from pipeline.bim.typing import Mapping
from pipeline.errors import AsisError
from pipeline.library import Library
from pipeline.progress import Progress

STOREY_TOLERANCE_M = 0.25
"""Storeys of two files within this of each other's elevation are one storey (Revit rounds levels)."""
WALL_REACH_M = 0.3
"""A component within this of a wall's face (or inside the wall) is on that wall."""
_ON_AXIS_M = 0.005


def read_federation(paths: Sequence[Path], library: Library, *, mapping: Mapping | None = None,
                    progress: Progress | None = None) -> Design:
    """The walls and components of one or more design files as one design, components on their wall's face.

    Args:
        paths: IFC files (`read_design` reads each, in its own units and schema, in a child process).
        library: the object library the components are typed to.
        mapping: the user's mapping file, which overrides the typing rules where it matches.
        progress: passed to each file's reading.

    Returns the joined `Design`: storeys named as in the first file that has walls, each element's `file` its
    file's name. Raises `AsisError` naming the file when one cannot be read, when no file has walls (a services
    model alone cannot say where its devices are seen), or when a storey that holds elements matches no storey
    of the architecture.
    """
    paths = [Path(p) for p in paths]
    resolved = [p.resolve() for p in paths]
    twice = next((p for k, p in enumerate(paths) if resolved[k] in resolved[:k]), None)
    if twice is not None:
        raise AsisError(f"{twice.name}: given twice as --design (each of its elements would be checked twice)")
    labels = _labels(paths)
    cores = os.cpu_count() or 1
    side_by_side = max(1, min(len(paths), cores))
    with ThreadPoolExecutor(max_workers=side_by_side) as pool:
        # each file is read in a child process of its own (the threads only wait for them), sharing the cores
        reads = [pool.submit(read_design, path, library, mapping=mapping, threads=max(1, cores // side_by_side),
                             progress=progress) for path in paths]
        designs = [_relabelled(read.result(), label) for read, label in zip(reads, labels)]
    reference = next((d for d in designs if d.walls), None)
    if reference is None:
        named = labels[0] if len(labels) == 1 else ", ".join(labels)
        raise AsisError(f"{named}: no walls in {'this design' if len(labels) == 1 else 'any of these designs'}; "
                        "give the architecture model too (--design ARCH.ifc): devices are checked on its walls")
    components: list[DesignElement] = []
    not_checked: list[DesignElement] = []
    walls: list[DesignWall] = []
    objects: list[DesignElement] = []
    for design in designs:
        names = _storey_names(design, reference)
        components += [dataclasses.replace(e, storey=names.get(e.storey, e.storey)) for e in design.components]
        not_checked += [dataclasses.replace(e, storey=names.get(e.storey, e.storey)) for e in design.not_checked]
        walls += [dataclasses.replace(w, storey=names.get(w.storey, w.storey)) for w in design.walls]
        objects += [dataclasses.replace(e, storey=names.get(e.storey, e.storey)) for e in design.objects]
    return Design("+".join(dict.fromkeys(d.schema for d in designs)), carry_to_faces(components, walls), walls,
                  [line for d in designs for line in d.skipped], not_checked, list(reference.storeys), labels,
                  objects)


def carry_to_faces(components: Sequence[DesignElement], walls: Sequence[DesignWall]) -> list[DesignElement]:
    """Each component within `WALL_REACH_M` of a straight wall, moved onto the face it is seen from (module
    docstring), with `on_wall` the wall's GlobalId, `face_normal` pointing into the room and `axis_offset_m`
    how far its design position stood off that face; other components as they are."""
    straight = [w for w in walls if w.axis is not None]
    nearest = _nearest_walls(np.array([e.center for e in components]).reshape(-1, 3), straight)
    carried = []
    for element, index in zip(components, nearest):
        if index < 0:
            carried.append(element)
            continue
        wall = straight[index]
        axis = wall.axis
        assert axis is not None
        normal = axis.normal
        offset = float((element.center - axis.middle) @ normal)
        side = _side(element, normal, offset, axis.middle)
        if side == 0:
            carried.append(dataclasses.replace(element, on_wall=wall.global_id, face_normal=None,
                                               axis_offset_m=offset))
            continue
        face_point = element.center - normal * (offset - side * axis.thickness / 2)
        carried.append(dataclasses.replace(element, center=face_point, on_wall=wall.global_id,
                                           face_normal=normal * side, axis_offset_m=offset - side * axis.thickness / 2))
    return carried


def _side(element: DesignElement, normal: np.ndarray, offset: float, middle: np.ndarray) -> int:
    """+1 or −1: the face of the wall (along `normal`) the component is seen from; 0 when nothing says."""
    if element.facing is not None and abs(float(element.facing @ normal)) > 0.7:
        return 1 if float(element.facing @ normal) > 0 else -1
    if element.space_center is not None and abs(towards := float((element.space_center - middle) @ normal)) > 0.1:
        return 1 if towards > 0 else -1
    if abs(offset) >= _ON_AXIS_M:
        return 1 if offset > 0 else -1
    return 0


def _nearest_walls(points: np.ndarray, walls: Sequence[DesignWall]) -> np.ndarray:
    """(N,) index into `walls` (all straight) of the wall whose axis is nearest each point among those it lies
    on or within reach of, −1 where none is; vectorised over walls (a site has thousands)."""
    if not len(walls) or not len(points):
        return np.full(len(points), -1)
    axes = [w.axis for w in walls]
    middle = np.array([a.middle for a in axes])  # type: ignore[union-attr]
    along = np.array([a.along for a in axes])  # type: ignore[union-attr]
    normal = np.array([a.normal for a in axes])  # type: ignore[union-attr]
    thickness, length, height = (np.array([getattr(a, k) for a in axes]) for k in ("thickness", "length", "height"))
    found = np.full(len(points), -1)
    for k, point in enumerate(points):
        relative = point - middle
        across = np.abs(np.einsum("ij,ij->i", relative, normal))
        reach = ((across <= thickness / 2 + WALL_REACH_M)
                 & (np.abs(np.einsum("ij,ij->i", relative, along)) <= length / 2 + 0.05)
                 & (relative[:, 2] >= -0.05) & (relative[:, 2] <= height + 0.05))
        if reach.any():
            found[k] = int(np.flatnonzero(reach)[np.argmin(across[reach])])
    return found


def _storey_names(design: Design, reference: Design) -> dict[str | None, str | None]:
    """This design's storey names → the reference's, by elevation, then by name; a storey that holds elements
    and matches none is refused."""
    if design is reference:
        return {}
    used = {e.storey for e in [*design.components, *design.not_checked, *design.objects]} | \
        {w.storey for w in design.walls}
    names: dict[str | None, str | None] = {}
    for storey in design.storeys:
        match = _matching_storey(storey, reference.storeys)
        if match is not None:
            names[storey.name] = match.name
        elif storey.name in used:
            known = ", ".join(f"{s.name!r} at {s.elevation:.2f} m" if s.elevation is not None else repr(s.name)
                              for s in reference.storeys)
            where = f"at {storey.elevation:.2f} m " if storey.elevation is not None else ""
            raise AsisError(f"{design.files[0]}: storey {storey.name!r} {where}matches no storey of "
                            f"{reference.files[0]} ({known or 'it has none'})")
    return names


def _matching_storey(storey: DesignStorey, others: Sequence[DesignStorey]) -> DesignStorey | None:
    if storey.elevation is not None:
        placed = [s for s in others if s.elevation is not None]
        if placed:
            nearest = min(placed, key=lambda s: abs(s.elevation - storey.elevation))  # type: ignore[operator]
            assert nearest.elevation is not None
            if abs(nearest.elevation - storey.elevation) <= STOREY_TOLERANCE_M:
                return nearest
            return None
    return next((s for s in others if s.name.strip().lower() == storey.name.strip().lower()), None)


def _labels(paths: Sequence[Path]) -> list[str]:
    """File names, or whole paths where two files share a name."""
    names = [p.name for p in paths]
    return [str(p) if names.count(p.name) > 1 else p.name for p in paths]


def _relabelled(design: Design, label: str) -> Design:
    def relabel(items: list) -> list:
        return [dataclasses.replace(item, file=label) for item in items]

    return dataclasses.replace(design, components=relabel(design.components), walls=relabel(design.walls),
                               not_checked=relabel(design.not_checked), objects=relabel(design.objects),
                               files=[label])
