"""The surfaces of an as-designed model a laser scanner would see: walls, slabs, ceilings and columns as
triangles in world metres, and the large vertical planar faces of its walls, for aligning scans to it
(`pipeline.bim.align`).

Geometry comes from `ifcopenshell.geom` with world coordinates (one iterator over all elements, metres whatever
the file's unit), like `pipeline.bim.design.read_design`, and for the same reason runs contained: IfcOpenShell
can crash on corrupt input, so each file is opened (`open_model` checks it) and triangulated in a child
process. The planar faces are the wall triangles grouped by plane (connected components of a KD-tree's
neighbour graph over normal and offset, scipy), so a face split into many triangles around its openings is
still one face.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from pipeline.bim.design import READ_TIMEOUT_S, open_model, world_shapes
from pipeline.contained import preload, run_contained
from pipeline.errors import AsisError, first_line
from pipeline.progress import Progress

SURFACE_CLASSES = ("IfcWall", "IfcSlab", "IfcCovering", "IfcColumn")
"""What a scan of a building's rooms sees of its design (IfcWall includes IfcWallStandardCase)."""
COVERING_TYPES = ("CEILING", "FLOORING", "NOTDEFINED", "USERDEFINED", None)
"""Coverings a scanner sees from the room; cladding, roofing and insulation are outside or inside walls."""
VERTICAL_SINE = 0.02
"""A triangle within ~1.1° of vertical is part of a vertical face."""
FACE_ANGLE_RAD = np.deg2rad(0.5)
FACE_OFFSET_M = 0.005
"""Triangles of one element whose normals and offsets differ by less than these lie on one planar face."""
MIN_FACE_WIDTH_M = 0.6
MIN_FACE_HEIGHT_M = 0.5
"""A wall's faces narrower or lower than these (its ends, its top, the reveals of its openings) are not faces
a scan's wall can lie on."""
preload(__name__)


@dataclass(frozen=True)
class PlanarFaces:
    """Large vertical planar faces of the design's walls, one row each; `u = Z × normal` runs along a face."""

    normal: np.ndarray
    """(F, 3) unit, horizontal, out of the wall's solid (toward the room it bounds)."""
    offset: np.ndarray
    """(F,) metres: the face's plane is `normal · x = offset`."""
    s_range: np.ndarray
    """(F, 2) metres: the face's extent along `u`, as `u · x` of its ends."""
    z_range: np.ndarray
    """(F, 2) metres: its lowest and highest point."""
    area: np.ndarray
    """(F,) m² of its triangles (openings are not counted)."""
    element: np.ndarray
    """(F,) int: the element it belongs to, an index into `DesignSurfaces.global_ids`."""

    @property
    def u(self) -> np.ndarray:
        """(F, 3) unit along each face: Z × normal, as `WallFrame.vertical`."""
        return np.column_stack([-self.normal[:, 1], self.normal[:, 0], np.zeros(len(self.normal))])

    def __len__(self) -> int:
        return len(self.offset)


@dataclass(frozen=True)
class DesignSurfaces:
    """The triangles of a design's walls, slabs, coverings and columns, world metres, and its walls' faces."""

    vertices: np.ndarray
    """(V, 3) float64 world metres."""
    triangles: np.ndarray
    """(T, 3) int64 indices into `vertices`, counter-clockwise seen from outside the solid."""
    element: np.ndarray
    """(T,) int: each triangle's element, an index into `global_ids`."""
    global_ids: tuple[str, ...]
    """Per element."""
    classes: tuple[str, ...]
    """Per element: IfcWall, IfcWallStandardCase, IfcSlab, IfcCovering, IfcColumn."""
    files: tuple[str, ...]
    """Per element: the name of the design file it comes from."""
    faces: PlanarFaces
    """The large vertical planar faces of the walls."""

    @property
    def triangle_normals(self) -> np.ndarray:
        """(T, 3) unit normals of the triangles (zero for degenerate ones)."""
        corners = self.vertices[self.triangles]
        cross = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
        length = np.linalg.norm(cross, axis=1, keepdims=True)
        return np.divide(cross, length, out=np.zeros_like(cross), where=length > 0)

    @property
    def triangle_areas(self) -> np.ndarray:
        """(T,) m²."""
        corners = self.vertices[self.triangles]
        return np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1) / 2


