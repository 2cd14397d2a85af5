"""Walls panel (the Workspace), one per browser: who is reviewing (asked once per browser, then remembered in
its local storage), which place and wall this browser works on (choosing a wall opens the wall view), the
walls with their counts, and a wall's full-resolution points as a local crop."""

from __future__ import annotations

import re
import threading
from collections.abc import Callable

import numpy as np
import viser

from app.markup import text
from app.project_session import check_reviewer
from app.scene import ROOT
from app.session import Session, failure
from pipeline.crop import Crop

REVIEWER_KEY = "asis-reviewer"
"""This browser's reviewer, in its local storage: asked once per browser, not on every page load."""
ALL_WALLS = "all walls"
CROP = f"{ROOT}/crop"
"""Part of the building: hidden with it in the wall and plan views."""
WHOLE_BUILDING = "whole building"


def place_of(wall: dict) -> tuple[str, ...]:
    """The places a wall face belongs to, widest first: its storey, then its storey and room."""
    storey, room = wall.get("storey"), wall.get("room")
    if storey is None:
        return ()
    return (str(storey),) if room is None else (str(storey), f"{storey} · {room}")


def places(walls: dict[str, dict]) -> tuple[str, ...]:
    """Every storey and room of the walls, in order (B2 before B10, S1-R2 before S1-R10): what the Place
    dropdown offers after the whole building."""
    return tuple(sorted({place for wall in walls.values() for place in place_of(wall)}, key=_natural))


def _natural(text: str) -> list[tuple[int, str]]:
    """A sort key reading the runs of digits in `text` as numbers."""
    return [(int(run), "") if run.isdigit() else (-1, run) for run in re.split(r"(\d+)", text)]


def _residual(value: float | None) -> str:
    return "no designed wall" if value is None else f"{value:.1f} mm"


