"""Wall finishes in the USD export: each finished region a mesh of its rectangles 2 mm in front of its face,
`/World/Finishes/<wall>/<finish>_<region>`, bound (UsdShade.MaterialBindingAPI) to one UsdPreviewSurface
material per finish under `/World/Materials`, with `asis:finish`, `asis:confidence`, `asis:reviewed` and a
semantic class label (the finish)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pxr import Gf, Sdf, Tf, Usd, UsdGeom, UsdSemantics, UsdShade, Vt

from pipeline.finishes.classes import material_name
from pipeline.finishes.record import FinishRegionRecord, FloorFinishes, WallFinishes
from pipeline.geometry import WallFrame

OFFSET_M = 0.002
_LOOK: dict[str, tuple[tuple[float, float, float], float, float]] = {
    "plaster": ((0.9, 0.89, 0.86), 0.9, 1.0),
    "tiles": ((0.8, 0.87, 0.9), 0.2, 1.0),
    "wood": ((0.6, 0.42, 0.26), 0.6, 1.0),
    "glass": ((0.2, 0.36, 0.35), 0.05, 0.5),
    "concrete": ((0.63, 0.62, 0.6), 0.85, 1.0),
    "wallpaper": ((0.86, 0.8, 0.74), 0.8, 1.0),
    "floor_tiles": ((0.78, 0.75, 0.7), 0.3, 1.0),
    "parquet": ((0.55, 0.38, 0.22), 0.5, 1.0),
    "carpet": ((0.3, 0.32, 0.36), 1.0, 1.0),
    "vinyl": ((0.62, 0.66, 0.62), 0.4, 1.0),
    "polished_concrete": ((0.58, 0.57, 0.55), 0.3, 1.0),
}
"""Per finish: diffuse colour (linear 0–1), roughness, opacity."""


def add_finish_meshes(stage: Usd.Stage, finishes: Sequence[WallFinishes], walls: Sequence[dict]) -> None:
    """Every finished region of `finishes` on the stage (nothing when there are none)."""
    frames = {wall["id"]: wall for wall in walls}
    present = [f for f in finishes if f.wall in frames and any(r.rects for r in f.regions)]
    if not present:
        return
    UsdGeom.Scope.Define(stage, "/World/Materials")
    UsdGeom.Xform.Define(stage, "/World/Finishes")
    materials: dict[str, UsdShade.Material] = {}
    for wall_finishes in present:
        wall = frames[wall_finishes.wall]
        frame = WallFrame.from_wall(wall)
        parent = f"/World/Finishes/{Tf.MakeValidIdentifier(wall['id'])}"
        UsdGeom.Xform.Define(stage, parent)
        for region in wall_finishes.regions:
            if region.rects:
                _region_mesh(stage, f"{parent}/{region.finish}_{region.id}", frame, region, materials)


def add_floor_meshes(stage: Usd.Stage, floors: Sequence[FloorFinishes]) -> None:
    """Every floor finish region on the stage, `/World/Floors/<storey>/<finish>_<region>`, 2 mm above its floor,
    bound to its finish's material (nothing when there are none)."""
    present = [f for f in floors if any(r.rects for r in f.regions)]
    if not present:
        return
    UsdGeom.Scope.Define(stage, "/World/Materials")
    UsdGeom.Xform.Define(stage, "/World/Floors")
    materials: dict[str, UsdShade.Material] = {}
    for floor in present:
        frame = WallFrame(np.asarray(floor.origin, float), np.array([1.0, 0, 0]), np.array([0, 1.0, 0]),
                          np.array([0, 0, 1.0]))
        parent = f"/World/Floors/{Tf.MakeValidIdentifier(floor.storey)}"
        UsdGeom.Xform.Define(stage, parent)
        for region in floor.regions:
            if region.rects:
                _region_mesh(stage, f"{parent}/{region.finish}_{region.id}", frame, region, materials)


def _region_mesh(stage: Usd.Stage, path: str, frame: WallFrame, region: FinishRegionRecord,
                 materials: dict[str, UsdShade.Material]) -> None:
    """One region's mesh at `path` with its attributes, its semantic label and its finish's material."""
    if region.finish not in materials:
        materials[region.finish] = _material(stage, region.finish)
    mesh = _mesh(stage, path, frame, np.asarray(region.rects, float), frame.normal)
    prim = mesh.GetPrim()
    prim.CreateAttribute("asis:finish", Sdf.ValueTypeNames.String).Set(region.finish)
    prim.CreateAttribute("asis:confidence", Sdf.ValueTypeNames.Float).Set(float(region.confidence))
    prim.CreateAttribute("asis:reviewed", Sdf.ValueTypeNames.Bool).Set(bool(region.reviewed))
    prim.CreateAttribute("asis:areaM2", Sdf.ValueTypeNames.Float).Set(float(region.area_m2))
    UsdSemantics.LabelsAPI.Apply(prim, "class").CreateLabelsAttr([region.finish])
    UsdShade.MaterialBindingAPI.Apply(prim).Bind(materials[region.finish])


def _mesh(stage: Usd.Stage, path: str, frame: WallFrame, rects: np.ndarray, normal: np.ndarray) -> UsdGeom.Mesh:
    """Quads (one per rectangle, u0 v0 u1 v1 wall metres) in world metres, facing the room."""
    u = np.stack([rects[:, 0], rects[:, 2], rects[:, 2], rects[:, 0]], axis=1).ravel()
    v = np.stack([rects[:, 1], rects[:, 1], rects[:, 3], rects[:, 3]], axis=1).ravel()
    points = frame.to_world(u, v, OFFSET_M)
    mesh = UsdGeom.Mesh.Define(stage, path)
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.asarray(points, np.float32)))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray([4] * len(rects)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray(list(range(4 * len(rects)))))
    mesh.CreateNormalsAttr(Vt.Vec3fArray([Gf.Vec3f(*map(float, normal))] * (4 * len(rects))))
    mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
    mesh.CreateExtentAttr(UsdGeom.PointBased.ComputeExtent(mesh.GetPointsAttr().Get()))
    return mesh


def _material(stage: Usd.Stage, finish: str) -> UsdShade.Material:
    material = UsdShade.Material.Define(stage, f"/World/Materials/Finish_{finish}")
    material.GetPrim().SetDisplayName(material_name(finish))
    shader = UsdShade.Shader.Define(stage, f"{material.GetPath()}/surface")
    shader.CreateIdAttr("UsdPreviewSurface")
    colour, roughness, opacity = _LOOK[finish]
    shader.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(*colour))
    shader.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(roughness)
    shader.CreateInput("opacity", Sdf.ValueTypeNames.Float).Set(opacity)
    material.CreateSurfaceOutput().ConnectToSource(shader.ConnectableAPI(), "surface")
    return material
