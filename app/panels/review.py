"""Review panel, one per browser: reviewer name, the detections by score, Confirm / Reject / Next / Previous /
Undo / Relabel / Delete. After a run the top proposal is selected, so Confirm and Reject act on it at once and
move on to the next proposal."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import viser

from app.picking import pick_wall
from app.review import Review, ReviewError


class ReviewPanel:
    def __init__(self, client: viser.ClientHandle, review: Callable[[], Review | None],
                 on_change: Callable[[str | None], None], types: list[str],
                 sizes: dict[str, tuple[float, float]], centre_world: np.ndarray) -> None:
        """`sizes` gives new elements their library width and height; `centre_world` undoes the recentring."""
        self.client, self._review, self._on_change = client, review, on_change
        self._sizes, self._centre = sizes, centre_world
        self.selected: str | None = None
        gui = client.gui
        with gui.add_folder("Review"):
            self.name = gui.add_text("Reviewer", "", hint="your name: stored with every decision")
            self.summary = gui.add_markdown("no detections yet: run the pipeline")
            self.current = gui.add_markdown("")
            confirm = gui.add_button("Confirm", color="green")
            reject = gui.add_button("Reject", color="red")
            previous = gui.add_button("Previous")
            following = gui.add_button("Next")
            undo = gui.add_button("Undo")
            with gui.add_folder("Nudge (1 cm)", expand_by_default=False):
                nudges = [(gui.add_button(label), du, dv) for label, du, dv in
                          (("Left", -0.01, 0.0), ("Right", 0.01, 0.0), ("Up", 0.0, 0.01), ("Down", 0.0, -0.01))]
            kind = gui.add_dropdown("Type", tuple(types) or ("",), initial_value=(types or [""])[0])
            relabel = gui.add_button("Relabel")
            add = gui.add_button("Add missing (then click on a wall)")
            delete = gui.add_button("Delete")
        for button, du, dv in nudges:
            button.on_click(lambda _, du=du, dv=dv: self._nudge(du, dv))
        add.on_click(lambda _: self._arm_add(kind.value))
        relabel.on_click(lambda _: self._decide("relabel", kind.value))
        delete.on_click(lambda _: self._decide("delete"))
        confirm.on_click(lambda _: self._decide("confirm"))
        reject.on_click(lambda _: self._decide("reject"))
        previous.on_click(lambda _: self._step(-1))
        following.on_click(lambda _: self._step(+1))
        undo.on_click(lambda _: self._undo())

    def refresh(self) -> None:
        review = self._review()
        if review is None:
            return
        elements = review.elements()
        counts = {s: sum(d.status == s for d in elements) for s in ("proposed", "confirmed", "rejected")}
        self.summary.content = (f"{len(elements)} detections: {counts['proposed']} proposed, "
                                f"{counts['confirmed']} confirmed, {counts['rejected']} rejected")
        ids = [d.id for d in elements]
        if self.selected not in ids:
            pending = [d.id for d in elements if d.status == "proposed"]
            self.selected = (pending or ids or [None])[0]
        chosen = next((d for d in elements if d.id == self.selected), None)
        self.current.content = "" if chosen is None else (
            f"**{chosen.type}** on {chosen.wall} (score {chosen.score:.2f}, {chosen.source}): {chosen.status}")

    def _decide(self, action: str, *arguments: str) -> None:
        review = self._review()
        if review is None or self.selected is None:
            return
        try:
            getattr(review, action)(self.name.value, self.selected, *arguments)
        except ReviewError as error:
            self.client.add_notification("Not stored", str(error), color="red", auto_close_seconds=4.0)
            return
        decided = self.selected
        self._step(+1, pending_only=True)
        self._on_change(decided)

    def _nudge(self, du: float, dv: float) -> None:
        review = self._review()
        if review is None or self.selected is None:
            return
        current = review.get(self.selected)
        self._decide("move", current.u + du, current.v + dv)

    def _arm_add(self, kind: str) -> None:
        """The next click on a wall places a new element of `kind` there."""
        review = self._review()
        if review is None:
            return
        sizes = self._sizes.get(kind, (0.1, 0.1))

        @self.client.scene.on_click()
        def place(event: viser.SceneClickEvent) -> None:
            self.client.scene.remove_click_callback(place)
            hit = pick_wall(np.add(event.ray_origin, self._centre), event.ray_direction, list(review.walls.values()))
            if hit is None:
                self.client.add_notification("Not added", "the click did not meet a wall", auto_close_seconds=3.0)
                return
            wall_id, u, v = hit
            try:
                decision = review.add(self.name.value, kind, wall_id, u, v, *sizes)
            except ReviewError as error:
                self.client.add_notification("Not stored", str(error), color="red", auto_close_seconds=4.0)
                return
            self.selected = decision.element
            self._on_change(decision.element)

    def _undo(self) -> None:
        review = self._review()
        if review is None:
            return
        try:
            decision = review.undo(self.name.value)
        except ReviewError as error:
            self.client.add_notification("Nothing undone", str(error), auto_close_seconds=3.0)
            return
        self.selected = decision.element
        self._on_change(decision.element)

    def _step(self, direction: int, pending_only: bool = False) -> None:
        review = self._review()
        if review is None:
            return
        elements = review.elements()
        ids = [d.id for d in elements if not pending_only or d.status == "proposed"] or [d.id for d in elements]
        if not ids:
            return
        position = ids.index(self.selected) if self.selected in ids else -1
        self.selected = ids[(position + direction) % len(ids)]
        self.refresh()
        self._on_change(None)
