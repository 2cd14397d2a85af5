"""Review panel, one per browser and target: the review queue (the chosen wall's elements, or every wall's,
least certain first, filtered by status, type and score) with the progress; Confirm / Reject / Next first and
largest, then Relabel as runner-up, Previous / Undo / Redo; Relabel, Resize, Move (drag the handle in the wall
plane, or nudge), Add missing (click on a wall), Delete; for an `unknown` object (no library type), New library
object from the scan: its crop becomes a library object in one click and the next run finds the others.

The same panel edits the ground truth (without Confirm / Reject: every truth object stands). After a run the
least certain proposal is selected, so Confirm and Reject act on it at once and move on to the next in the
queue: a building is reviewed with one click per proposal. Selecting an element shows it in this browser's view.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import viser

from app.markup import text
from app.picking import pick_wall
from app.project_session import History, ProjectSession, Verdict, check_number
from app.queue import ANY_TYPE, STATUS_FILTERS, QueueFilter, margin, place, progress, queue
from app.review import Review, ReviewError
from app.scene import rotation_yaw, wall_rotation, yaw_rotation
from app.session import Session, failure
from app.store import Decision, Target
from pipeline.models import UNKNOWN, Detection, OrientedBox

_NUDGE_M = 0.01


class ReviewPanel:
    def __init__(self, session: Session, title: str, project: ProjectSession, target: Target,
                 on_change: Callable[[str | None], None], centre_world: np.ndarray) -> None:
        """The panel of `target` (the detections, or the ground truth: no Confirm / Reject, every truth object
        stands); `on_change` redraws; `centre_world` undoes the recentring."""
        self.session, self.title, self._project, self._target = session, title, project, target
        self._on_change, self._centre = on_change, centre_world
        decides = target == "detection"
        self.selected: str | None = None
        self._labels: dict[str, str] = {}
        client = session.client
        gui = client.gui
        types = project.types
        self.summary = gui.add_markdown("no detections yet: run the pipeline" if decides else
                                        "no ground truth yet")
        self.current = gui.add_markdown("")
        self.runner_up = None
        if decides:  # the two decisions and the step on, largest and first: a wall is reviewed with them
            gui.add_button("Confirm", color="green", icon=viser.Icon.CHECK).on_click(
                lambda _: self._verdict("confirm"))
            gui.add_button("Reject", color="red", icon=viser.Icon.X).on_click(lambda _: self._verdict("reject"))
        gui.add_button("Next", icon=viser.Icon.ARROW_RIGHT).on_click(lambda _: self._step(+1))
        if decides:
            self.runner_up = gui.add_button("Relabel as runner-up", disabled=True,
                                            hint="the type the pipeline ranked second for this element")
            self.runner_up.on_click(lambda _: self._relabel_runner_up())
        self.chooser = gui.add_dropdown("Element", ("",), hint="least certain first: the review queue over the "
                                        "chosen wall, or every wall")
        gui.add_button("Previous").on_click(lambda _: self._step(-1))
        self.undo = gui.add_button("Undo", disabled=True, hint="your latest step still in effect")
        self.redo = gui.add_button("Redo", disabled=True, hint="the step you took back last")
        self._filter = QueueFilter(status="open" if decides else "all")
        if decides:
            with gui.add_folder("Filter", expand_by_default=False):
                self.status_filter = gui.add_dropdown("Status", STATUS_FILTERS, initial_value="open")
                self.type_filter = gui.add_dropdown("Type", (ANY_TYPE, *types, UNKNOWN), initial_value=ANY_TYPE)
                self.score_filter = gui.add_multi_slider("Score", 0.0, 1.0, 0.01, (0.0, 1.0))
            for control in (self.status_filter, self.type_filter, self.score_filter):
                control.on_update(lambda _: self._filtered())
        with gui.add_folder("Edit", expand_by_default=not decides):
            self.kind = kind = gui.add_dropdown("Type", tuple(types) or ("",), initial_value=(types or [""])[0])
            gui.add_button("Relabel").on_click(lambda _: self._decide(
                lambda reviewer, element: project.relabel(target, reviewer, element, kind.value)))
            self.width = gui.add_number("Width (mm)", 100.0, min=5.0, max=2000.0, step=1.0)
            self.height = gui.add_number("Height (mm)", 100.0, min=5.0, max=2000.0, step=1.0)
            gui.add_button("Resize").on_click(lambda _: self._resize())
            for label, du, dv in (("◀ 1 cm", -1, 0), ("▶ 1 cm", 1, 0), ("▲ 1 cm", 0, 1), ("▼ 1 cm", 0, -1)):
                gui.add_button(label).on_click(self._nudger(du * _NUDGE_M, dv * _NUDGE_M))
            gui.add_button("Add missing (then click on a wall)").on_click(lambda _: self._arm_add(kind.value))
            gui.add_button("Delete").on_click(lambda _: self._verdict("delete"))
        with gui.add_folder("Free-standing box", expand_by_default=False):
            self.box_fields = BoxFields(gui)
            gui.add_button("Apply box", hint="the selected free-standing object's box as typed; or drag its handle "
                           "(move in plan, turn about Z)").on_click(lambda _: self._edit_box(None))
        if decides:
            with gui.add_folder("Unknown object", expand_by_default=False):
                self.new_type = gui.add_text("New type", "", hint="a letter, then letters, digits, _ or -")
                gui.add_button("New library object from the scan", hint="the selected unknown object's colour and "
                               "depth cropped from the scan, its size from its box; the next run finds the others"
                               ).on_click(lambda _: self._learn())
        self.undo.on_click(lambda _: self._history("undo"))
        self.redo.on_click(lambda _: self._history("redo"))
        self.chooser.on_update(self._chosen)
        self.box_handle = client.scene.add_transform_controls(
            f"/handles/{title.lower().replace(' ', '-')}-box", scale=0.4, active_axes=(True, True, False),
            visible=False)  # x, y and the XY plane to move, the ring about Z to turn: an upright box's freedoms
        self.box_handle.on_update(lambda event: self._edit_box(event.target) if event.phase == "end" else None)
        self.handle = client.scene.add_transform_controls(
            f"/handles/{title.lower().replace(' ', '-')}", scale=0.12, active_axes=(True, True, False),
            disable_rotations=True, disable_sliders=True, visible=False)
        self.handle.on_update(lambda event: self._dragged(event.target.position) if event.phase == "end" else None)
        session.on_wall.append(self._wall_changed)

    def chosen(self) -> Detection | None:
        """The selected element, as the review has it now."""
        review = self._review()
        return None if review is None or self.selected is None else next(
            (d for d in review.elements() if d.id == self.selected), None)

    def _review(self) -> Review | None:
        return self._project.review_of(self._target)

    def set_types(self, types: list[str]) -> None:
        """The library changed: Relabel and Add offer its types."""
        self.kind.options = tuple(types) or ("",)
        if self._target == "detection":
            self.type_filter.options = (ANY_TYPE, *types, UNKNOWN)

    def refresh(self) -> None:
        """Show the review's current state; keeps the selection unless its element is gone."""
        if self.kind.options != (tuple(self._project.types) or ("",)):  # a library object was added meanwhile
            self.set_types(self._project.types)
        review = self._review()
        if review is None:
            return
        elements = review.elements()
        overall = progress(elements)
        summary = f"{overall}" if self._target == "detection" else f"{overall.total} elements"
        if self.session.wall is not None:
            on_wall = progress(elements, self.session.wall)
            summary += (f" · {self.session.wall}: {on_wall}" if self._target == "detection" else
                        f" · {on_wall.total} on {self.session.wall}")
        counts = {s: sum(d.status == s for d in elements) for s in ("proposed", "confirmed", "rejected")}
        summary += (f"  \n{counts['proposed']} proposed, {counts['confirmed']} confirmed, "
                    f"{counts['rejected']} rejected")
        if self.summary.content != summary:
            self.summary.content = summary
        shown = self._listed(elements)
        if self.selected not in {d.id for d in shown}:
            pending = [d.id for d in shown if d.status == "proposed"]
            self.selected = next(iter(pending or [d.id for d in shown]), None)
        self._labels = {f"{d.score:.2f} {d.type} · {place(d)} · {d.status} · {d.id}": d.id for d in shown}
        if self.chooser.options != (tuple(self._labels) or ("",)):  # a wall's list is long: send it when it changed
            self.chooser.options = tuple(self._labels) or ("",)
        chosen = next((d for d in shown if d.id == self.selected), None)
        self.chooser.value = next((k for k, v in self._labels.items() if v == self.selected), "")  # type: ignore[misc]  # viser 1.1 props hide the setter
        second = None if chosen is None or not chosen.alternatives else chosen.alternatives[0]
        current = "" if chosen is None else (
            f"**{text(chosen.type)}** on {text(place(chosen))} (score {chosen.score:.2f}, margin "
            f"{margin(chosen):.2f}, {chosen.source}): {chosen.status}" + ("" if second is None else
                                  f"  \nrunner-up: {text(second.type)} ({second.score:.2f})") + _measured(chosen))
        if self.runner_up is not None and self.runner_up.disabled != (second is None):
            self.runner_up.disabled = second is None
        if self.current.content != current:
            self.current.content = current
        self._show_handle(chosen)
        self._show_history()
        if chosen is not None:
            self.width.value, self.height.value = round(chosen.width * 1000, 1), round(chosen.height * 1000, 1)  # type: ignore[misc]  # viser 1.1 props hide the setter
            if chosen.box is not None:
                self.box_fields.show(chosen.box)

    def _wall_changed(self) -> None:
        """A wall chosen (or all walls): its queue starts at its least certain proposal."""
        self.selected = None
        self.refresh()
        self._on_change(None)

    def _listed(self, elements: list[Detection]) -> list[Detection]:
        """The queue: the chosen wall's elements (every wall's when none is chosen) the filter admits, least
        certain first."""
        return queue(elements, self._filter, self.session.wall)

    def _filtered(self) -> None:
        """The filter changed in the browser (any value: the queue filter checks them)."""
        try:
            low, high = (float(x) for x in self.score_filter.value)
        except (TypeError, ValueError):
            low, high = 0.0, 1.0
        self._filter = QueueFilter(str(self.status_filter.value), str(self.type_filter.value), (low, high))
        self.refresh()
        self._on_change(None)

    def _show_history(self) -> None:
        """Undo and Redo enabled only when this browser's reviewer has a step to take back or re-apply."""
        can_undo, can_redo = self._project.undo_possible(self._target, self.session.reviewer)
        if self.undo.disabled != (not can_undo):
            self.undo.disabled = not can_undo
        if self.redo.disabled != (not can_redo):
            self.redo.disabled = not can_redo

    def _show_handle(self, chosen: Detection | None) -> None:
        editing = chosen is not None and self.session.editing == self.title
        box = chosen.box if editing and chosen is not None and chosen.wall is None else None
        if box is None:
            self.box_handle.visible = False
        else:
            self.box_handle.wxyz = yaw_rotation(box.yaw_deg)
            self.box_handle.position = tuple(np.asarray(box.center, float) - self._centre)
            self.box_handle.visible = True
        wall = None if chosen is None or chosen.wall is None else self._project.walls.get(chosen.wall)
        if chosen is None or wall is None or self.session.editing != self.title:
            self.handle.visible = False
            return
        self.handle.wxyz = wall_rotation(wall)
        self.handle.position = tuple(np.asarray(chosen.center) + np.asarray(wall["normal"]) * 0.03 - self._centre)
        self.handle.visible = True

    def _select(self, element: str | None) -> None:
        """Select `element` and show it in this browser's view (the caller redraws the scene)."""
        self.selected = element
        self.session.editing = self.title
        self.refresh()
        review = self._review()
        chosen = None if review is None else next((d for d in review.elements() if d.id == element), None)
        # a wall gone meanwhile, or of an older run: stay; a free-standing element has none and is shown in 3-D
        if chosen is not None and (chosen.wall is None or chosen.wall in self._project.walls):
            self.session.focus(chosen)

    def _chosen(self, event: viser.GuiEvent) -> None:
        if event.client is None:  # set by refresh, not by the reviewer
            return
        element = self._labels.get(self.chooser.value)
        if element is not None and element != self.selected:
            self._select(element)
            self._on_change(None)

    def _decide(self, work: Callable[[str, str], object], then: Callable[[], None] | None = None) -> None:
        """`work(reviewer, selected element)` for this browser, then `then()` and a redraw; a refusal or a
        failure (the journal's too) is told as an error: a button never silently does nothing."""
        decided = self.selected
        if self._review() is None or decided is None:
            self.session.tell("Nothing selected", "run the pipeline, then choose an element", error=True)
            return
        self.session.editing = self.title
        try:
            work(self.session.reviewer, decided)
        except Exception as error:
            self.session.tell("Not stored", failure(error), error=True)
            return
        if then is not None:
            then()
        self._on_change(decided)

    def _learn(self) -> None:
        """The selected unknown object as a new library object named in New type (the session checks both)."""
        def learn(reviewer: str, element: str) -> str:
            message = self._project.learn_unknown(reviewer, element, self.new_type.value)
            self.session.tell("Library object added", message)
            return message

        self._decide(learn)

    def _relabel_runner_up(self) -> None:
        """One click for the commonest correction: the pipeline's second type was the right one."""
        review = self._review()
        chosen = None if review is None or self.selected is None else review.get(self.selected)
        if chosen is None or not chosen.alternatives:
            return
        kind = chosen.alternatives[0].type
        self._decide(lambda reviewer, element: self._project.relabel(self._target, reviewer, element, kind))

    def _verdict(self, verdict: Verdict) -> None:
        self._decide(lambda reviewer, element: self._project.decide(self._target, reviewer, element, verdict),
                     lambda: self._select(self._neighbour(+1, pending_only=True)))

    def _resize(self) -> None:
        def resize(reviewer: str, element: str) -> Decision:
            width_mm = check_number("Width (mm)", self.width.value, 5.0, 3000.0)
            height_mm = check_number("Height (mm)", self.height.value, 5.0, 3000.0)
            return self._project.resize(self._target, reviewer, element, width_mm / 1000, height_mm / 1000)

        self._decide(resize)

    def _edit_box(self, handle: viser.TransformControlsHandle | None) -> None:
        """The selected free-standing object's box: the handle let go (its place and turn, the typed size) or
        the typed fields (`handle` None); the session checks every value."""
        def edit(reviewer: str, element: str) -> Decision:
            if handle is None:
                centre, yaw = self.box_fields.centre(), self.box_fields.yaw_deg.value
            else:
                centre, yaw = np.add(handle.position, self._centre)[:2], rotation_yaw(handle.wxyz)
            return self._project.edit_box(self._target, reviewer, element, centre, yaw, self.box_fields.size_m())

        self._decide(edit)

    def _nudger(self, du: float, dv: float) -> Callable[[viser.GuiEvent], None]:
        return lambda _: self._nudge(du, dv)

    def _nudge(self, du: float, dv: float) -> None:
        self._decide(lambda reviewer, element: self._project.nudge(self._target, reviewer, element, du, dv))

    def _dragged(self, position: np.ndarray) -> None:
        """The handle was let go at `position`: the element moves there, in its wall's plane."""
        point = np.add(position, self._centre)
        self._decide(lambda reviewer, element: self._project.move_to_point(self._target, reviewer, element,
                                                                           point))

    def _arm_add(self, kind: str) -> None:
        """The next click on a wall places a new element of `kind` there."""
        if self._review() is None:
            self.session.tell("Nothing to add to", "run the pipeline first", error=True)
            return
        client = self.session.client

        @client.scene.on_click()
        def place(event: viser.SceneClickEvent) -> None:
            client.scene.remove_click_callback(place)
            try:
                hit = pick_wall(np.add(event.ray_origin, self._centre), np.asarray(event.ray_direction, float),
                                list(self._project.walls.values()))
                if hit is None:
                    self.session.tell("Not added", "the click did not meet a wall")
                    return
                wall_id, u, v = hit
                decision = self._project.add(self._target, self.session.reviewer, kind, wall_id, u, v)
            except Exception as error:
                self.session.tell("Not stored", failure(error), error=True)
                return
            self.selected, self.session.editing = decision.element, self.title
            self._on_change(decision.element)

    def _history(self, action: History) -> None:
        try:
            decision = self._project.history(self._target, self.session.reviewer, action)
        except ReviewError as error:  # nothing to undo: a fact, not a fault
            self.session.tell(f"Nothing to {action}", str(error))
            return
        except Exception as error:
            self.session.tell(f"Not {action}ne", failure(error), error=True)
            return
        self.selected, self.session.editing = decision.element, self.title
        self._on_change(decision.element)

    def _step(self, direction: int) -> None:
        self._select(self._neighbour(direction))
        self._on_change(None)

    def _neighbour(self, direction: int, pending_only: bool = False) -> str | None:
        """The element `direction` places from the selection in the list (the first or last when the selection
        is not listed); with `pending_only`, among proposals while there are any."""
        review = self._review()
        if review is None:
            return None
        shown = self._listed(review.elements())
        ids = [d.id for d in shown if not pending_only or d.status == "proposed"] or [d.id for d in shown]
        if not ids:
            return None
        if self.selected not in ids:
            return ids[0] if direction >= 0 else ids[-1]
        return ids[(ids.index(self.selected) + direction) % len(ids)]


