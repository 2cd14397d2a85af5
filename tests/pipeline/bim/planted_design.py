"""A planted as-designed building for the alignment tests and benchmark: the generated building's faces
(`examples.building.plan`) as detections-file walls, an IFC of them moved into a known site frame, and scan
points sampled on the faces where they were scanned (floors, ceilings, furniture in front of walls, holes).
"""

from __future__ import annotations

from pathlib import Path

import ifcopenshell
import ifcopenshell.api.geometry
import ifcopenshell.api.root
import ifcopenshell.api.spatial
import ifcopenshell.util.representation
import numpy as np
from scipy.spatial import cKDTree

from examples.building.plan import Plan
from examples.design import SiteFrame
from pipeline.bim.ifc import build_ifc, write_ifc
from pipeline.geometry import WallFrame
from pipeline.library import load_library

SLAB_M = 0.2
"""Thickness of the ground and roof slabs the design gets (the floors between storeys are as planned)."""


def site_frame(yaw_deg: float, shift: tuple[float, float, float]) -> np.ndarray:
    """(4, 4) scans → design: a turn of `yaw_deg` about Z, then `shift` (metres); the example designs' frame."""
    return SiteFrame.yawed(yaw_deg, shift).matrix


def plan_walls(plan: Plan) -> list[dict]:
    """The plan's faces as detections-file walls (DESIGN.md §4.4) with storey, room and thickness; the faces of
    one physical wall are linked by `partner`, so `build_ifc` writes one IfcWall per wall, as thick as planned."""
    first: dict[str, str] = {}
    walls = []
    for face in plan.faces:
        walls.append({"id": face.id, "origin": face.origin.tolist(), "u": face.u.tolist(), "v": face.v.tolist(),
                      "normal": face.normal.tolist(), "width": face.width, "height": face.height,
                      "storey": face.storey, "room": face.room, "thickness": face.thickness})
        first.setdefault(face.wall, face.id)
    ids = {face.id: face.wall for face in plan.faces}
    for wall in walls:
        head = first[ids[wall["id"]]]
        others = [w["id"] for w in walls if ids[w["id"]] == ids[wall["id"]] and w["id"] != wall["id"]]
        if others:
            wall["partner"] = head if head != wall["id"] else others[0]
    return walls


def moved(walls: list[dict], matrix: np.ndarray) -> list[dict]:
    """`walls` carried by the rigid `matrix` (4, 4)."""
    rotation, shift = matrix[:3, :3], matrix[:3, 3]
    out = []
    for wall in walls:
        frame = WallFrame.from_wall(wall)
        out.append(wall | {"origin": (rotation @ frame.origin + shift).tolist(), "u": (rotation @ frame.u).tolist(),
                           "v": (rotation @ frame.v).tolist(), "normal": (rotation @ frame.normal).tolist()})
    return out


def write_design(path: Path, plan: Plan, matrix: np.ndarray, *, slabs: bool = True,
                 walls: list[dict] | None = None) -> Path:
    """The plan (or `walls`) as an IFC moved by `matrix`: one IfcWall per physical wall and, with `slabs`, an
    IfcSlab under each storey's floor and over the top storey's ceiling, over the whole footprint."""
    model = build_ifc(moved(walls if walls is not None else plan_walls(plan), matrix), [], load_library(),
                      project_name=f"design {path.stem}")
    if slabs:
        _add_slabs(model, plan, matrix)
    write_ifc(path, model)
    return path


def _add_slabs(model: ifcopenshell.file, plan: Plan, matrix: np.ndarray) -> None:
    body = ifcopenshell.util.representation.get_context(model, "Model", "Body", "MODEL_VIEW")
    assert body is not None  # build_ifc made it
    storey = model.by_type("IfcBuildingStorey")[0]
    margin = plan.outer_thickness
    outline = [(-margin, -margin), (plan.length + margin, -margin), (plan.length + margin, plan.depth + margin),
               (-margin, plan.depth + margin)]
    levels = [s.floor_z for s in plan.storeys] + [plan.storeys[-1].ceiling_z + SLAB_M]
    bottoms = [plan.storeys[0].floor_z - SLAB_M] + [s.ceiling_z for s in plan.storeys]
    slabs = []
    for k, (bottom, top) in enumerate(zip(bottoms, levels)):
        slab = ifcopenshell.api.root.create_entity(model, ifc_class="IfcSlab", name=f"slab {k}",
                                                   predefined_type="FLOOR")
        shape = ifcopenshell.api.geometry.add_slab_representation(model, context=body, depth=top - bottom,
                                                                   polyline=outline)
        ifcopenshell.api.geometry.assign_representation(model, product=slab, representation=shape)
        placement = matrix.copy()
        placement[:3, 3] = matrix[:3, :3] @ np.array([0.0, 0.0, bottom]) + matrix[:3, 3]
        ifcopenshell.api.geometry.edit_object_placement(model, product=slab, matrix=placement, is_si=True)
        slabs.append(slab)
    ifcopenshell.api.spatial.assign_container(model, products=slabs, relating_structure=storey)


