"""Scene façade over viser: what asis puts in the 3-D view, named the way viser names things.

The browser gets a decimated preview of the scans (a point budget; viser has no level of detail and sends
every point) in coordinates recentred on the project, since viser's float16 positions lose precision far
from the origin.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import viser

from pipeline.decimate import Preview
from pipeline.geometry import WallFrame
from pipeline.io import Scan
from pipeline.models import OrientedBox

ScanColouring = Literal["RGB", "per scan", "height"]

_SCAN_TINTS = np.array([[230, 25, 75], [60, 180, 75], [0, 130, 200], [245, 130, 48], [145, 30, 180],
                        [70, 240, 240], [240, 50, 230], [210, 245, 60]], np.uint8)


MAX_POINT_SIZE_M = 0.01
"""Sparse previews show gaps rather than squares larger than the components under review."""
COARSE_SHARE = 20
"""Every 20th preview point is in the shared scene; the rest goes to each browser once it has drawn those, so
the building shows after a twentieth of the data (software WebGL draws 2 M points in seconds per frame)."""


ROOT = "/building"
"""Every shared node hangs under this one: a browser hides the whole building (for its wall or plan view) with
one client-scoped frame of the same name, which shadows the shared one for that browser alone."""

Keep = Callable[[np.ndarray], np.ndarray]
"""A section of the building: (N, 3) local-frame points → (N,) bool, the points it keeps."""


@dataclass
class ScanHandle:
    scan: Scan
    index: int
    """The scan's position in the project."""
    coarse: viser.PointCloudHandle
    """Shared by every browser."""
    station: viser.FrameHandle | None
    parts: tuple[np.ndarray, np.ndarray]
    """Indices into the scan's points of the coarse and the fine part of the preview."""
    centre: np.ndarray
    point_size: float
    fine: dict[int, viser.PointCloudHandle] = field(default_factory=dict)
    """The fine part, per browser (client id)."""
    sectioned: dict[int, viser.PointCloudHandle] = field(default_factory=dict)
    """Per browser that cuts the building open: its section of the coarse part, shadowing the shared one."""
    sections: dict[int, tuple[viser.ClientHandle, Keep]] = field(default_factory=dict)
    """What each sectioned browser keeps."""
    visible: bool = True
    colours: tuple[np.ndarray, np.ndarray] | None = None
    """Of the coarse and the fine part; None: the scan's own colours."""

    @property
    def shown(self) -> int:
        return sum(len(p) for p in self.parts)

    @property
    def name(self) -> str:
        return f"{ROOT}/scans/{self.index:03d}"

    def _part(self, k: int, keep: Keep | None) -> tuple[np.ndarray, np.ndarray]:
        """(points recentred, colours) of part `k`, only those `keep` keeps."""
        xyz = np.asarray(self.scan.xyz[self.parts[k]])
        colours = np.asarray(self.scan.rgb[self.parts[k]]) if self.colours is None else self.colours[k]
        if keep is not None:
            kept = keep(xyz)
            xyz, colours = xyz[kept], colours[kept]
        return (xyz.astype(np.float64) - self.centre).astype(np.float32), colours

    def send_to(self, client: viser.ClientHandle, keep: Keep | None = None, *, detail: bool = True) -> None:
        """This browser's points of the scan: the shared coarse part, or with `keep` only the share of it kept;
        with `detail`, the fine part too (kept likewise)."""
        if keep is None:
            if self.sections.pop(client.client_id, None) is not None:
                self.sectioned.pop(client.client_id, None)
                client.scene.remove_by_name(f"{self.name}/coarse")  # the shared coarse part shows again
        else:
            self.sections[client.client_id] = (client, keep)
            points, colours = self._part(0, keep)
            self.sectioned[client.client_id] = client.scene.add_point_cloud(
                f"{self.name}/coarse", points, colours, point_size=self.point_size, precision="float32",
                point_shape="square", visible=self.visible)
        if not detail:
            if self.fine.pop(client.client_id, None) is not None:
                client.scene.remove_by_name(f"{self.name}/fine")
            return
        points, colours = self._part(1, keep)
        self.fine[client.client_id] = client.scene.add_point_cloud(
            f"{self.name}/fine", points, colours, point_size=self.point_size, precision="float32",
            point_shape="square", visible=self.visible)

    def fine_points(self, keep: Keep | None) -> int:
        """How many points of the fine part `keep` keeps."""
        if keep is None:
            return len(self.parts[1])
        return int(np.count_nonzero(keep(np.asarray(self.scan.xyz[self.parts[1]]))))

    def forget(self, client_id: int) -> None:
        self.fine.pop(client_id, None)
        self.sectioned.pop(client_id, None)
        self.sections.pop(client_id, None)

    def _clouds(self) -> list[viser.PointCloudHandle]:
        return [self.coarse, *list(self.fine.values()), *list(self.sectioned.values())]

    def set_visible(self, visible: bool) -> None:
        self.visible = visible
        for cloud in self._clouds():
            cloud.visible = visible
        if self.station is not None:
            self.station.visible = visible

    def set_colours(self, coarse: np.ndarray, fine: np.ndarray) -> None:
        """New colours of both parts, in every browser (a sectioned browser gets its section re-sent)."""
        self.coarse.colors, self.colours = coarse, (coarse, fine)
        for client_id, cloud in list(self.fine.items()):
            if client_id not in self.sections:
                cloud.colors = fine
        for client, keep in list(self.sections.values()):
            self.send_to(client, keep, detail=client.client_id in self.fine)