class BoxFields:
    """The typed box of a free-standing object: centre in plan (m), yaw (°) and its sides (mm)."""

    def __init__(self, gui: viser.GuiApi) -> None:
        self.x = gui.add_number("Centre x (m)", 0.0, step=0.001)
        self.y = gui.add_number("Centre y (m)", 0.0, step=0.001)
        self.yaw_deg = gui.add_number("Yaw (°)", 0.0, min=-360.0, max=360.0, step=0.1)
        self.sides = [gui.add_number(label, 100.0, min=20.0, max=5000.0, step=1.0)
                      for label in ("Box x (mm)", "Box y (mm)", "Box height (mm)")]

    def show(self, box: OrientedBox) -> None:
        self.x.value, self.y.value = round(box.center[0], 3), round(box.center[1], 3)  # type: ignore[misc]  # viser 1.1 props hide the setter
        self.yaw_deg.value = round(box.yaw_deg, 1)  # type: ignore[misc]  # viser 1.1 props hide the setter
        for field, side in zip(self.sides, box.size, strict=True):
            field.value = round(side * 1000, 1)  # type: ignore[misc]  # viser 1.1 props hide the setter

    def centre(self) -> list[object]:
        """As typed (the session checks it), world metres."""
        return [self.x.value, self.y.value]

    def size_m(self) -> list[object]:
        """As typed, in metres where typed as numbers (anything else goes to the session's check as it is)."""
        return [v / 1000 if isinstance(v, int | float) and not isinstance(v, bool) else v
                for v in (f.value for f in self.sides)]


def _measured(element: Detection) -> str:
    """An unknown object's measured box and colour, as markdown (empty for a library type's element)."""
    if element.type != UNKNOWN:
        return ""
    depth = "" if element.depth is None else f" × {element.depth * 1000:.0f}"
    colour = "" if element.colour is None else " · colour rgb" + text(tuple(element.colour))
    return f"  \nmeasured {element.width * 1000:.0f} × {element.height * 1000:.0f}{depth} mm{colour}"