def scan_points(plan: Plan, *, points: int, seed: int = 0, noise_m: float = 0.002, furniture: int = 30,
                walls: list[dict] | None = None, holes: int = 40) -> np.ndarray:
    """(n, 3) float64 points of a scan of `plan` in its own (plan) frame, about `points` of them: every face
    (or those of `walls`) less its openings, each room's floor and ceiling, `furniture` boxes standing in front
    of walls, with `noise_m` along each surface's normal and `holes` unscanned patches (shadows)."""
    rng = np.random.default_rng(seed)
    faces = walls if walls is not None else plan_walls(plan)
    storeys = {s.id: s for s in plan.storeys}
    patches: list[tuple[np.ndarray, np.ndarray, np.ndarray, float, float]] = []  # origin, a, b, len a, len b
    cuts: list[list[tuple[float, float, float, float]]] = []
    for face in faces:
        frame = WallFrame.from_wall(face)
        patches.append((frame.origin, frame.u, frame.v, float(face["width"]), float(face["height"])))
        cuts.append([(o.u0, o.v0, o.u1, o.v1) for o in plan.openings.get(face["id"], [])])
    for room in plan.rooms:
        storey = storeys[room.storey]
        for z in (storey.floor_z, storey.ceiling_z):
            patches.append((np.array([room.x0, room.y0, z]), np.array([1.0, 0, 0]), np.array([0, 1.0, 0]),
                            room.x1 - room.x0, room.y1 - room.y0))
    for _ in range(furniture):
        face = faces[rng.integers(len(faces))]
        frame = WallFrame.from_wall(face)
        width, height, depth = rng.uniform(0.6, 1.2), rng.uniform(0.7, 2.0), rng.uniform(0.35, 0.6)
        s0 = rng.uniform(0, max(0.01, float(face["width"]) - width))
        front = frame.origin + frame.u * s0 + frame.normal * (depth + rng.uniform(0.02, 0.1))
        side = frame.origin + frame.u * s0 + frame.normal * 0.05
        top = side + frame.v * height
        patches += [(front, frame.u, frame.v, width, height), (side, frame.normal, frame.v, depth, height),
                    (side + frame.u * width, frame.normal, frame.v, depth, height),
                    (top, frame.u, frame.normal, width, depth)]
    areas = np.array([a * b for _, _, _, a, b in patches])
    counts = rng.multinomial(points, areas / areas.sum())
    cuts += [[] for _ in range(len(patches) - len(cuts))]
    parts = []
    for (origin, a, b, length_a, length_b), count, holes_here in zip(patches, counts, cuts):
        s, t = rng.uniform(0, length_a, count), rng.uniform(0, length_b, count)
        keep = np.ones(count, bool)
        for u0, v0, u1, v1 in holes_here:
            keep &= ~((s > u0) & (s < u1) & (t > v0) & (t < v1))
        s, t = s[keep], t[keep]
        normal = np.cross(a, b)
        parts.append(origin + np.outer(s, a) + np.outer(t, b) + np.outer(rng.normal(0, noise_m, len(s)), normal))
    cloud = np.concatenate(parts)
    if holes:  # shadows: balls of no return, each point tested against its nearest ball's centre
        centres = cloud[rng.integers(len(cloud), size=holes)]
        radii = rng.uniform(0.3, 1.0, holes)
        gap, nearest = cKDTree(centres).query(cloud, distance_upper_bound=radii.max(), workers=-1)
        inside = np.isfinite(gap)
        inside[inside] = gap[inside] < radii[nearest[inside]]
        cloud = cloud[~inside]
    return cloud
