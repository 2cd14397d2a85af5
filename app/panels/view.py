"""View controls, one set per browser, above the tabs: the 3-D overview cut open (a height cut and a section
box), the wall view (one wall whole and flat, zoom to the selection) and the plan view (click a wall to open
it; set a floor region's finish by a click). What each view draws is `app/views.py`'s; this panel decides which,
from the browser's choices."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import viser

from app import scene
from app.camera import facing_box, facing_point, over_a_corner
from app.markup import text
from app.panels import ORDER
from app.picking import pick_wall
from app.plan import PlanFace, picked_floor, plan_floors
from app.session import Session, failure
from app.views import BrowserView, Section, place_box
from pipeline.errors import AsisError
from pipeline.finishes.classes import FINISHES, FLOOR_FINISHES
from pipeline.finishes.overlay import finish_overlay
from pipeline.finishes.record import FinishMap, FinishRegion, FloorFinishes
from pipeline.models import Detection

VIEWS = ("3-D", "Wall", "Plan")
_OVERLAY_PX_M = 0.02
"""The finish overlay's pixel: regions are cells of centimetres, a coarser image is sent faster."""
DETAIL_POINTS = 400_000
"""A section's fine preview is sent unasked up to this many points: software WebGL draws that in about half a
second a frame, and the page takes a click only between frames."""
SELECTED_COLOUR = (0, 110, 255)


@dataclass(frozen=True)
class Building:
    """What the views need of the app, read when they draw (walls and scans change with runs and uploads)."""

    scans: Callable[[], list[scene.ScanHandle]]
    walls: Callable[[], dict[str, dict]]
    texture: Callable[[str], np.ndarray | None]
    """A wall's orthoimage in the chosen rendering."""
    faces: Callable[[Session], list[PlanFace]]
    """The plan of the place this browser chose."""
    place_walls: Callable[[Session], dict[str, dict]]
    """The walls of the place this browser chose."""
    finishes: Callable[[str], FinishMap | None]
    """A wall's finish map as reviewed (None: not classified)."""
    correct_finish: Callable[[str, str, float, float, str], FinishRegion]
    """(reviewer, wall, u, v, finish): a reviewer's correction of the region there, stored; the region now."""
    floors: Callable[[], list[tuple[FloorFinishes, FinishMap]]]
    """Each storey's floor finish map as reviewed, with where it lies (none: not classified)."""
    correct_floor: Callable[[str, object, object, object, object], FinishRegion]
    """(reviewer, storey, x, y world metres, floor finish): a reviewer's correction of the floor region there,
    checked and stored; the region now."""
    low: np.ndarray
    high: np.ndarray
    """The preview's corners, local frame."""
    overview_camera: tuple[np.ndarray, np.ndarray]
    """(position, look_at) of the opening view, viewer frame."""


