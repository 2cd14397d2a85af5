"""USD export of surveyed walls and components (Z up, metres), written through the pxr API of usd-core.

`/World/Walls/<id>` is a quad textured with the wall's normalised orthoimage (UsdPreviewSurface) when one is
given, `/World/Elements/<id>` a box of the component's size with custom attributes (IFC class, GlobalId —
the same as in the IFC export —, confidence, status) and a semantic class label (UsdSemantics.LabelsAPI).
A decimated point cloud may be added as `UsdGeom.Points` with display colours. Wall finishes are meshes under
`/World/Finishes/<wall>/` bound to one material per finish (`pipeline.bim.usd_finishes`).
"""

from __future__ import annotations

import contextlib
import tempfile
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
from pxr import Gf, Sdf, Tf, Usd, UsdGeom, UsdSemantics, UsdShade, UsdUtils, UsdValidation, Vt

from pipeline import atomic
from pipeline.bim.ifc import element_depth_m, ifc_class_for, in_plane_axes, stable_guid
from pipeline.bim.usd_finishes import add_finish_meshes, add_floor_meshes
from pipeline.decimate import voxel_preview
from pipeline.errors import AsisError
from pipeline.finishes.record import FloorFinishes, WallFinishes
from pipeline.geometry import WallFrame
from pipeline.io import Scan
from pipeline.library import Library
from pipeline.models import Detection
from pipeline.report import encode_png

SUFFIXES = (".usda", ".usdc", ".usdz")


def write_usd(path: Path, walls: Sequence[dict], detections: Sequence[Detection], library: Library, *,
              textures: dict[str, np.ndarray] | None = None, points: tuple[np.ndarray, np.ndarray] | None = None,
              project_name: str = "asis survey", finishes: Sequence[WallFinishes] = (),
              floors: Sequence[FloorFinishes] = ()) -> None:
    """Write a USD stage of the surveyed walls and components, atomically.

    Args:
        path: `.usda`, `.usdc` or `.usdz`. A `.usdz` packs the textures inside; otherwise they go to
            `textures/<wall id>.png` beside the file.
        walls: Wall records of a detections file (DESIGN.md §4.4), world metres.
        detections: The components to write, each on its wall of `walls`.
        library: Gives each type its depth and IFC class.
        textures: Wall id → RGB uint8 image (H, W, 3) spanning the wall, drawn on its quad.
        points: World metres (N, 3) and RGB uint8 (N, 3) of a point cloud to add, e.g. `point_sample`.
        project_name: Seeds the GlobalIds, the same as the IFC export's.
        finishes: Finish regions per face: each a mesh bound to its finish's material (`/World/Finishes`).
        floors: Floor finish regions per storey: each a mesh bound to its finish's material (`/World/Floors`).

    Raises:
        AsisError: `path` has another suffix, or USD could not build the stage.
        WriteError: An output could not be written; no new file is left behind.
    """
    path = Path(path)
    if path.suffix.lower() not in SUFFIXES:
        raise AsisError(f"{path.name}: USD output must end in {', '.join(SUFFIXES)}")
    # built on the system's temporary disk: USD reports a full disk only as text, so the bytes reach the
    # output through pipeline.atomic, which names the cause
    with tempfile.TemporaryDirectory(prefix="asis-usd-") as work:
        folder = Path(work)
        layer = folder / (path.stem + (".usdc" if path.suffix.lower() == ".usdz" else path.suffix.lower()))
        try:
            stage = _build(layer, walls, detections, library, textures or {}, points, project_name, folder)
            add_finish_meshes(stage, finishes, walls)
            add_floor_meshes(stage, floors)
            stage.GetRootLayer().Save()
            if path.suffix.lower() == ".usdz":
                packaged = folder / path.name
                if not UsdUtils.CreateNewUsdzPackage(Sdf.AssetPath(str(layer)), str(packaged)):
                    raise AsisError(f"{path.name}: USDZ packaging failed")
                layer = packaged
        except Tf.ErrorException as error:
            raise AsisError(f"{path.name}: USD could not build the stage in {folder.parent}: "
                            f"{_last_line(error)}") from None
        extras = [] if path.suffix.lower() == ".usdz" else sorted(folder.glob("textures/*.png"))
        _place(path, layer, extras)


