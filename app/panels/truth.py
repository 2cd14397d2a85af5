"""Ground-truth actions, one set per browser, under the truth's review panel: start from the confirmed
detections, open a truth file (typed path inside the project, or uploaded), save `truth.json`."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import viser

from app.panels import ORDER
from app.session import Session, tell_outcome


@dataclass(frozen=True)
class TruthActions:
    """What the server does for the panel; each returns a line for the reviewer or raises AsisError."""

    from_confirmed: Callable[[str], str]
    """(reviewer) → adds confirmed detections not yet in the truth."""
    open_path: Callable[[str, str], str]
    """(reviewer, typed path) → replaces the truth with the file's objects."""
    open_upload: Callable[[str, str, bytes], str]
    """(reviewer, file name, content) → the same for an uploaded file."""
    save: Callable[[], str]
    """Writes truth.json."""


def populate_truth_actions(session: Session, actions: TruthActions) -> None:
    gui = session.client.gui
    with gui.add_folder("Ground truth files", order=ORDER["Ground truth files"]):
        start = gui.add_button("Add confirmed detections to the truth")
        path = gui.add_text("Truth file", "truth.json", hint="a path inside the project folder")
        opened = gui.add_button("Open truth file")
        upload = gui.add_upload_button("Upload truth file", mime_type="application/json")
        save = gui.add_button("Save truth.json", color="green")

    def run(title: str, work: Callable[[], str]) -> None:
        tell_outcome(session.client, work, title, f"{title}: failed")

    start.on_click(lambda _: run("Truth", lambda: actions.from_confirmed(session.reviewer)))
    opened.on_click(lambda _: run("Truth opened", lambda: actions.open_path(session.reviewer, path.value)))
    save.on_click(lambda _: run("Truth saved", actions.save))

    @upload.on_upload
    def _(_: viser.GuiEvent) -> None:
        file = upload.value
        run("Truth uploaded", lambda: actions.open_upload(session.reviewer, file.name, file.content))