class ViewPanel:
    def __init__(self, session: Session, building: Building, centre: np.ndarray, centre_world: np.ndarray
                 ) -> None:
        """`centre` and `centre_world`: the viewer's origin in the local and the world frame."""
        self.session, self._building, self._centre_world = session, building, centre_world
        self._setting = False
        self._local_to_world = centre_world - centre
        self._centre = centre
        client = session.client
        gui = client.gui
        self.view = BrowserView(client, centre, centre_world)
        self._zoomed = False
        self._left_wall_view = False
        """The wall view gave way to 3-D for a free-standing element (`_focus`)."""
        self.selection: Callable[[], Detection | None] = lambda: None
        """This browser's selected element (the Review panel's, once it is built)."""
        self._marked: tuple[dict[str, list[scene.Outline]], list[Detection], str | None] = ({}, [], None)
        """What the wall view marks, as last given: a wall opened later is marked at once."""
        order = ORDER["view"]
        self.choice = gui.add_button_group("View", VIEWS, order=order)
        self.choice.on_click(lambda event: self._chose(str(event.target.value)))
        low, high = building.low, building.high
        with gui.add_folder("Cut open", expand_by_default=False, order=order + 0.01) as self.cut_folder:
            self.cut = gui.add_checkbox("Cut the building open", True,
                                        hint="the 3-D view inside the section box: the ceiling off")
            self.section_z = gui.add_multi_slider("Heights (m)", float(low[2]), float(high[2]), 0.05,
                                                  (float(low[2]), float(high[2])))
            self.section_x = gui.add_multi_slider("Section x (m)", float(low[0]), float(high[0]), 0.1,
                                                  (float(low[0]), float(high[0])))
            self.section_y = gui.add_multi_slider("Section y (m)", float(low[1]), float(high[1]), 0.1,
                                                  (float(low[1]), float(high[1])))
            self.detail = gui.add_markdown("")
            self.load_detail = gui.add_button("Load every point of the section", visible=False)
        self._detail_asked = False
        self.load_detail.on_click(lambda _: self._ask_detail())
        self._place_section()
        for control in (self.cut, self.section_z, self.section_x, self.section_y):
            control.on_update(lambda _: self._recut())
        with gui.add_folder("Wall view", visible=False, order=order + 0.02) as self.wall_folder:
            gui.add_button("Whole wall").on_click(lambda _: self._whole_wall())
            gui.add_button("Zoom to the selection").on_click(lambda _: self._zoom())
            self.finishes = gui.add_checkbox("Show finishes", False,
                                             hint="the wall's finish regions as `asis detect` classified them")
            self.legend = gui.add_markdown("")
            self.finish_choice = gui.add_dropdown("Finish", FINISHES, visible=False)
            self.correct = gui.add_button("Set a region's finish (then click it)", visible=False,
                                          hint="the region you click on the wall becomes the chosen finish")
        with gui.add_folder("Plan", visible=False, order=order + 0.03) as self.plan_folder:
            self.floor_finishes = gui.add_checkbox("Show floor finishes", False,
                                                   hint="each storey's floor finish regions under the plan's walls")
            self.floor_legend = gui.add_markdown("")
            self.floor_choice = gui.add_dropdown("Floor finish", FLOOR_FINISHES, visible=False)
            self.correct_floor = gui.add_button("Set a floor region's finish (then click it)", visible=False,
                                                hint="the floor region you click on the plan becomes the chosen finish")
            self.floor_status = gui.add_markdown("")
        self.finishes.on_update(lambda _: self._show_finishes())
        self.floor_finishes.on_update(lambda _: self._show_floors())
        self.correct.on_click(lambda _: self._arm_correction())
        self.correct_floor.on_click(lambda _: self._arm_floor_correction())
        session.on_wall.append(self._wall_chosen)
        session.on_place.append(self.place_chosen)
        session.on_focus.append(self._focus)

    def _place_section(self) -> None:
        """The section box of the place this browser chose (the whole building: its lowest storey cut open)."""
        walls = list(self._building.place_walls(self.session).values())
        if not walls:
            return
        low, high = (corner - self._local_to_world for corner in place_box(walls))
        fit_low, fit_high = self._building.low, self._building.high
        low, high = np.clip(low, fit_low, fit_high), np.clip(high, fit_low, fit_high)
        self._setting = True  # one recut for the three sliders
        try:
            for slider, k in ((self.section_x, 0), (self.section_y, 1), (self.section_z, 2)):
                slider.value = (float(low[k]), float(high[k]))  # type: ignore[misc]  # viser 1.1 props hide the setter
        finally:
            self._setting = False

    def section(self) -> Section | None:
        """The cut the browser chose, local frame (None: the whole building); values from the browser are
        checked: anything not numbers cuts nothing."""
        if not self.cut.value or not self._building.walls():
            return None
        try:
            ranges = [sorted(float(x) for x in slider.value) for slider in (self.section_x, self.section_y,
                                                                             self.section_z)]
        except (TypeError, ValueError):
            return None
        low, high = (tuple(r[k] for r in ranges) for k in (0, 1))
        if not np.all(np.isfinite([*low, *high])):
            return None
        return Section(low, high)  # type: ignore[arg-type]

    def _detail(self, section: Section | None) -> bool:
        """Whether this browser gets the fine part of its section: when asked for, or when small enough for
        any browser to draw while the reviewer works; the count is shown either way."""
        keep = None if section is None else section.keep
        fine = sum(handle.fine_points(keep) for handle in self._building.scans())
        detail = self._detail_asked or fine <= DETAIL_POINTS
        self.load_detail.visible = not detail
        self.detail.content = (f"{fine:,} more points in the section: shown" if detail else
                               f"{fine:,} more points in the section: not sent yet (over {DETAIL_POINTS:,})")
        return detail

    def _ask_detail(self) -> None:
        self._detail_asked = True
        self._recut()

    def overview(self) -> None:
        """The 3-D view, cut as chosen, from the opening camera."""
        section = self.section()
        self.view.overview(self._building.scans(), section, detail=self._detail(section))
        self.view.mark_section([o for drawn in self._marked[0].values() for o in drawn])
        self.wall_folder.visible = self.plan_folder.visible = False
        self._frame(section)

    def _frame(self, section: Section | None) -> None:
        """The camera over a corner of the section (the whole building when not cut)."""
        position, look_at = self._building.overview_camera if section is None else over_a_corner(
            np.asarray(section.low) - self._centre, np.asarray(section.high) - self._centre)
        camera = self.session.client.camera
        camera.position, camera.look_at = tuple(position), tuple(look_at)

    def _recut(self) -> None:
        if self.view.mode == "3-D" and not self._setting:
            self.send_preview()

    def send_preview(self) -> None:
        """The browser's own part of the preview and the outlines, cut as its 3-D view is."""
        section = self.section()
        self.view.cut(self._building.scans(), section, detail=self._detail(section))
        self.view.mark_section([o for drawn in self._marked[0].values() for o in drawn])

    def place_chosen(self) -> None:
        """A storey or room chosen: the section box closes around it (a new place's detail is asked anew)."""
        self._detail_asked = False
        self._place_section()
        self.send_preview()
        if self.view.mode == "3-D":
            self._frame(self.section())
        if self.view.mode == "plan":
            self.plan()

    def open_wall(self, wall_id: str) -> None:
        wall = self._building.walls().get(wall_id)
        if wall is None:
            return
        try:
            texture = self._building.texture(wall_id)
        except AsisError as error:  # its cached image unreadable: the wall opens untextured, the reviewer told
            self.session.tell("Wall image not read", failure(error), error=True)
            texture = None
        self.view.open_wall(wall, texture)
        self.wall_folder.visible, self.plan_folder.visible = True, False
        self._zoomed = False
        self.mark(*self._marked)
        self._show_finishes()

    def _show_finishes(self) -> None:
        """The finish map of the wall in view, with its legend, when asked for and classified."""
        wall = self.view.wall
        finish_map = None if wall is None or not self.finishes.value else self._building.finishes(wall["id"])
        self.finish_choice.visible = self.correct.visible = finish_map is not None
        if wall is None or finish_map is None:
            self.view.show_finishes(None)
            self.legend.content = "" if not self.finishes.value else "no finishes classified for this wall"
            return
        overlay, legend = finish_overlay(finish_map, shape=(max(1, round(wall["height"] / _OVERLAY_PX_M)),
                                                            max(1, round(wall["width"] / _OVERLAY_PX_M))))
        self.view.show_finishes(overlay)
        self.legend.content = "  \n".join(f"<span style='color:rgb{colour}'>■</span> {finish}"
                                          for finish, colour in legend.items())

    def _arm_correction(self) -> None:
        """The next click on the wall in view sets the region under it to the chosen finish."""
        client, wall = self.session.client, self.view.wall
        if wall is None:
            return
        finish = str(self.finish_choice.value)

        @client.scene.on_click()
        def corrected(event: viser.SceneClickEvent) -> None:
            client.scene.remove_click_callback(corrected)
            try:
                hit = pick_wall(np.add(event.ray_origin, self._centre_world), np.asarray(event.ray_direction, float),
                                [wall])
                if hit is None:
                    self.session.tell("Not corrected", f"the click did not meet wall {wall['id']}")
                    return
                region = self._building.correct_finish(self.session.reviewer, wall["id"], hit[1], hit[2], finish)
            except Exception as error:
                self.session.tell("Not stored", failure(error), error=True)
                return
            self.session.tell("Finish corrected", f"{region.area_m2:.2f} m² of {wall['id']} is now {region.finish}")
            self._show_finishes()

    def plan(self) -> None:
        self.view.plan(self._building.faces(self.session), self._picked)
        self.wall_folder.visible = False
        self.plan_folder.visible = True
        self.floor_status.content = ""  # a correction armed before is forgotten with the plan left
        self._show_floors()

    def _show_floors(self) -> None:
        """The floor finishes of the place's storeys on the plan, with their legend, when asked for."""
        if not self.floor_finishes.value:
            self.view.show_floors([])
            self.floor_legend.content = self.floor_status.content = ""
            self.floor_choice.visible = self.correct_floor.visible = False
            return
        floors = plan_floors(self._building.floors(), self._place_storeys())
        self.view.show_floors(floors)
        self.floor_choice.visible = self.correct_floor.visible = bool(floors)
        legend = {finish: colour for floor in floors for finish, colour in floor.legend.items()}
        self.floor_legend.content = "  \n".join(
            f"<span style='color:rgb{colour}'>■</span> {finish}" for finish, colour in sorted(legend.items())
        ) or "no floor finishes classified: run the pipeline on the whole building"

    def _place_storeys(self) -> set[str] | None:
        """The storeys of the place this browser chose (None: every storey, for walls without one)."""
        return {w["storey"] for w in self._building.place_walls(self.session).values() if w.get("storey")} or None

    def _arm_floor_correction(self) -> None:
        """The next click on the plan sets the floor region under it to the chosen floor finish (the session
        checks the value the browser sent)."""
        finish, storeys = self.floor_choice.value, self._place_storeys()

        def corrected(origin: np.ndarray, direction: np.ndarray) -> None:
            try:
                hit = picked_floor(self._building.floors(), origin, direction, storeys)
                if hit is None:
                    self._floor_outcome("Not corrected", "the click did not meet a storey's floor finishes")
                    return
                region = self._building.correct_floor(self.session.reviewer, *hit, finish)
            except Exception as error:
                self._floor_outcome("Not stored", failure(error))
                return
            self._floor_outcome("Floor finish corrected",
                                f"{region.area_m2:.2f} m² of the floor of {hit[0]} is now {region.finish}", error=False)
            self._show_floors()

        if self.view.next_plan_click(corrected):
            self.floor_status.content = text("click the floor region on the plan")

    def _floor_outcome(self, title: str, body: str, *, error: bool = True) -> None:
        """A floor correction's outcome, told and kept under the button (escaped: it may quote the browser)."""
        self.session.tell(title, body, error=error)
        self.floor_status.content = text(f"{title}: {body}")

    def _picked(self, wall_id: str) -> None:
        """A wall clicked on the plan: this browser works on it, in the wall view."""
        self.session.choose_wall(wall_id)

    def _chose(self, choice: str) -> None:
        self._left_wall_view = False  # the reviewer's own choice holds
        if choice == "3-D":
            self.overview()
        elif choice == "Plan":
            self.plan()
        elif choice == "Wall":
            selected = self.selection()
            wall = (self.session.wall or (selected.wall if selected is not None else None)
                    or (self.view.wall or {}).get("id") or next(iter(sorted(self._building.walls())), None))
            if wall is None:
                self.session.tell("No walls yet", "run the pipeline: the wall view shows one wall at a time")
                return
            self.open_wall(wall)

    def _wall_chosen(self) -> None:
        if self.session.wall is None:
            if self.view.mode == "wall":
                self.overview()
            return
        self.open_wall(self.session.wall)

    def _whole_wall(self) -> None:
        self._zoomed = False
        self.view.look_at_wall()

    def _zoom(self) -> None:
        element = self.selection()
        if element is None or self.view.wall is None or element.wall != self.view.wall["id"]:
            self.session.tell("Nothing selected on this wall", "choose an element in the Review tab")
            return
        self._zoomed = True
        self.view.zoom_to(np.asarray(element.center, float))

    def _focus(self, element: Detection) -> None:
        """Show the selected element: in the wall view on its wall (whole, or close when zoomed), in 3-D from
        in front of it, from the plan in its wall's view. A free-standing element has no wall view: the wall
        view gives way to 3-D for it, and comes back with the next element on a wall."""
        if self.view.mode == "wall" and element.wall is None:
            self._left_wall_view = True
            self.overview()
        elif self._left_wall_view and element.wall is not None:
            self._left_wall_view = False
            self.open_wall(element.wall)
        if self.view.mode == "3-D":
            wall = None if element.wall is None else self._building.walls().get(element.wall)
            placed = None
            if element.box is not None:
                placed = facing_box(element.box, self._centre_world)
            elif wall is not None:
                placed = facing_point(np.asarray(element.center), wall, self._centre_world)
            if placed is not None:
                camera = self.session.client.camera
                camera.position, camera.look_at = tuple(placed[0]), tuple(placed[1])
            return
        if element.wall is None:  # free-standing: no wall view to open
            return
        if self.view.wall is None or self.view.wall["id"] != element.wall:
            self.open_wall(element.wall)
        if self._zoomed:
            self.view.zoom_to(np.asarray(element.center, float))

    def mark(self, outlines: dict[str, list[scene.Outline]], elements: list[Detection], selected: str | None
             ) -> None:
        """The wall view's outlines (status colours as in 3-D), the selection ringed, and each element's label."""
        self._marked = (outlines, elements, selected)
        self.view.mark_section([o for drawn in outlines.values() for o in drawn])
        wall = self.view.wall
        if self.view.mode != "wall" or wall is None:
            return
        shown = [*scene.opening_outlines(wall), *outlines.get(wall["id"], [])]
        on_wall = [d for d in elements if d.wall == wall["id"]]
        chosen = next((d for d in on_wall if d.id == selected), None)
        if chosen is not None:
            shown.append(scene.Outline(chosen.center, chosen.width + 0.03, chosen.height + 0.03, wall,
                                       SELECTED_COLOUR))
        captions = [(d.id, f"{d.type} {d.score:.2f}", scene.caption_point(d, wall)) for d in on_wall]
        self.view.mark_wall(shown, captions)