def preview_bounds(scans: list[Scan], preview: Preview) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) corners of the preview's points, local frame: a pass over a fraction of the points, where
    the viewer's origin and opening view need no more."""
    parts = [np.asarray(scan.xyz[indices]) for scan, indices in zip(scans, preview.indices) if len(indices)]
    if not parts:
        return np.zeros(3), np.zeros(3)
    return (np.min([p.min(axis=0) for p in parts], axis=0).astype(np.float64),
            np.max([p.max(axis=0) for p in parts], axis=0).astype(np.float64))


def add_scans(
    server: viser.ViserServer, scans: list[Scan], preview: Preview, *, centre: np.ndarray, first_index: int = 0,
) -> list[ScanHandle]:
    """The coarse part of the scans' `preview` in the shared scene, drawn as large as the preview's voxels and
    named by their index in the project from `first_index`; `ScanHandle.send_to` sends the rest."""
    point_size = min(1.2 * preview.voxel_m, MAX_POINT_SIZE_M)
    handles = []
    for k, (scan, sample) in enumerate(zip(scans, preview.indices), start=first_index):
        parts = (sample[::COARSE_SHARE], np.delete(sample, np.s_[::COARSE_SHARE]))
        points = (np.asarray(scan.xyz[parts[0]], np.float64) - centre).astype(np.float32)
        coarse = server.scene.add_point_cloud(f"{ROOT}/scans/{k:03d}/coarse", points,
                                              np.asarray(scan.rgb[parts[0]]), point_size=point_size,
                                              precision="float32", point_shape="square")
        station = None
        if scan.origin is not None:
            station = server.scene.add_frame(f"{ROOT}/stations/{k:03d}", position=tuple(scan.origin - centre),
                                             axes_length=0.3, axes_radius=0.01)
        handles.append(ScanHandle(scan, k, coarse, station, parts, centre, point_size))
    return handles


def scan_colours(handle: ScanHandle, index: int, colouring: ScanColouring) -> list[np.ndarray]:
    """Colours of each cloud of a scan preview under `colouring`."""
    if colouring == "RGB":
        return [np.asarray(handle.scan.rgb[part]) for part in handle.parts]
    if colouring == "per scan":
        return [np.broadcast_to(_SCAN_TINTS[index % len(_SCAN_TINTS)], (len(part), 3)).copy() for part in handle.parts]
    heights = [np.asarray(handle.scan.xyz[part, 2], np.float32) for part in handle.parts]
    every = np.concatenate(heights)
    low, high = np.percentile(every, [1, 99]) if len(every) else (0.0, 1.0)
    colours = []
    for z in heights:
        t = np.clip((z - low) / max(high - low, 1e-6), 0, 1)
        colours.append((np.column_stack([t, 1 - np.abs(2 * t - 1), 1 - t]) * 255).astype(np.uint8))
    return colours


STATUS_COLOURS = {"proposed": (250, 200, 30), "confirmed": (40, 180, 60), "rejected": (220, 50, 50)}
EVALUATION_COLOURS = {"tp": (40, 180, 60), "fp": (220, 50, 50), "missed": (40, 90, 230)}
SOURCE_COLOURS = {"depth": (0, 200, 220), "colour": (220, 0, 200)}
"""The paper's Figure 5: found in depth only cyan, in colour only magenta."""
TRUTH_COLOUR = (255, 255, 255)
_OPENING_COLOURS = {"door": (255, 140, 0), "window": (0, 200, 255)}


@dataclass
class Layer:
    """Scene nodes under one prefix that are redrawn only when what they show changes (viser's browser side
    mounts every node as a component: a review click should send one or two, not a wall's worth)."""

    scene: viser.SceneApi
    prefix: str
    _drawn: dict[str, Hashable] = field(default_factory=dict)

    def sync(self, nodes: dict[str, tuple[Hashable, Callable[..., object]]]) -> None:
        """`nodes` maps a name to (what it shows, a drawing function taking the scene node's `name=`)."""
        for name in set(self._drawn) - set(nodes):
            self.scene.remove_by_name(f"{self.prefix}/{name}")
            del self._drawn[name]
        for name, (signature, draw) in nodes.items():
            if self._drawn.get(name) != signature:
                draw(name=f"{self.prefix}/{name}")
                self._drawn[name] = signature

    def clear(self) -> None:
        self.sync({})


