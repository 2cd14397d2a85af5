"""Panels without a browser: the pipeline job is supervised, user text is escaped, a refused decision is told."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
import pytest

from app.markup import plain, text
from app.panels.metrics import counts_figure, summary_markdown
from app.panels.pipeline import JobState, PipelineJob
from pipeline.errors import AsisError
from pipeline.evaluate import Evaluation, TruthObject
from pipeline.models import DetectParams
from pipeline.progress import Progress
from tests.app.conftest import tiny_project

PAYLOAD = '<iframe srcdoc="<script>parent.__xss=1</script>">|**x**'


def test_text_renders_as_its_characters() -> None:
    escaped = text(PAYLOAD)
    assert "<" not in escaped and ">" not in escaped and '"' not in escaped
    assert "\\|" in escaped and "\\*\\*x\\*\\*" in escaped, "a | cannot split a table cell, ** not emphasise"
    assert text("a\nb\r\nc") == "a b c", "one line: a newline cannot start a markdown block"
    assert plain(PAYLOAD).startswith("&lt;iframe srcdoc=&quot;")


def test_the_metrics_escape_truth_types() -> None:
    truth = TruthObject(id="t1", type=PAYLOAD, center=(0.0, 0.0, 0.0))
    evaluation = Evaluation(pairs=[], missed=[truth], false=[], warnings=[])
    table = summary_markdown(evaluation)
    assert "<iframe" not in table and f"| {text(PAYLOAD)} | 0 | 0 | 1 |" in table
    titles = [a.text for a in counts_figure(evaluation).layout.annotations]
    assert titles == [plain(PAYLOAD)]


def test_the_confusion_table_counts_look_alikes_and_escapes_types() -> None:
    from app.panels.metrics import confusion_markdown

    table = confusion_markdown({"socket": {"socket": 5, "switch": 2}, "switch": {"switch": 4, "none": 1},
                                "none": {PAYLOAD: 1}})
    rows = table.splitlines()
    assert "<iframe" not in table
    assert rows[2].endswith(f"detected | {text(PAYLOAD)} | socket | switch | none |")
    assert "| socket | 0 | 5 | 2 | 0 |" in rows and "| switch | 0 | 0 | 4 | 1 |" in rows
    assert "| none | 1 | 0 | 0 | 0 |" in rows


def _job(work) -> tuple[PipelineJob, list[tuple[JobState, str]]]:
    states: list[tuple[JobState, str]] = []
    return PipelineJob(work, lambda state, message, _: states.append((state, message))), states


@pytest.mark.parametrize("error", [RuntimeError("cv2.error: (-215) !_src.empty()"), MemoryError(),
                                   AsisError("walls: none found")])
def test_a_failing_run_ends_failed_and_run_comes_back(error: BaseException) -> None:
    runs: list[int] = []

    def work(_params: DetectParams, _progress: Progress, _wall: str | None) -> str:
        runs.append(1)
        if len(runs) == 1:
            raise error
        return "done again"

    job, states = _job(work)
    assert job.start(DetectParams())
    job.wait(10)
    assert job.state == "failed" and states[-1][0] == "failed"
    expected = str(error) if isinstance(error, AsisError) else type(error).__name__
    assert expected in states[-1][1]
    assert job.start(DetectParams()), "Run is possible again"
    job.wait(10)
    assert len(runs) == 2 and states[-1] == ("done", "done again")


class _FakeGui:
    """Enough of viser's GUI for a panel to build; buttons keep their click callbacks by label."""

    def __init__(self) -> None:
        from unittest.mock import MagicMock

        self._mock = MagicMock()
        self.clicks: dict[str, object] = {}
        self.buttons: dict[str, object] = {}
        self.markdowns: list = []

    def add_button(self, label: str, **_: object):
        from unittest.mock import MagicMock

        button = MagicMock()
        button.on_click.side_effect = lambda callback: self.clicks.setdefault(label, callback)
        self.buttons.setdefault(label, button)
        return button

    def add_number(self, label: str, initial: float, **_: object):
        from unittest.mock import MagicMock

        number = MagicMock()
        number.value = initial
        return number

    def add_markdown(self, content: str, **_: object):
        from unittest.mock import MagicMock

        markdown = MagicMock()
        markdown.content = content
        self.markdowns.append(markdown)
        return markdown

    def add_dropdown(self, label: str, options: tuple[str, ...], initial_value: str | None = None, **_: object):
        from unittest.mock import MagicMock

        dropdown = MagicMock()
        dropdown.options, dropdown.value = tuple(options), initial_value or options[0]
        setattr(self, f"dropdown_{label.lower()}", dropdown)
        return dropdown

    def __getattr__(self, name: str):
        return getattr(self._mock, name)