@dataclass(frozen=True)
class _FileMesh:
    """What the child process sends back for one file: triangles per element."""

    vertices: np.ndarray
    triangles: np.ndarray
    element: np.ndarray
    global_ids: list[str]
    classes: list[str]


def read_design_surfaces(paths: Sequence[Path], *, progress: Progress | None = None) -> DesignSurfaces:
    """The scannable surfaces of one or more as-designed IFC models (a federated design), world metres.

    Args:
        paths: IFC files as STEP text (IFC2X3, IFC4, IFC4X3), any length unit, all in one site frame.
        progress: passed to each child process that reads a model (Cancel stops it).

    Returns a `DesignSurfaces`: the triangles of every IfcWall, IfcSlab, IfcCovering (ceilings, floorings) and
    IfcColumn with their element's GlobalId, class and file, and the walls' large vertical planar faces.
    Raises `AsisError` naming the file for a missing, truncated, unreadable or inconsistent model, a crash of
    IfcOpenShell on it (`NativeCrash`), or when no file has any of those elements with geometry.
    """
    meshes: list[tuple[str, _FileMesh]] = []
    for path in map(Path, paths):
        mesh = run_contained(_read_surfaces, path, path=path, reader="IfcOpenShell", progress=progress,
                             timeout_s=READ_TIMEOUT_S)
        meshes.append((path.name, mesh))
    if not any(len(mesh.triangles) for _, mesh in meshes):
        names = ", ".join(name for name, _ in meshes) or "no design file"
        raise AsisError(f"{names}: no wall, slab, covering or column with geometry to align the scans to")
    return surfaces_of(meshes)


def surfaces_of(meshes: Sequence[tuple[str, _FileMesh]]) -> DesignSurfaces:
    """The meshes of several files (name, mesh) as one `DesignSurfaces`, with the walls' planar faces."""
    vertices, triangles, element = [], [], []
    global_ids: list[str] = []
    classes: list[str] = []
    files: list[str] = []
    base = 0
    for name, mesh in meshes:
        vertices.append(mesh.vertices)
        triangles.append(mesh.triangles + base)
        element.append(mesh.element + len(global_ids))
        base += len(mesh.vertices)
        global_ids += mesh.global_ids
        classes += mesh.classes
        files += [name] * len(mesh.global_ids)
    surfaces = DesignSurfaces(np.concatenate(vertices) if vertices else np.zeros((0, 3)),
                              np.concatenate(triangles) if triangles else np.zeros((0, 3), np.int64),
                              np.concatenate(element) if element else np.zeros(0, np.int64),
                              tuple(global_ids), tuple(classes), tuple(files), _no_faces())
    return DesignSurfaces(surfaces.vertices, surfaces.triangles, surfaces.element, surfaces.global_ids,
                          surfaces.classes, surfaces.files, planar_wall_faces(surfaces))


def _read_surfaces(path: Path, *, progress: Progress | None = None) -> _FileMesh:
    """`read_design_surfaces` for one file, in the child process; IfcOpenShell's exceptions become one line."""
    try:
        return _mesh_of(path)
    except AsisError:
        raise
    except Exception as error:  # IfcOpenShell's readers raise what the C++ and util code meet on bad input
        raise AsisError(f"{path.name}: not a readable IFC file ({type(error).__name__}: "
                        f"{first_line(error)})") from None


def _mesh_of(path: Path) -> _FileMesh:
    import ifcopenshell.util.element

    model = open_model(path)
    by_id = {}
    for name in SURFACE_CLASSES:  # each class with its subclasses (IfcWallStandardCase)
        for element in model.by_type(name):
            if not element.is_a("IfcCovering") or (
                    ifcopenshell.util.element.get_predefined_type(element) in COVERING_TYPES):
                by_id[element.id()] = element
    elements = list(by_id.values())
    shapes: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    for shape in world_shapes(model, elements, kernel="opencascade"):
        vertices = np.asarray(shape.geometry.verts, float).reshape(-1, 3)
        faces = np.asarray(shape.geometry.faces, np.int64).reshape(-1, 3)
        if len(faces) and shape.id in by_id:
            shapes[shape.id] = (vertices, faces)
    order = [key for key in by_id if key in shapes]  # the file's order: the iterator's threads finish in any
    vertices_list, triangles_list, element_list = [], [], []
    base = 0
    for index, key in enumerate(order):
        vertices, faces = shapes[key]
        if not np.isfinite(vertices).all():
            raise AsisError(f"{path.name}: #{key} {by_id[key].is_a()} has geometry that is not finite")
        vertices_list.append(vertices)
        triangles_list.append(faces + base)
        element_list.append(np.full(len(faces), index, np.int64))
        base += len(vertices)
    return _FileMesh(np.concatenate(vertices_list) if order else np.zeros((0, 3)),
                     np.concatenate(triangles_list) if order else np.zeros((0, 3), np.int64),
                     np.concatenate(element_list) if order else np.zeros(0, np.int64),
                     [by_id[key].GlobalId for key in order], [by_id[key].is_a() for key in order])


