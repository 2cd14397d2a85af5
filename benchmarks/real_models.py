"""Storeys, rooms and wall faces of real building models designed by others (issue 11: "we check with a held-out
building made from a real building model"): the IFC models of `../shared/data/ifc` (the buildingSMART duplex,
KIT's AC20-FZK-Haus) scanned by ray casting their walls, slabs and coverings (Open3D) from a station 1.5 m over
the floor of each IfcSpace, then segmented as `asis detect SCAN…` segments scans in memory (`segment_walls`:
storeys and rooms on a 2 M-point sample, each face refitted on all its points).

The design's faces are the truth, coplanar ones meeting end to end joined: a found face is right when it lies on
a wall face of the design within 5 mm and 0.5° (`_lies_on`), and a design face ≥ 1 m wide and tall counts as seen
when 2,000 scan points lie within 1 cm of it, and as found when a found face lies on it. No doors, windows,
stairs or furniture are scanned (the models' openings are holes), so this measures the layout alone.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from pipeline.bim.surfaces import PlanarFaces
    from pipeline.walls import Wall

SHARED_IFC = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "ifc"
MODELS = ("duplex.ifc", "AC20-FZK-Haus.ifc")
STEP_DEG = 0.3
SEEN_POINTS = 2000
ANGLE_DEG, PLANE_M = 0.5, 0.005


def run() -> None:
    print("\n== real building models (ray-cast from each IfcSpace; faces against the design's) ==")
    for name in MODELS:
        path = SHARED_IFC / name
        if not path.is_file():
            print(f"{name}: skipped, {path} not found (the shared data is on the project's machines only)")
            continue
        _model(path)


def _model(path: Path) -> None:
    from pipeline.bim.surfaces import read_design_surfaces
    from pipeline.io.cloud import Scan
    from pipeline.walls import segment_walls

    design = read_design_surfaces([path])
    origins, storeys = _stations(path)
    xyz, station = _scan(design.vertices, design.triangles, origins)
    scans = [Scan(f"station {k + 1}", path, xyz[station == k], np.full((int((station == k).sum()), 3), 128, np.uint8),
                  False, origin) for k, origin in enumerate(origins)]
    started = time.perf_counter()
    building = segment_walls(scans)
    seconds = time.perf_counter() - started
    faces = _joined(design.faces)
    large = ((faces.s_range[:, 1] - faces.s_range[:, 0]) >= 1.0) & ((faces.z_range[:, 1] - faces.z_range[:, 0]) >= 1.0)
    seen = large & (_points_on(faces, xyz) >= SEEN_POINTS)
    on = np.array([[_lies_on(faces, k, wall) for k in range(len(faces.offset))] for wall in building.walls])
    on = on.reshape(len(building.walls), len(faces.offset))
    right = int(on.any(axis=1).sum())
    found = int((on.any(axis=0) & seen).sum())
    print(f"{path.name}: {len(xyz):,} points from {len(origins)} stations; {len(building.storeys)} storeys found "
          f"({storeys} in the design), {len(building.rooms)} rooms ({len(origins)} spaces), {seconds:.1f} s")
    print(f"  found faces on a design face within {ANGLE_DEG}° / {PLANE_M * 1000:.0f} mm: {right} of "
          f"{len(building.walls)}; seen design faces ≥ 1 m found: {found} of {int(seen.sum())}")


def _stations(path: Path) -> tuple[np.ndarray, int]:
    """A station 1.5 m over the floor at the middle of each IfcSpace's box, and the design's storey count."""
    import ifcopenshell

    from pipeline.bim.design import world_shapes

    model = ifcopenshell.open(str(path))
    origins = []
    for shape in sorted(world_shapes(model, list(model.by_type("IfcSpace")), threads=1), key=lambda shape: shape.id):
        vertices = np.asarray(shape.geometry.verts, float).reshape(-1, 3)
        low, high = vertices.min(axis=0), vertices.max(axis=0)
        origins.append([(low[0] + high[0]) / 2, (low[1] + high[1]) / 2, low[2] + 1.5])
    return np.array(origins), len(model.by_type("IfcBuildingStorey"))


def _scan(vertices: np.ndarray, triangles: np.ndarray, origins: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points (float32) and the station of each: every `STEP_DEG` from −60° to the zenith, 2 mm range noise."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor.from_numpy(vertices.astype(np.float32)),
                        o3d.core.Tensor.from_numpy(triangles.astype(np.uint32)))
    azimuth, elevation = np.meshgrid(np.deg2rad(np.arange(0, 360, STEP_DEG)), np.deg2rad(np.arange(-60, 90, STEP_DEG)))
    directions = np.stack([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth),
                           np.sin(elevation)], axis=-1).reshape(-1, 3).astype(np.float32)
    rng = np.random.default_rng(0)
    points, stations = [], []
    for k, origin in enumerate(origins.astype(np.float32)):
        rays = np.hstack([np.repeat(origin[None], len(directions), axis=0), directions])
        hit = scene.cast_rays(o3d.core.Tensor.from_numpy(np.ascontiguousarray(rays)))["t_hit"].numpy()
        ok = np.isfinite(hit) & (hit < 30.0)
        ranges = hit[ok] + rng.normal(0.0, 0.002, int(ok.sum())).astype(np.float32)
        points.append(origin[None] + directions[ok] * ranges[:, None])
        stations.append(np.full(int(ok.sum()), k, np.uint16))
    return np.concatenate(points), np.concatenate(stations)


@dataclass(frozen=True)
class _Faces:
    """Design wall faces as `PlanarFaces` has them (normal, plane offset, extents along u and in height)."""

    normal: np.ndarray
    offset: np.ndarray
    s_range: np.ndarray
    z_range: np.ndarray


def _joined(faces: PlanarFaces) -> _Faces:
    """The design's wall faces with the coplanar ones that meet end to end (within 5 cm, two elements of one wall
    line, as a model splits a wall at a junction) joined: the scan sees one surface there."""
    order = np.lexsort((faces.s_range[:, 0], np.round(faces.offset, 2), np.round(faces.normal[:, 1], 3),
                        np.round(faces.normal[:, 0], 3)))
    rows: list[list] = []
    for k in order:
        if rows and _continues(rows[-1], faces, k):
            rows[-1][2] = np.array([rows[-1][2][0], max(rows[-1][2][1], faces.s_range[k, 1])])
        else:
            rows.append([faces.normal[k], float(faces.offset[k]), faces.s_range[k].copy(), faces.z_range[k].copy()])
    return _Faces(np.array([r[0] for r in rows]), np.array([r[1] for r in rows]), np.array([r[2] for r in rows]),
                  np.array([r[3] for r in rows]))


def _continues(row: list, faces: PlanarFaces, k: int) -> bool:
    """Whether design face `k` continues the joined face `row` (normal, offset, s range, z range)."""
    return bool(float(row[0] @ faces.normal[k]) > 0.99999 and abs(row[1] - faces.offset[k]) < PLANE_M
                and np.allclose(row[3], faces.z_range[k], atol=0.05) and faces.s_range[k, 0] <= row[2][1] + 0.05)


def _points_on(faces: _Faces, xyz: np.ndarray) -> np.ndarray:
    """Per design face, the scan points within 1 cm of its plane and inside its extent."""
    counts = np.zeros(len(faces.offset), np.int64)
    for k in range(len(faces.offset)):
        normal = faces.normal[k]
        along = xyz[:, :2] @ np.array([-normal[1], normal[0]])
        near = np.abs(xyz @ normal - faces.offset[k]) < 0.01
        inside = (along >= faces.s_range[k, 0]) & (along <= faces.s_range[k, 1])
        inside &= (xyz[:, 2] >= faces.z_range[k, 0]) & (xyz[:, 2] <= faces.z_range[k, 1])
        counts[k] = int((near & inside).sum())
    return counts


def _lies_on(faces: _Faces, k: int, wall: Wall) -> bool:
    """Whether a found face lies on design face `k`: within the angle and plane tolerances, overlapping it over half
    the shorter of the two in width (a long face is found as one face per room; a face split by a door is listed in
    pieces by the design, which the scan's runs across) and over half its own height."""
    normal = faces.normal[k]
    angle = np.degrees(np.arccos(np.clip(float(normal @ wall.normal), -1.0, 1.0)))
    plane = abs(float(normal @ wall.origin) - faces.offset[k])
    u = np.array([-normal[1], normal[0], 0.0])
    low, high = sorted((float(u @ wall.origin), float(u @ (wall.origin + wall.u * wall.width))))
    overlap = min(high, faces.s_range[k, 1]) - max(low, faces.s_range[k, 0])
    rise = min(wall.origin[2] + wall.height, faces.z_range[k, 1]) - max(wall.origin[2], faces.z_range[k, 0])
    shorter = min(wall.width, faces.s_range[k, 1] - faces.s_range[k, 0])  # as `evaluate_faces` pairs faces
    return bool(angle <= ANGLE_DEG and plane <= PLANE_M and overlap >= 0.5 * shorter and rise >= 0.5 * wall.height)


if __name__ == "__main__":
    run()