def test_the_pipeline_panel_shows_a_crashed_run_and_enables_run_again() -> None:
    """A run that dies of a library's exception (here a stand-in for cv2.error) ends `failed` in the panel
    and in a red notification to the browser that started it; Run is enabled again."""
    from unittest.mock import MagicMock

    from app.panels.pipeline import populate_pipeline

    def work(_params: DetectParams, _progress: Progress, _wall: str | None) -> str:
        raise RuntimeError("OpenCV(4.10) error: (-215:Assertion failed) !_src.empty()")

    gui = _FakeGui()
    job = populate_pipeline(gui, work, lambda _client: None)  # type: ignore[arg-type]
    client = MagicMock()
    gui.clicks["Run on all walls"](MagicMock(client=client))
    job.wait(10)
    assert job.state == "failed"
    title, body = client.add_notification.call_args.args
    assert title == "Run failed" and "RuntimeError" in body and "_src.empty()" in body
    (status,) = gui.markdowns
    assert status.content.startswith("**failed**: internal error \\(RuntimeError")
    assert gui.buttons["Run on all walls"].disabled is False and gui.buttons["Cancel"].disabled is True


def test_learn_from_reviews_runs_as_a_job_and_tells_what_it_learned() -> None:
    """The Pipeline panel's Learn button runs the session's learning on the job's worker, with its progress;
    Run and Learn are disabled meanwhile and come back when it is done."""
    from unittest.mock import MagicMock

    from app.panels.pipeline import populate_pipeline

    progressed: list[Progress] = []

    def learn(progress: Progress) -> str:
        progressed.append(progress)
        return "learned from 12 reviews: 3 proposals retyped"

    gui = _FakeGui()
    job = populate_pipeline(gui, lambda *_: "ran", lambda _client: None, learn)  # type: ignore[arg-type]
    gui.clicks["Learn from reviews"](MagicMock(client=MagicMock()))
    job.wait(10)
    assert job.state == "done" and len(progressed) == 1
    (status,) = gui.markdowns
    assert status.content == f"**done**: {text('learned from 12 reviews: 3 proposals retyped')}"
    assert gui.buttons["Learn from reviews"].disabled is False and gui.buttons["Run on all walls"].disabled is False


@pytest.fixture
def review_panel(tmp_path):
    """A Review panel of one browser on a project with one wall and one proposal."""
    from unittest.mock import MagicMock

    import numpy as np

    from app.panels.review import ReviewPanel
    from app.project_session import ProjectSession
    from app.review import Review
    from app.session import Session
    from pipeline.models import Detection

    project = tiny_project(tmp_path)
    session = ProjectSession(project)
    wall = {"id": "W1", "origin": [0, 0, 0], "u": [1, 0, 0], "v": [0, 0, 1], "normal": [0, -1, 0], "width": 4.0,
            "height": 2.5, "openings": []}
    proposal = Detection(id="d1", type=session.types[0], wall="W1", center=(1.0, 0.0, 1.0), u=1.0, v=1.0,
                         width=0.1, height=0.1, score=0.9, alpha=1.0, source="both", status="proposed")
    session.walls = {"W1": wall}
    session.review = Review(session.store, [proposal], [wall])
    client = MagicMock()
    client.gui = _FakeGui()
    browser = Session(client, reviewer="ana")
    panel = ReviewPanel(browser, "Review", session, "detection", lambda _: None, np.zeros(3))
    panel.refresh()
    yield panel, client, session
    session.close()


@pytest.mark.parametrize("fault", [AsisError("review.sqlite: database is locked by another process"),
                                   OSError(28, "No space left on device")])
def test_a_journal_fault_on_confirm_is_told_as_an_error(review_panel, fault, monkeypatch) -> None:
    panel, client, session = review_panel
    assert panel.selected == "d1"

    @contextmanager
    def failing(*_: object, **__: object) -> Iterator[None]:
        raise fault
        yield

    monkeypatch.setattr(session.store, "transaction", failing)
    client.gui.clicks["Confirm"](None)
    title, body = client.add_notification.call_args.args
    assert title == "Not stored" and client.add_notification.call_args.kwargs["color"] == "red"
    assert ("database is locked" if isinstance(fault, AsisError) else "No space left") in body
    assert session.review.get("d1").status == "proposed"
    monkeypatch.undo()
    client.gui.clicks["Confirm"](None)
    assert session.review.get("d1").status == "confirmed"