def point_sample(scans: Sequence[Scan], offset: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray]:
    """About `count` points of `scans`, one per voxel so the density is even (`pipeline.decimate`).

    Args:
        scans: Scans in the project's local frame.
        offset: (3,) metres, world = local + offset.
        count: How many points at most.

    Returns:
        World metres (n, 3) float64 and RGB (n, 3) uint8, n ≤ `count`.
    """
    preview = voxel_preview(list(scans), max(int(count), 1))
    xyz = [np.asarray(s.xyz[k], np.float64) + offset for s, k in zip(scans, preview.indices)]
    rgb = [np.asarray(s.rgb[k]) for s, k in zip(scans, preview.indices)]
    return np.concatenate(xyz or [np.zeros((0, 3))]), np.concatenate(rgb or [np.zeros((0, 3), np.uint8)])


def _place(path: Path, layer: Path, textures: Sequence[Path]) -> None:
    """Write the textures beside `path`, then the layer; a failure removes the files this call created."""
    created: list[Path] = []
    try:
        for texture in textures:
            target = path.parent / "textures" / texture.name
            if not target.parent.exists():
                created.append(target.parent)
            if not target.exists():
                created.append(target)
            atomic.write_bytes(target, texture.read_bytes())
        atomic.write_bytes(path, layer.read_bytes())
    except BaseException:
        for made in reversed(created):  # files before the folder holding them
            with contextlib.suppress(OSError):  # keep the first error, the one to report
                if made.is_dir():
                    made.rmdir()
                else:
                    made.unlink()
        raise


def _last_line(error: Exception) -> str:
    lines = [line.strip() for line in str(error).splitlines() if line.strip()]
    return lines[-1] if lines else type(error).__name__


def validation_errors(path: Path) -> list[str]:
    """Errors of every registered UsdValidation validator on the file (the wheel has no usdchecker)."""
    stage = Usd.Stage.Open(str(path))
    context = UsdValidation.ValidationContext(UsdValidation.ValidationRegistry().GetOrLoadAllValidators())
    errors = context.Validate(stage)
    return [e.GetMessage() for e in errors if e.GetType() == UsdValidation.ValidationErrorType.Error]


def _build(layer: Path, walls, detections, library: Library, textures, points, project_name: str,
           folder: Path) -> Usd.Stage:
    stage = Usd.Stage.CreateNew(str(layer))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    world = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(world.GetPrim())
    UsdGeom.Xform.Define(stage, "/World/Walls")
    UsdGeom.Xform.Define(stage, "/World/Elements")
    for wall in walls:
        _wall(stage, wall, textures.get(wall["id"]), folder)
    for detection in detections:
        _element(stage, detection, walls, library, project_name)
    if points is not None:
        xyz, rgb = points
        cloud = UsdGeom.Points.Define(stage, "/World/Scan")
        cloud.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.asarray(xyz, np.float32)))
        cloud.CreateWidthsAttr(Vt.FloatArray([0.01]))
        colours = cloud.CreateDisplayColorPrimvar(UsdGeom.Tokens.vertex)
        colours.Set(Vt.Vec3fArray.FromNumpy(np.asarray(rgb, np.float32) / 255.0))
    return stage


def _name(identifier: str) -> str:
    return Tf.MakeValidIdentifier(identifier)


def _where(prim: Usd.Prim, storey: str | None, room: str | None, building: str | None) -> None:
    """The building, storey and room of a wall face or element, as the IFC export's spatial structure has them
    (a building only when the survey holds several)."""
    for name, value in (("asis:building", building), ("asis:storey", storey), ("asis:room", room)):
        if value is not None:
            prim.CreateAttribute(name, Sdf.ValueTypeNames.String).Set(value)