def wall_rotation(wall: dict) -> np.ndarray:
    """wxyz quaternion turning viser's image plane (x right, y up, facing +z) onto the wall (u, v, normal)."""
    from scipy.spatial.transform import Rotation

    matrix = WallFrame.from_wall(wall).rotation
    x, y, z, w = Rotation.from_matrix(matrix).as_quat()
    return np.array([w, x, y, z])


def yaw_rotation(yaw_deg: float) -> np.ndarray:
    """wxyz quaternion of a turn by `yaw_deg` about +Z (an upright box's, for its handle)."""
    half = np.radians(yaw_deg) / 2
    return np.array([np.cos(half), 0.0, 0.0, np.sin(half)])


def rotation_yaw(wxyz: np.ndarray | tuple[float, ...]) -> float:
    """The turn about +Z, degrees in (−180, 180], of where a rotation (wxyz) takes the x axis in plan: a handle
    turned only about Z gives its yaw back (NaN for no rotation at all, which the session refuses)."""
    w, x, y, z = (float(c) for c in wxyz)
    return float(np.degrees(np.arctan2(2 * (x * y + w * z), 1 - 2 * (y * y + z * z))))


def add_wall(server: viser.ViserServer, wall: dict, image: np.ndarray, centre_world: np.ndarray
             ) -> viser.ImageHandle:
    """The wall's orthoimage as a textured rectangle on its plane, just in front of the scan points."""
    origin, u, v, normal = (np.asarray(wall[k], float) for k in ("origin", "u", "v", "normal"))
    middle = origin + u * wall["width"] / 2 + v * wall["height"] / 2 + normal * 0.004 - centre_world
    small = image[::2, ::2] if max(image.shape[:2]) > 2048 else image  # texture size stays within WebGL limits
    return server.scene.add_image(f"{ROOT}/walls/{wall['id']}", small, wall["width"], wall["height"], format="jpeg",
                                  wxyz=wall_rotation(wall), position=tuple(middle))


@dataclass(frozen=True)
class Outline:
    """A rectangle on a wall: a detection, a truth object or an opening."""

    center: tuple[float, float, float]
    """World metres, on the wall plane."""
    width: float
    height: float
    wall: dict
    colour: tuple[int, int, int]
    offset_m: float = 0.015
    """Off the wall toward the room, so the outline is in front of the wall image."""


def outline_segments(outlines: list[Outline], centre_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N·4, 2, 3) float32 segments and (N·4, 2, 3) uint8 colours of the rectangles, recentred."""
    if not outlines:
        return np.zeros((0, 2, 3), np.float32), np.zeros((0, 2, 3), np.uint8)
    centres = np.array([o.center for o in outlines], float)
    u = np.array([o.wall["u"] for o in outlines], float) * np.array([o.width for o in outlines])[:, None] / 2
    v = np.array([o.wall["v"] for o in outlines], float) * np.array([o.height for o in outlines])[:, None] / 2
    lifted = centres + np.array([o.wall["normal"] for o in outlines], float) * np.array(
        [o.offset_m for o in outlines])[:, None] - centre_world
    corners = np.stack([lifted - u - v, lifted + u - v, lifted + u + v, lifted - u + v], axis=1)  # (N, 4, 3)
    segments = np.stack([corners, np.roll(corners, -1, axis=1)], axis=2).reshape(-1, 2, 3)
    colours = np.repeat(np.array([o.colour for o in outlines], np.uint8), 8, axis=0).reshape(-1, 2, 3)
    return segments.astype(np.float32), colours


@dataclass(frozen=True)
class BoxOutline:
    """A free-standing object's oriented box, drawn as its twelve edges."""

    box: OrientedBox
    colour: tuple[int, int, int]


_BOX_EDGES = np.array([[0, 1], [1, 2], [2, 3], [3, 0], [4, 5], [5, 6], [6, 7], [7, 4], [0, 4], [1, 5], [2, 6],
                       [3, 7]])


def box_corners(box: OrientedBox) -> np.ndarray:
    """(8, 3) world corners of an upright box: the bottom four counter-clockwise from above, then the top four."""
    yaw = np.radians(box.yaw_deg)
    x_axis, y_axis = np.array([np.cos(yaw), np.sin(yaw), 0.0]), np.array([-np.sin(yaw), np.cos(yaw), 0.0])
    half = np.asarray(box.size, float) / 2
    signs = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], float)
    ring = (signs[:, :1] * half[0]) * x_axis + (signs[:, 1:] * half[1]) * y_axis
    centre = np.asarray(box.center, float)
    return np.concatenate([centre + ring - [0, 0, half[2]], centre + ring + [0, 0, half[2]]])