def test_a_relabel_to_a_type_outside_the_library_is_refused(review_panel) -> None:
    panel, client, session = review_panel
    panel.kind.value = "<img src=x onerror=alert(1)>"  # what a hand-made websocket message can set
    client.gui.clicks["Relabel"](None)
    assert "not a type of the project's library" in client.add_notification.call_args.args[1]
    assert session.review.get("d1").type == session.types[0]


def test_one_click_relabels_to_the_runner_up(review_panel) -> None:
    from pipeline.models import Alternative

    panel, client, session = review_panel
    button = client.gui.buttons["Relabel as runner-up"]
    assert button.disabled is True, "no alternatives: nothing to relabel to"
    second = session.types[1]
    element = session.review.get("d1")
    session.review = type(session.review)(session.store, [element.model_copy(update={
        "alternatives": [Alternative(type=second, score=0.4)]})], list(session.walls.values()))
    panel.refresh()
    from app.markup import text

    assert button.disabled is False and f"runner-up: {text(second)} (0.40)" in panel.current.content
    client.gui.clicks["Relabel as runner-up"](None)
    assert session.review.get("d1").type == second
    assert session.store.decisions()[-1].action == "relabel"


def test_a_run_refused_as_already_going_leaves_the_failure_to_its_starter() -> None:
    """Browser A starts a run, browser B presses Run meanwhile (refused): the run's failure goes to A."""
    import threading
    from unittest.mock import MagicMock

    from app.panels.pipeline import populate_pipeline

    release = threading.Event()

    def work(_params: DetectParams, _progress: Progress, _wall: str | None) -> str:
        release.wait(10)
        raise RuntimeError("the run broke")

    gui = _FakeGui()
    job = populate_pipeline(gui, work, lambda _client: None)  # type: ignore[arg-type]
    first, second = MagicMock(), MagicMock()
    gui.clicks["Run on all walls"](MagicMock(client=first))
    gui.clicks["Run on all walls"](MagicMock(client=second))
    release.set()
    job.wait(10)
    assert job.state == "failed"
    assert [c.args[0] for c in first.add_notification.call_args_list] == ["Run failed"]
    assert [c.args[0] for c in second.add_notification.call_args_list] == ["Not run"]


def test_odd_library_upload_values_are_told_not_raised(tmp_path) -> None:
    """viser checks no value: a size that is not two numbers or a name that is not text becomes a red
    notification to the browser, never an exception in the callback."""
    from unittest.mock import MagicMock

    from app.panels.project import ProjectPanel
    from app.project_session import ProjectSession

    project = tiny_project(tmp_path)
    session = ProjectSession(project)
    try:
        gui = _FakeGui()
        ProjectPanel(gui, project, 100, session.add_scan_upload, lambda _: None,  # type: ignore[arg-type]
                     session.add_library_image)
        uploads = gui.add_upload_button.return_value
        image_upload = uploads.on_upload.call_args_list[1].args[0]
        uploads.value = MagicMock(name="file", content=b"\x89PNG")
        uploads.value.name = "sign.png"
        for name, size, told in ((None, (100.0, 100.0), "object name must be text"),
                                 ("sign", 7, "not a width and a height"),
                                 ("sign", ("a", 5.0), "width (mm): 'a' is not a number")):
            gui.add_text.return_value.value = name
            gui.add_vector2.return_value.value = size
            client = MagicMock()
            image_upload(MagicMock(client=client))
            title, body = client.add_notification.call_args.args
            assert title == "Library object not added" and told in body
            assert client.add_notification.call_args.kwargs["color"] == "red"
        assert project.record.library is None and not (project.folder / "library").exists()
    finally:
        session.close()


def test_a_nudge_or_drag_of_an_element_gone_meanwhile_is_told(review_panel) -> None:
    """Another reviewer deleted the selected element: the 1 cm buttons and the drag handle say so in red."""
    import math
    from unittest.mock import MagicMock

    panel, client, session = review_panel
    session.decide("detection", "ben", "d1", "delete")
    client.gui.clicks["▶ 1 cm"](None)
    title, body = client.add_notification.call_args.args
    assert title == "Not stored" and "no element 'd1'" in body
    session.history("detection", "ben", "undo")
    dragged = client.scene.add_transform_controls.return_value.on_update.call_args.args[0]
    dragged(MagicMock(phase="end", target=MagicMock(position=(math.nan, 0.0, 0.0))))
    title, body = client.add_notification.call_args.args
    assert title == "Not stored" and "not a number" in body
    dragged(MagicMock(phase="end", target=MagicMock(position=(1.5, 0.0, 1.25))))
    assert (session.review.get("d1").u, session.review.get("d1").v) == pytest.approx((1.5, 1.25))


