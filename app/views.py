"""What one browser's 3-D view shows (issue 14): the building cut open, one wall whole and flat, or the plan.

The scene is shared by every browser, but a view is one reviewer's: a browser hides shared nodes for itself
alone with client-scoped frames of the same names (a client's node shadows the shared one of its name in that
browser only), and draws what its view adds in its own scene. Anchors: Potree's height clip and section box,
CVAT's one-image annotation canvas.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from typing import Literal

import numpy as np
import viser

from app import camera, scene
from app.plan import PlanFace, PlanFloor, picked_face, plan_box
from pipeline.geometry import WallFrame

ViewMode = Literal["3-D", "wall", "plan"]

_TILE_PX = 2048
"""Textures are sent in tiles of at most this size: WebGL's guaranteed limit is 4096, software WebGL's 8192."""
_DEFAULT_FOV_RAD = np.deg2rad(50.0)
_PANEL_PX = 350
"""Width of viser's control panel ("medium"), which floats over the right of the canvas."""
_CUT_BELOW_CEILING_M = 0.3
_CUT_HEIGHT_M = 2.2
"""The default cut: above the highest components, below the ceiling."""
_PLACE_MARGIN_M = 0.3
"""Around a place's walls: their points and what stands against them."""


@dataclass(frozen=True)
class Section:
    """The part of the building the 3-D view keeps: a box, local frame (x, y, z metres)."""

    low: tuple[float, float, float]
    high: tuple[float, float, float]

    def keep(self, xyz: np.ndarray) -> np.ndarray:
        return np.all((xyz >= np.asarray(self.low, np.float32)) & (xyz <= np.asarray(self.high, np.float32)), axis=1)


def storey_range(walls: list[dict]) -> tuple[float, float]:
    """(floor, ceiling) heights of the walls' storey, world metres: their feet and their tops."""
    feet = [float(w["origin"][2]) for w in walls]
    tops = [float(w["origin"][2]) + float(w["height"]) for w in walls]
    return min(feet), max(tops)