def box_segments(boxes: list[BoxOutline], centre_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N·12, 2, 3) float32 edges and (N·12, 2, 3) uint8 colours of the boxes, recentred."""
    if not boxes:
        return np.zeros((0, 2, 3), np.float32), np.zeros((0, 2, 3), np.uint8)
    corners = np.stack([box_corners(b.box) for b in boxes]) - centre_world  # (N, 8, 3)
    segments = corners[:, _BOX_EDGES].reshape(-1, 2, 3)
    colours = np.repeat(np.array([b.colour for b in boxes], np.uint8), 24, axis=0).reshape(-1, 2, 3)
    return segments.astype(np.float32), colours


def add_box_outlines(scene: viser.SceneApi, name: str, boxes: list[BoxOutline], centre_world: np.ndarray) -> None:
    """The boxes of free-standing objects as one scene node, like `add_outlines`."""
    _add_segments(scene, name, *box_segments(boxes, centre_world))


def add_selected_box(scene: viser.SceneApi, name: str, detection, centre_world: np.ndarray,
                     colour: tuple[int, int, int] | None = None) -> viser.BoxHandle:
    """The selected free-standing object as a translucent solid of its box."""
    box = detection.box
    return scene.add_box(name, color=colour or STATUS_COLOURS[detection.status], dimensions=tuple(box.size),
                         wxyz=yaw_rotation(box.yaw_deg),
                         position=tuple(np.asarray(box.center, float) - centre_world), opacity=0.4)


def add_outlines(scene: viser.SceneApi, name: str, outlines: list[Outline], centre_world: np.ndarray) -> None:
    """Many rectangles as one scene node (one message, one draw call), a few pixels wide at any distance."""
    _add_segments(scene, name, *outline_segments(outlines, centre_world))


def _add_segments(scene: viser.SceneApi, name: str, segments: np.ndarray, colours: np.ndarray) -> None:
    """Line segments as one node `name`, drawn as every outline is; none removes the node."""
    if not len(segments):
        scene.remove_by_name(name)
        return
    scene.add_line_segments(name, segments, colours, thickness=2.5, thickness_units="screen")


def opening_outlines(wall: dict) -> list[Outline]:
    """The wall's doors and windows as outlines."""
    frame = WallFrame.from_wall(wall)
    return [Outline(tuple(frame.to_world((o["u0"] + o["u1"]) / 2, (o["v0"] + o["v1"]) / 2)), o["u1"] - o["u0"],
                    o["v1"] - o["v0"], wall, _OPENING_COLOURS.get(o["kind"], (255, 255, 255)), 0.006)
            for o in wall.get("openings", [])]


def detection_outlines(detection, wall: dict, colour: tuple[int, int, int] | None = None, *,
                       mark_source: bool = False) -> list[Outline]:
    """A detection's rectangle, coloured by review status unless `colour` is given; with `mark_source`, one
    found in only one modality gets a second, larger rectangle in that modality's colour (Figure 5)."""
    outlines = [Outline(detection.center, detection.width, detection.height, wall,
                        colour or STATUS_COLOURS[detection.status])]
    if mark_source and detection.source in SOURCE_COLOURS:
        outlines.append(Outline(detection.center, detection.width + 0.02, detection.height + 0.02, wall,
                                SOURCE_COLOURS[detection.source]))
    return outlines


def add_selected(scene: viser.SceneApi, name: str, detection, wall: dict, centre_world: np.ndarray,
                 colour: tuple[int, int, int] | None = None) -> viser.BoxHandle:
    """The selected element as a solid box standing off its wall."""
    position = np.asarray(detection.center, float) + np.asarray(wall["normal"], float) * 0.025 - centre_world
    return scene.add_box(name, color=colour or STATUS_COLOURS[detection.status],
                         dimensions=(detection.width, detection.height, 0.05), wxyz=wall_rotation(wall),
                         position=tuple(position), opacity=0.6)


def caption_point(detection, wall: dict) -> np.ndarray:
    """World point above the element's top-left corner, where its caption goes."""
    along_wall = WallFrame.from_wall(wall).rotation @ (-detection.width / 2, detection.height / 2 + 0.035, 0.02)
    return np.asarray(detection.center, float) + along_wall


def add_caption(scene: viser.SceneApi, name: str, detection, wall: dict, centre_world: np.ndarray) -> None:
    """Type and score above the element's top-left corner."""
    scene.add_label(name, f"{detection.type} {detection.score:.2f}",
                    position=tuple(caption_point(detection, wall) - centre_world), font_screen_scale=0.6,
                    depth_test=True)