def _wall(stage: Usd.Stage, wall: dict, texture: np.ndarray | None, folder: Path) -> None:
    width, height = wall["width"], wall["height"]
    corners = WallFrame.from_wall(wall).to_world([0.0, width, width, 0.0], [0.0, 0.0, height, height])
    mesh = UsdGeom.Mesh.Define(stage, f"/World/Walls/{_name(wall['id'])}")
    mesh.CreatePointsAttr([Gf.Vec3f(*map(float, c)) for c in corners])
    mesh.CreateFaceVertexCountsAttr([4])
    mesh.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    mesh.CreateNormalsAttr([Gf.Vec3f(*map(float, wall["normal"]))] * 4)
    mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
    mesh.CreateExtentAttr(UsdGeom.PointBased.ComputeExtent(mesh.GetPointsAttr().Get()))
    _where(mesh.GetPrim(), wall.get("storey"), wall.get("room"), wall.get("building"))
    if wall.get("thickness") is not None:
        mesh.GetPrim().CreateAttribute("asis:thickness", Sdf.ValueTypeNames.Float).Set(float(wall["thickness"]))
    st = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.vertex)
    st.Set([Gf.Vec2f(0, 0), Gf.Vec2f(1, 0), Gf.Vec2f(1, 1), Gf.Vec2f(0, 1)])
    material = UsdShade.Material.Define(stage, f"/World/Walls/{_name(wall['id'])}_material")
    shader = UsdShade.Shader.Define(stage, f"{material.GetPath()}/surface")
    shader.CreateIdAttr("UsdPreviewSurface")
    shader.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(0.9)
    if texture is not None:
        relative = f"textures/{_name(wall['id'])}.png"
        (folder / "textures").mkdir(exist_ok=True)
        (folder / relative).write_bytes(encode_png(cv2.cvtColor(texture, cv2.COLOR_RGB2BGR)))  # imwrite hides errors
        reader = UsdShade.Shader.Define(stage, f"{material.GetPath()}/st_reader")
        reader.CreateIdAttr("UsdPrimvarReader_float2")
        reader.CreateInput("varname", Sdf.ValueTypeNames.String).Set("st")
        image = UsdShade.Shader.Define(stage, f"{material.GetPath()}/orthoimage")
        image.CreateIdAttr("UsdUVTexture")
        image.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(relative)
        image.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set("sRGB")
        image.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(reader.ConnectableAPI(), "result")
        image.CreateOutput("rgb", Sdf.ValueTypeNames.Float3)
        shader.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(image.ConnectableAPI(), "rgb")
    else:
        shader.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(0.85, 0.85, 0.82))
    material.CreateSurfaceOutput().ConnectToSource(shader.ConnectableAPI(), "surface")
    UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(material)


def _element(stage: Usd.Stage, detection: Detection, walls: Sequence[dict], library: Library,
             project_name: str) -> None:
    if detection.box is not None:  # free-standing: its own box, turned about Z
        yaw = np.radians(detection.box.yaw_deg)
        u, normal = np.array([np.cos(yaw), np.sin(yaw), 0.0]), np.array([-np.sin(yaw), np.cos(yaw), 0.0])
        width, depth, height = detection.box.size
        centre = np.asarray(detection.box.center, float)
        up = np.array([0.0, 0.0, 1.0])
    else:
        depth = element_depth_m(detection, library)
        wall = next((w for w in walls if w["id"] == detection.wall), None)
        normal = np.asarray(wall["normal"], float) if wall else np.array([0.0, -1.0, 0.0])
        u, up = in_plane_axes(np.asarray(wall["u"], float) if wall else np.array([1.0, 0.0, 0.0]), normal,
                              detection.roll_deg)
        width, height = detection.width, detection.height
        centre = np.asarray(detection.center, float) + normal * max(depth, 0.001) / 2
    box = UsdGeom.Cube.Define(stage, f"/World/Elements/{_name(detection.id)}")
    box.CreateSizeAttr(1.0)
    box.CreateExtentAttr([Gf.Vec3f(-0.5, -0.5, -0.5), Gf.Vec3f(0.5, 0.5, 0.5)])
    # USD matrices act on row vectors: rows are the scaled axes, the last row the translation
    matrix = Gf.Matrix4d(*(list(u * width) + [0]), *(list(normal * max(depth, 0.001)) + [0]),
                         *(list(up * height) + [0]), *(list(centre) + [1]))
    UsdGeom.Xformable(box).AddTransformOp().Set(matrix)
    if detection.colour is not None:  # an unknown object shows as it was scanned
        box.CreateDisplayColorAttr([Gf.Vec3f(*(channel / 255 for channel in detection.colour))])
    ifc_class, predefined, _ = ifc_class_for(detection.type, library, "IFC4X3")
    prim = box.GetPrim()
    prim.CreateAttribute("asis:type", Sdf.ValueTypeNames.String).Set(detection.type)
    prim.CreateAttribute("asis:ifcClass", Sdf.ValueTypeNames.String).Set(f"{ifc_class}.{predefined}")
    prim.CreateAttribute("asis:globalId", Sdf.ValueTypeNames.String).Set(
        stable_guid(project_name, "element", detection.id))
    prim.CreateAttribute("asis:confidence", Sdf.ValueTypeNames.Float).Set(float(detection.score))
    prim.CreateAttribute("asis:status", Sdf.ValueTypeNames.String).Set(detection.status)
    host = next((w for w in walls if w["id"] == detection.wall), {})
    _where(prim, host.get("storey", detection.storey), host.get("room", detection.room), host.get("building"))
    labels = UsdSemantics.LabelsAPI.Apply(prim, "class")
    labels.CreateLabelsAttr([detection.type])