def place_box(walls: list[dict]) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) world corners of the default section of a place: its walls' plan box, and the height of its
    lowest storey from its floor to just above its components (its ceiling off)."""
    storeys: dict[object, list[dict]] = {}
    for wall in walls:
        storeys.setdefault(wall.get("storey"), []).append(wall)
    floor, ceiling = min((storey_range(s) for s in storeys.values()), key=lambda r: r[0])
    ends = np.array([np.asarray(w["origin"], float) + np.asarray(w["u"], float) * t * w["width"]
                     for w in walls for t in (0.0, 1.0)])
    low = np.array([*(ends[:, :2].min(axis=0) - _PLACE_MARGIN_M), floor - _PLACE_MARGIN_M])
    high = np.array([*(ends[:, :2].max(axis=0) + _PLACE_MARGIN_M),
                     min(floor + _CUT_HEIGHT_M, ceiling - _CUT_BELOW_CEILING_M)])
    return low, high


def wall_tiles(image: np.ndarray, wall: dict) -> list[tuple[str, np.ndarray, float, float, tuple[float, float]]]:
    """The texture in tiles: (name, pixels, width m, height m, centre (u, v) m) each, at full resolution."""
    height_px, width_px = image.shape[:2]
    px_u, px_v = wall["width"] / width_px, wall["height"] / height_px
    tiles = []
    for row in range(0, height_px, _TILE_PX):
        for col in range(0, width_px, _TILE_PX):
            tile = image[row : row + _TILE_PX, col : col + _TILE_PX]
            h, w = tile.shape[:2]
            centre = ((col + w / 2) * px_u, wall["height"] - (row + h / 2) * px_v)
            tiles.append((f"{row // _TILE_PX}_{col // _TILE_PX}", tile, w * px_u, h * px_v, centre))
    return tiles


class BrowserView:
    """One browser's view: the mode, the nodes it hides and the nodes it draws."""

    def __init__(self, client: viser.ClientHandle, centre: np.ndarray, centre_world: np.ndarray) -> None:
        """`centre` and `centre_world`: the viewer's origin in the local and the world frame."""
        self.client, self._centre_world = client, centre_world
        self._local_to_world = centre_world - centre
        self.mode: ViewMode = "3-D"
        self.wall: dict | None = None
        """The wall of the wall view."""
        self.section: Section | None = None
        self._building = client.scene.add_frame(scene.ROOT, show_axes=False)
        self._wall_images = client.scene.add_frame(f"{scene.ROOT}/walls", show_axes=False)
        self._stations = client.scene.add_frame(f"{scene.ROOT}/stations", show_axes=False)
        self._openings = client.scene.add_frame(f"{scene.ROOT}/openings", show_axes=False)
        self._cut_outlines: tuple[scene.Outline, ...] | None = None
        """The outlines inside the section, drawn for this browser over the shared ones (None: the shared)."""
        self._overlay = scene.Layer(client.scene, "/wallview/marks")
        self._plan_click: Callable[[viser.SceneClickEvent], None] | None = None
        self._plan_next: Callable[[np.ndarray, np.ndarray], None] | None = None
        """Takes the next click on the plan instead of a face (`next_plan_click`)."""

    def _aspect(self) -> float:
        try:
            aspect = float(self.client.camera.aspect)
        except (AssertionError, ZeroDivisionError):  # the browser has not reported its canvas yet
            return 1.6
        return aspect if np.isfinite(aspect) and aspect > 0 else 1.6

    def _covered(self) -> float:
        """The share of the canvas's width under the control panel."""
        try:
            width = int(self.client.camera.image_width)
        except AssertionError:  # not reported yet
            return 0.25
        return min(0.5, _PANEL_PX / width) if width > 0 else 0.25

    def _leave(self) -> None:
        self._overlay.clear()
        self.client.scene.remove_by_name("/wallview")
        self.client.scene.remove_by_name("/plan")
        if self._plan_click is not None:
            self.client.scene.remove_click_callback(self._plan_click)
            self._plan_click = None
        self._plan_next = None
        self.client.camera.fov = float(_DEFAULT_FOV_RAD)

    def overview(self, scans: list[scene.ScanHandle], section: Section | None, *, detail: bool) -> None:
        """The building in 3-D, cut by `section` (None: whole); wall textures hidden while cut, since they
        would stand where the cut removed the wall."""
        self._leave()
        self.mode, self.wall = "3-D", None
        self._building.visible = True
        self.cut(scans, section, detail=detail)

    def cut(self, scans: list[scene.ScanHandle], section: Section | None, *, detail: bool) -> None:
        """This browser's points of the scans, cut by `section`, the fine part only with `detail` (whatever the
        view: they wait, hidden)."""
        self.section = section
        for hidden_when_cut in (self._wall_images, self._stations, self._openings):
            hidden_when_cut.visible = section is None
        keep = None if section is None else section.keep
        for handle in scans:
            handle.send_to(self.client, keep, detail=detail)

    def mark_section(self, outlines: list[scene.Outline]) -> None:
        """Of the shared outlines, only those inside the section, in this browser (all, when not cut)."""
        kept = None if self.section is None else tuple(
            o for o in outlines if self.section.keep(np.asarray([o.center], np.float32) - self._local_to_world)[0])
        if kept == self._cut_outlines:
            return
        self._cut_outlines = kept
        name = f"{scene.ROOT}/outlines"
        if kept is None:
            self.client.scene.remove_by_name(name)  # the shared outlines show again
        elif kept:
            scene.add_outlines(self.client.scene, name, list(kept), self._centre_world)
        else:  # nothing inside: an empty client node still hides the shared one
            self.client.scene.add_frame(name, show_axes=False, visible=False)

    def open_wall(self, wall: dict, texture: np.ndarray | None) -> None:
        """The wall alone, whole and flat: its texture at full resolution, the camera square to it."""
        self._leave()
        self.mode, self.wall = "wall", wall
        self._building.visible = False
        rotation = scene.wall_rotation(wall)
        frame = WallFrame.from_wall(wall)
        if texture is not None:
            for name, pixels, width, height, (u, v) in wall_tiles(texture, wall):
                middle = frame.to_world(u, v) + np.asarray(wall["normal"], float) * 0.004 - self._centre_world
                self.client.scene.add_image(f"/wallview/tiles/{name}", pixels, width, height, format="jpeg",
                                            wxyz=rotation, position=tuple(middle))
        self.client.camera.fov = float(camera.WALL_VIEW_FOV_RAD)
        self.look_at_wall()

    def show_finishes(self, overlay: np.ndarray | None) -> None:
        """The wall's finish map (RGBA, the orthoimage's extent) over its texture, under the outlines; None
        takes it away."""
        if overlay is None or self.wall is None:
            self.client.scene.remove_by_name("/wallview/finishes")
            return
        wall = self.wall
        middle = (WallFrame.from_wall(wall).to_world(wall["width"] / 2, wall["height"] / 2)
                  + np.asarray(wall["normal"], float) * 0.008 - self._centre_world)
        self.client.scene.add_image("/wallview/finishes", overlay, wall["width"], wall["height"], format="png",
                                    wxyz=scene.wall_rotation(wall), position=tuple(middle))

    def look_at_wall(self) -> None:
        if self.wall is None:
            return
        position, look_at = camera.whole_wall(self.wall, self._centre_world, self._aspect(), self._covered())
        self.client.camera.position, self.client.camera.look_at = tuple(position), tuple(look_at)

    def zoom_to(self, centre_world: np.ndarray) -> None:
        """Close to a point of the wall of the wall view."""
        if self.wall is None:
            return
        position, look_at = camera.close_to(centre_world, self.wall, self._centre_world)
        self.client.camera.position, self.client.camera.look_at = tuple(position), tuple(look_at)

    def mark_wall(self, outlines: list[scene.Outline], captions: list[tuple[str, str, np.ndarray]]) -> None:
        """The wall view's outlines and labels ((key, text, world position) each), redrawn when they change."""
        if self.mode != "wall":
            return
        nodes: dict[str, tuple[object, Callable[..., object]]] = {
            "outlines": (tuple(outlines), partial(scene.add_outlines, self.client.scene, outlines=outlines,
                                                  centre_world=self._centre_world))}
        for key, caption, at in captions:
            position = tuple(np.asarray(at, float) - self._centre_world)
            nodes[f"label-{key}"] = ((caption, position), partial(self.client.scene.add_label, text=caption,
                                                                  position=position, font_screen_scale=0.9,
                                                                  depth_test=False))
        self._overlay.sync(nodes)

    def plan(self, faces: list[PlanFace], on_pick: Callable[[str], None]) -> None:
        """The faces from above with their counts; a click on one calls `on_pick` with its wall id."""
        self._leave()
        self.mode, self.wall = "plan", None
        self._building.visible = False
        if not faces:
            return
        ends = np.array([[f.start, f.end] for f in faces], float) - self._centre_world
        colours = np.repeat(np.array([f.colour for f in faces], np.uint8)[:, None], 2, axis=1)
        self.client.scene.add_line_segments("/plan/faces", ends.astype(np.float32), colours, thickness=5.0,
                                            thickness_units="screen")
        for face in faces:
            middle = (face.start + face.end) / 2 - self._centre_world
            self.client.scene.add_label(f"/plan/labels/{face.wall}", face.label, position=tuple(middle),
                                        font_screen_scale=1.1, depth_test=False)
        low, high = plan_box(faces)
        self.client.camera.fov = float(camera.PLAN_VIEW_FOV_RAD)
        position, look_at = camera.from_above(low - self._centre_world, high - self._centre_world, self._aspect(),
                                              self._covered())
        self.client.camera.position, self.client.camera.look_at = tuple(position), tuple(look_at)

        def clicked(event: viser.SceneClickEvent) -> None:
            origin = np.asarray(event.ray_origin, float) + self._centre_world
            if self._plan_next is not None:
                take, self._plan_next = self._plan_next, None
                take(origin, np.asarray(event.ray_direction, float))
                return
            wall = picked_face(faces, origin, np.asarray(event.ray_direction, float))
            if wall is not None:
                on_pick(wall)

        self._plan_click = clicked
        self.client.scene.on_click()(clicked)

    def next_plan_click(self, take: Callable[[np.ndarray, np.ndarray], None]) -> bool:
        """The next click on the plan goes to `take` (the ray's world origin and direction) and opens no wall;
        False when the plan is not in view (leaving it forgets `take`)."""
        if self.mode != "plan" or self._plan_click is None:
            return False
        self._plan_next = take
        return True

    def show_floors(self, floors: list[PlanFloor]) -> None:
        """The storeys' floor finish maps under the plan's faces; none takes them away."""
        self.client.scene.remove_by_name("/plan/floors")
        if self.mode != "plan":
            return
        for k, floor in enumerate(floors):
            self.client.scene.add_image(f"/plan/floors/{k}", floor.rgba, floor.width_m, floor.height_m,
                                        format="png", position=tuple(floor.centre - self._centre_world))
