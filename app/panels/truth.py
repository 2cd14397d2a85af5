"""Ground-truth actions, one set per browser, under the truth's review panel: start from the confirmed
detections, open a truth file (typed path inside the project, or uploaded), save `truth.json`."""

from __future__ import annotations

from collections.abc import Callable

from app.project_session import ProjectSession
from app.session import Session, tell_outcome


def populate_truth_actions(session: Session, project: ProjectSession, on_change: Callable[[], None]) -> None:
    """The panel; each action runs on `project` for this browser's reviewer, then `on_change()` redraws."""
    gui = session.client.gui
    start = gui.add_button("Add confirmed detections to the truth")
    path = gui.add_text("Truth file", "truth.json", hint="a path inside the project folder")
    opened = gui.add_button("Open truth file")
    upload = gui.add_upload_button("Upload truth file", mime_type="application/json")
    save = gui.add_button("Save truth.json", color="green")

    def run(title: str, work: Callable[[], str]) -> None:
        if tell_outcome(session.client, work, title, f"{title}: failed"):
            on_change()

    start.on_click(lambda _: run("Truth", lambda: project.truth_from_confirmed(session.reviewer)))
    opened.on_click(lambda _: run("Truth opened", lambda: project.open_truth_path(session.reviewer, path.value)))
    save.on_click(lambda _: run("Truth saved", project.save_truth))

    def open_upload() -> str:
        file = upload.value
        return project.open_truth_upload(session.reviewer, file.name, file.content)

    upload.on_upload(lambda _: run("Truth uploaded", open_upload))