def test_undo_and_redo_are_enabled_only_with_a_step_to_take(review_panel) -> None:
    panel, client, session = review_panel
    undo, redo = client.gui.buttons["Undo"], client.gui.buttons["Redo"]
    assert (undo.disabled, redo.disabled) == (True, True)
    client.gui.clicks["Confirm"](None)
    panel.refresh()
    assert (undo.disabled, redo.disabled) == (False, True)
    client.gui.clicks["Undo"](None)
    panel.refresh()
    assert (undo.disabled, redo.disabled) == (True, False)
    session.decide("detection", "ben", "d1", "reject")
    panel.refresh()
    assert (undo.disabled, redo.disabled) == (True, False), "another reviewer's step is not ana's to undo"


def test_the_place_dropdown_narrows_the_walls_to_a_storey_or_room() -> None:
    from unittest.mock import MagicMock

    from app.panels.workspace import WHOLE_BUILDING, WorkspacePanel

    def face(wall_id: str, storey: str | None, room: str | None) -> dict:
        return {"id": wall_id, "storey": storey, "room": room, "width": 3.0, "height": 2.6}

    walls = {w["id"]: w for w in [face("W1", "S1", "S1-R1"), face("W2", "S1", "S1-R2"), face("W3", "S2", "S2-R1"),
                                   face("W4", "S2", "<b>R</b>")]}
    gui = _FakeGui()
    session = MagicMock()
    session.client.gui = gui
    panel = WorkspacePanel(session, lambda: walls, MagicMock(), np.zeros(3))
    panel.show_walls({"W1": 2})
    assert gui.dropdown_place.options == (WHOLE_BUILDING, "S1", "S1 · S1-R1", "S1 · S1-R2", "S2", "S2 · <b>R</b>",
                                          "S2 · S2-R1")
    assert gui.dropdown_wall.options[1:] == ("W1", "W2", "W3", "W4")
    gui.dropdown_place.value = "S2"
    panel.show_walls({})
    assert gui.dropdown_wall.options[1:] == ("W3", "W4")
    assert "&lt;b&gt;" in panel.table.content and "<b>" not in panel.table.content
    gui.dropdown_place.value = "S1 · S1-R2"
    panel.show_walls({})
    assert gui.dropdown_wall.options[1:] == ("W2",)
    gui.dropdown_place.value = "not offered"  # a forged value from the browser: the whole building
    panel.show_walls({})
    assert gui.dropdown_wall.options[1:] == ("W1", "W2", "W3", "W4")


def test_the_metrics_give_free_standing_and_unknown_figures_when_the_truth_has_them() -> None:
    from app.panels.metrics import objects_markdown
    from pipeline.evaluate import TruthFile
    from pipeline.evaluate_freestanding import evaluate_free_standing
    from pipeline.evaluate_unknowns import evaluate_unknowns
    from pipeline.models import UNKNOWN, Detection, DetectionsFile, OrientedBox

    wall = {"id": "W1", "origin": [0.0, 0.0, 0.0], "u": [1.0, 0.0, 0.0], "v": [0, 0, 1], "normal": [0.0, -1.0, 0.0],
            "width": 4.0, "height": 2.7}
    box = OrientedBox(center=(2.0, -1.0, 0.45), size=(0.5, 0.4, 0.9), yaw_deg=10.0)
    truth = TruthFile(objects=[
        TruthObject(id="f1", type="cabinet", center=box.center, box=box),
        TruthObject(id="f2", type="bin", center=(3.0, -1.0, 0.2),
                    box=OrientedBox(center=(3.0, -1.0, 0.2), size=(0.3, 0.3, 0.4), yaw_deg=0.0)),
        TruthObject(id="u1", type=UNKNOWN, center=(1.0, 0.0, 1.5), wall="W1", size=(0.12, 0.08, 0.04))])
    found = box.model_copy(update={"center": (2.01, -1.0, 0.45), "size": (0.52, 0.4, 0.9), "yaw_deg": 13.0})
    common = {"score": 0.9, "alpha": 0.5, "source": "depth"}
    detections = DetectionsFile(walls=[wall], detections=[
        Detection(id="d1", type="cabinet", wall=None, center=found.center, u=0.0, v=0.0, width=0.52, height=0.9,
                  box=found, **common),
        Detection(id="d2", type="desk", wall=None, center=(0.5, -2.0, 0.4), u=0.0, v=0.0, width=1.2, height=0.8,
                  box=OrientedBox(center=(0.5, -2.0, 0.4), size=(1.2, 0.6, 0.8), yaw_deg=0.0), **common),
        Detection(id="d3", type=UNKNOWN, wall="W1", center=(1.0, 0.0, 1.5), u=1.0, v=1.5, width=0.124, height=0.08,
                  depth=0.04, **common)])
    shown = objects_markdown(evaluate_free_standing(detections, truth), evaluate_unknowns(detections, truth))
    assert "Free-standing objects: recall **0.50** (1 of 2), FP 1" in shown
    assert "centre 1.0 cm, size 2.0 cm, yaw 3.0 °; within 3 cm / 5°: 100%" in shown
    assert "Unknown objects: recall **1.00** (1 of 1), median box error 4.0 mm" in shown
    assert objects_markdown(None, None) == "", "nothing shown when the truth has neither kind"