class WorkspacePanel:
    def __init__(self, session: Session, walls: Callable[[], dict[str, dict]], crop: Callable[[str], Crop],
                 centre: np.ndarray, *, residuals: Callable[[], dict[str, float | None]] = dict) -> None:
        """`crop` gives a wall's points in the local frame; `centre` recentres them; `residuals` each wall's
        distance from the aligned design, mm (empty when the project is not aligned)."""
        self.session, self._walls, self._crop, self._residuals = session, walls, crop, residuals
        self._centre = centre
        gui = session.client.gui
        self.name = gui.add_text("Reviewer", "", hint="your name: stored with every decision")
        self.place = gui.add_dropdown("Place", (WHOLE_BUILDING,), initial_value=WHOLE_BUILDING,
                                      hint="a storey or a room: the wall list keeps its walls")
        self.wall = gui.add_dropdown("Wall", (ALL_WALLS,), initial_value=ALL_WALLS,
                                     hint="the wall to review, in the wall view")
        self.table = gui.add_markdown("")
        gui.add_button("Load full-resolution points").on_click(lambda _: self._load_crop())
        gui.add_button("Remove crop").on_click(lambda _: self._remove_crop())
        self.name.on_update(lambda _: self._name_typed())
        self.wall.on_update(self._wall_chosen)
        self.place.on_update(lambda _: self._place_chosen())
        session.on_wall.append(self._follow)
        self._counts: dict[str, int] = {}

    def greet(self) -> None:
        """The reviewer this browser named before, else the name dialog (off the event thread: reading the
        browser's storage waits for its answer)."""
        threading.Thread(target=self._recall, daemon=True).start()

    def _recall(self) -> None:
        try:
            remembered = self.session.client.local_storage.get_item(REVIEWER_KEY, timeout=5.0)
            name = check_reviewer(remembered) if remembered else None
        except Exception:  # no storage, no answer, or not a name asis accepts: ask
            name = None
        if name is None:
            self.ask_name()
            return
        self.session.reviewer = name
        self.name.value = name  # type: ignore[misc]  # viser 1.1 props hide the setter
        self.session.tell(f"Reviewing as {name}", "change the name in the Walls tab")

    def ask_name(self) -> None:
        """A modal on first connection: every decision needs a name."""
        with self.session.client.gui.add_modal("Who is reviewing?") as modal:
            typed = self.session.client.gui.add_text("Your name", "")
            done = self.session.client.gui.add_button("Start reviewing")

        @done.on_click
        def _(_: viser.GuiEvent) -> None:
            try:
                self.name.value = check_reviewer(str(typed.value))  # type: ignore[misc]  # viser 1.1 props hide the setter
            except Exception as error:
                self.session.tell("A name is needed", failure(error), error=True)
                return
            modal.close()

    def _name_typed(self) -> None:
        """The Reviewer field: a valid name becomes this browser's; any other is refused (and told)."""
        try:
            self.session.reviewer = check_reviewer(str(self.name.value))
        except Exception as error:
            self.session.reviewer = ""
            self.session.tell("Not a reviewer name", failure(error), error=True)
            return
        self.session.client.local_storage.set_item(REVIEWER_KEY, self.session.reviewer)

    def show_walls(self, counts: dict[str, int]) -> None:
        """The walls with their sizes, openings and element counts; the dropdown follows new walls."""
        self._counts = counts
        offered = (WHOLE_BUILDING, *places(self._walls()))
        if self.place.options != offered:
            self.place.options = offered
        walls = self.listed()
        if self.wall.options != (ALL_WALLS, *sorted(walls)):
            self.wall.options = (ALL_WALLS, *sorted(walls))
        located = any(place_of(w) for w in walls.values())
        residuals = self._residuals()
        rows = [f"| {text(w['id'])} |" + (f" {text((place_of(w) or ('–',))[-1])} |" if located else "")
                + f" {w['width']:.2f} × {w['height']:.2f} | {len(w.get('openings', []))} | "
                  f"{counts.get(w['id'], 0)} |" + (f" {_residual(residuals.get(w['id']))} |" if residuals else "")
                for _, w in sorted(walls.items())]
        header = ("| wall |" + (" place |" if located else "") + " size (m) | openings | elements |"
                  + (" off design |" if residuals else ""))
        separator = "|---" * (header.count("|") - 1) + "|"
        table = "" if not rows else "\n".join([header, separator, *rows])
        if self.table.content != table:
            self.table.content = table

    def _place_chosen(self) -> None:
        self.show_walls(self._counts)
        for callback in self.session.on_place:
            callback()

    def listed(self) -> dict[str, dict]:
        """The walls of the chosen place (from the browser: anything not offered is the whole building)."""
        every = self._walls()
        place = self.place.value
        if place not in places(every):
            return every
        return {key: w for key, w in every.items() if place in place_of(w)}

    def _follow(self) -> None:
        """The wall dropdown shows the wall this browser works on, however it was chosen (e.g. on the plan)."""
        shown = ALL_WALLS if self.session.wall is None else self.session.wall
        if self.wall.value != shown and shown in self.wall.options:
            self.wall.value = shown  # type: ignore[misc]  # viser 1.1 props hide the setter

    def _wall_chosen(self, event: viser.GuiEvent) -> None:
        if event.client is None:
            return
        wall = self._walls().get(self.wall.value)
        self.session.choose_wall(None if wall is None else wall["id"])

    def _load_crop(self) -> None:
        wall = self.session.wall
        if wall is None:
            self.session.tell("Choose a wall first", "the crop holds one wall's points at full resolution")
            return
        crop = self._crop(wall)
        points = (crop.xyz.astype(np.float64) - self._centre).astype(np.float32)
        self.session.client.scene.add_point_cloud(CROP, points, crop.rgb, point_size=0.004,
                                                  precision="float32", point_shape="square")
        shown = f"{len(points):,} points" + (f" of {crop.available:,}" if crop.available > len(points) else "")
        self.session.tell(f"{wall} at full resolution", shown)

    def _remove_crop(self) -> None:
        self.session.client.scene.remove_by_name(CROP)