def planar_wall_faces(surfaces: DesignSurfaces) -> PlanarFaces:
    """The large vertical planar faces of `surfaces`' walls (IfcWall and its subclasses).

    Vertical wall triangles are grouped per element by plane: each becomes a point (normal / angle tolerance,
    offset / offset tolerance, element), and the connected components of the graph joining points within
    distance 1 of each other (a KD-tree's pairs) are the faces, so tolerances chain across a face's triangles.
    """
    is_wall = np.array([name.startswith("IfcWall") for name in surfaces.classes], bool)
    normals, areas = surfaces.triangle_normals, surfaces.triangle_areas
    keep = np.flatnonzero(is_wall[surfaces.element] if len(surfaces.classes) else np.zeros(0, bool))
    keep = keep[(np.abs(normals[keep, 2]) < VERTICAL_SINE) & (areas[keep] > 1e-8)]
    if not len(keep):
        return _no_faces()
    horizontal = normals[keep, :2] / np.linalg.norm(normals[keep, :2], axis=1, keepdims=True)
    corners = surfaces.vertices[surfaces.triangles[keep]]
    offsets = np.einsum("ij,ij->i", corners.mean(axis=1)[:, :2], horizontal)
    element = surfaces.element[keep]
    features = np.column_stack([horizontal / FACE_ANGLE_RAD, offsets / FACE_OFFSET_M, element * 1e3])
    # identical planes are most of the triangles: group those first, so the graph has one node per plane
    rounded, node = np.unique(np.round(features * 4) / 4, axis=0, return_inverse=True)
    pairs = cKDTree(rounded).query_pairs(1.0, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(rounded), len(rounded)))
    _, component = connected_components(graph, directed=False)
    face = component[node.ravel()]
    count = int(face.max()) + 1
    weight = areas[keep]
    total = np.bincount(face, weight, count)
    summed = np.column_stack([np.bincount(face, weight * horizontal[:, k], count) for k in range(2)])
    normal = summed / np.linalg.norm(summed, axis=1, keepdims=True)
    normal3 = np.column_stack([normal, np.zeros(count)])
    offset = np.bincount(face, weight * np.einsum("ij,ij->i", corners.mean(axis=1)[:, :2], normal[face]),
                         count) / total
    along = np.column_stack([-normal[:, 1], normal[:, 0]])
    s = np.einsum("tcj,tj->tc", corners[:, :, :2], along[face])
    s_range = np.column_stack([np.full(count, np.inf), np.full(count, -np.inf)])
    z_range = s_range.copy()
    np.minimum.at(s_range[:, 0], face, s.min(axis=1))
    np.maximum.at(s_range[:, 1], face, s.max(axis=1))
    np.minimum.at(z_range[:, 0], face, corners[:, :, 2].min(axis=1))
    np.maximum.at(z_range[:, 1], face, corners[:, :, 2].max(axis=1))
    owner = np.zeros(count, np.int64)
    owner[face] = element
    large = (((s_range[:, 1] - s_range[:, 0]) >= MIN_FACE_WIDTH_M)
             & ((z_range[:, 1] - z_range[:, 0]) >= MIN_FACE_HEIGHT_M))
    return PlanarFaces(normal3[large], offset[large], s_range[large], z_range[large], total[large], owner[large])


def _no_faces() -> PlanarFaces:
    return PlanarFaces(np.zeros((0, 3)), np.zeros(0), np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0),
                       np.zeros(0, np.int64))