def test_evidence_whose_wall_image_cannot_be_read_keeps_the_scores_and_says_why() -> None:
    from app.panels.evidence import EvidencePanel
    from tests.app.conftest import detection

    why = "wall cache unreadable: W1_rgb.png unreadable <b>(cut short)</b>"

    def unreadable(_: str):
        raise AsisError(why)

    gui = _FakeGui()
    panel = EvidencePanel(gui, unreadable)  # type: ignore[arg-type]
    panel.show(detection("d1", "W1"))
    content = panel.scores.content
    assert "ρ_D" in content and content.endswith(f"*evidence not shown*: {text(why)}")
    assert "<b>" not in content and panel.sheet.visible is False


def test_a_wall_whose_image_cannot_be_read_opens_untextured_and_the_reviewer_is_told() -> None:
    from unittest.mock import MagicMock

    from app.panels.view import Building, ViewPanel
    from app.session import Session

    def unreadable(_: str) -> np.ndarray:
        raise AsisError("wall cache unreadable: W1_rgb.png unreadable")

    wall = {"id": "W1", "origin": [0, 0, 0], "u": [1, 0, 0], "v": [0, 0, 1], "normal": [0, -1, 0], "width": 4.0,
            "height": 2.5, "openings": []}
    building = Building(scans=list, walls=lambda: {"W1": wall}, texture=unreadable, faces=lambda _: [],
                        place_walls=lambda _: {"W1": wall}, finishes=lambda _: None, correct_finish=MagicMock(),
                        floors=list, correct_floor=MagicMock(), low=np.zeros(3), high=np.full(3, 3.0),
                        overview_camera=(np.full(3, 5.0), np.zeros(3)))
    client = MagicMock()
    panel = ViewPanel(Session(client, reviewer="ana"), building, np.zeros(3), np.zeros(3))
    panel.open_wall("W1")
    assert panel.view.mode == "wall" and panel.view.wall is wall
    client.add_notification.assert_called_once_with("Wall image not read", "wall cache unreadable: W1_rgb.png "
                                                    "unreadable", color="red", auto_close_seconds=4.0)
    assert not [c for c in client.scene.add_image.call_args_list if c.args[0].startswith("/wallview/tiles/")]


def test_places_read_their_numbers_as_numbers() -> None:
    from app.panels.workspace import places

    rooms = [("B10-S1", "B10-S1-R1"), ("B2-S1", "B2-S1-R10"), ("B2-S1", "B2-S1-R2")]
    walls = {f"W{k}": {"storey": storey, "room": room} for k, (storey, room) in enumerate(rooms)}
    assert places(walls) == ("B2-S1", "B2-S1 · B2-S1-R2", "B2-S1 · B2-S1-R10", "B10-S1", "B10-S1 · B10-S1-R1")


def test_the_plan_of_a_survey_of_several_buildings_shows_each_one_s_ground_floor() -> None:
    from types import SimpleNamespace

    from app.server import App

    def face(wall_id: str, building: str | None, storey: str, z: float) -> dict:
        return {"id": wall_id, "building": building, "storey": storey, "origin": [0.0, 0.0, z], "u": [1.0, 0.0, 0.0],
                "normal": [0.0, 1.0, 0.0], "width": 3.0, "height": 2.6}

    walls = [face("W1", "B1", "B1-S1", 0.0), face("W2", "B1", "B1-S2", 3.0), face("W3", "B2", "B2-S1", 0.3),
             face("W4", "B2", "B2-S2", 3.3)]
    app = SimpleNamespace(_place_walls=lambda _: {w["id"]: w for w in walls},
                          session=SimpleNamespace(elements=list))
    assert [f.wall for f in App._plan_faces(app, None)] == ["W1", "W3"]  # type: ignore[arg-type]
    one = [{**w, "building": None, "storey": w["storey"][3:]} for w in walls[:2]]
    app._place_walls = lambda _: {w["id"]: w for w in one}
    assert [f.wall for f in App._plan_faces(app, None)] == ["W1"]  # type: ignore[arg-type]
