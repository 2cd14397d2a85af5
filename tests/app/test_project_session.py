"""The project session without a server: what a browser can do to a project, checked value by value."""

from __future__ import annotations

import json
import math
import os
import shutil
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from app.project_session import ProjectSession, check_reviewer, detect_params
from pipeline.errors import AsisError, Cancelled
from pipeline.finishes.classes import FLOOR_FINISHES, material_name
from pipeline.models import UNKNOWN, DetectParams
from pipeline.progress import Progress
from pipeline.project import Project, open_project
from tests.app.conftest import tiny_project


@pytest.fixture(scope="module")
def ran_example(example_copy: Project) -> Project:
    """The example after one run (walls cached, detections.json written): each test copies it."""
    session = ProjectSession(example_copy)
    session.run_pipeline(DetectParams(), Progress())
    session.close()
    return example_copy


def _light_copy(source: Path, target: Path) -> Project:
    """A copy of a project with its scans and caches hard-linked (asis replaces those files whole, never
    writes into them) and everything else copied: a test's decisions and files stay its own."""
    def copy(src: str, dst: str) -> None:
        if Path(src).relative_to(source).parts[0] in ("scans", "cache"):
            os.link(src, dst)
        else:
            shutil.copy2(src, dst)

    shutil.copytree(source, target, copy_function=copy, symlinks=True)
    return open_project(target)


@pytest.fixture
def session(ran_example: Project, tmp_path: Path) -> Iterator[ProjectSession]:
    """A session on this test's own copy of the example after a run: no test sees another's decisions."""
    session = ProjectSession(_light_copy(ran_example.folder, tmp_path / "corridor"))
    yield session
    session.close()


def test_export_builds_confirmed_elements(session: ProjectSession) -> None:
    top = session.elements()[0]
    session.decide("detection", "exporter", top.id, "confirm")
    name, content = session.export("json")
    confirmed = json.loads(content)["detections"]
    assert name.endswith("-confirmed.json") and all(d["status"] == "confirmed" for d in confirmed)
    assert top.id in {d["id"] for d in confirmed}
    assert json.loads(content)["floors"] == [f.model_dump(mode="json") for f in session.floors]
    name, content = session.export("ifc")
    assert name.endswith(".ifc") and b"IFC4" in content[:400]
    assert content.count(b".FLOORING.") == sum(len(f.regions) for f in session.floors)


def test_a_whole_run_classifies_the_floor_and_keeps_it(session: ProjectSession) -> None:
    """The app's run images the corridor's floor as `asis detect` does; the plan draws it; a run on one wall
    keeps it."""
    assert [f.storey for f in session.floors] == ["S1"]
    ((record, finish_map),) = session.floor_maps()
    assert finish_map.palette == FLOOR_FINISHES and finish_map.labels.any()
    vinyl = sum(r.area_m2 for r in finish_map.regions if r.finish == "vinyl")
    assert vinyl > 0.8 * sum(r.area_m2 for r in finish_map.regions), "the corridor's floor is vinyl"
    assert sum(r.area_m2 for r in record.regions) == pytest.approx(
        sum(r.area_m2 for r in finish_map.regions), rel=1e-6)
    session.run_pipeline(DetectParams(), Progress(), "W1")
    assert [f.storey for f in session.floors] == ["S1"], "a run on one wall leaves the floor as it was"
    on_disk = json.loads((session.project.folder / "detections.json").read_text())
    assert [f["storey"] for f in on_disk["floors"]] == ["S1"]


def test_metrics_follow_decisions(session: ProjectSession) -> None:
    before = session.evaluation().counts()
    true_positive = next(p.detection for p in session.evaluation().pairs if p.detection.status != "rejected")
    session.decide("detection", "metrics", true_positive.id, "reject")
    after = session.evaluation().counts()
    assert after["tp"] == before["tp"] - 1 and after["fn"] == before["fn"] + 1
    session.history("detection", "metrics", "undo")
    assert session.evaluation().counts()["tp"] == before["tp"]


def test_run_on_one_wall_keeps_the_other_walls(session: ProjectSession) -> None:
    others = {d.id for d in session.elements() if d.wall != "W1"}
    summary = session.run_pipeline(DetectParams(), Progress(), "W1")
    assert "proposals on 1 walls" in summary
    assert others <= {d.id for d in session.elements()}
    with pytest.raises(AsisError, match="no wall 'W99'"):
        session.run_pipeline(DetectParams(), Progress(), "W99")


def test_ground_truth_is_edited_saved_and_drives_the_metrics(session: ProjectSession, small_example) -> None:
    shared_truth = (small_example.folder / "truth.json").read_bytes()
    top = next(e for e in session.elements() if e.type != UNKNOWN)  # unknowns are evaluated on their own
    session.decide("detection", "truth-editor", top.id, "confirm")
    before = session.evaluation().counts()
    truth = session.elements("truth")
    assert len(truth) > 0, "truth.json of the project is loaded as elements"
    matched = next(p.truth.id for p in session.evaluation().pairs if p.detection.id == top.id)
    element = next(e for e in truth if e.id == matched)
    session.move("truth", "truth-editor", matched, element.u + 0.2, element.v)  # misplaced by 20 cm
    after = session.evaluation().counts()
    assert (after["tp"], after["fp"], after["fn"]) == (before["tp"] - 1, before["fp"] + 1, before["fn"] + 1)
    assert session.save_truth().startswith("truth.json")
    written = json.loads((session.project.folder / "truth.json").read_text())
    moved = next(o for o in written["objects"] if o["id"] == matched)
    assert np.linalg.norm(np.subtract(moved["center"], element.center)) == pytest.approx(0.2, abs=1e-3)
    assert (small_example.folder / "truth.json").read_bytes() == shared_truth, "the shared example is untouched"
    session.history("truth", "truth-editor", "undo")
    assert session.evaluation().counts()["tp"] == before["tp"]
    with pytest.raises(AsisError, match="outside the project folder"):
        session.open_truth_path("truth-editor", "../../etc/passwd")
    message = session.open_truth_path("truth-editor", "truth.json")
    assert f"{len(written['objects'])} truth objects" in message


def test_a_wall_crop_holds_its_points_at_full_resolution(session: ProjectSession) -> None:
    crop = session.crop("W1")
    assert crop.available > 60_000 and len(crop.xyz) == min(crop.available, 1_500_000)
    with pytest.raises(AsisError, match="no wall"):
        session.crop("W1' or 1=1")


def test_browser_values_are_checked_before_anything_is_stored(session: ProjectSession) -> None:
    """viser checks no value a browser sends: a dropdown's options and a number's range bind only the page."""
    element = session.elements()[0]
    decisions = len(session.store.decisions())
    payload = '<img src=x onerror="window.__xss=1">'
    refused = [
        (lambda: session.relabel("detection", "r", element.id, payload), "not a type of the project's library"),
        (lambda: session.add("truth", "r", payload, "W1", 0.5, 0.5), "not a type"),
        (lambda: session.add("truth", "r", session.types[0], "W9", 0.5, 0.5), "no wall 'W9'"),
        (lambda: session.move("detection", "r", element.id, math.nan, 0.5), "not a number"),
        (lambda: session.move("detection", "r", element.id, 0.5, 1e9), "outside"),
        (lambda: session.resize("detection", "r", element.id, math.inf, 0.1), "not a number"),
        (lambda: session.resize("detection", "r", element.id, 0.0, 0.1), "outside"),
        (lambda: session.resize("detection", "r", element.id, "0.1", 0.1), "not a number"),
        (lambda: session.decide("detection", "x" * 65, element.id, "confirm"), "at most 64"),
        (lambda: session.decide("detection", "  ", element.id, "confirm"), "name is needed"),
        (lambda: session.decide("detection", "r\x1b[2J", element.id, "confirm"), "printable"),
        (lambda: session.decide("detection", "r", "no-such-element", "confirm"), "no element"),
    ]
    for action, message in refused:
        with pytest.raises(AsisError, match=message):
            action()
    assert len(session.store.decisions()) == decisions, "a refused value writes nothing"
    kind = session.types[-1]
    session.relabel("detection", "r", element.id, kind)
    assert next(d for d in session.elements() if d.id == element.id).type == kind
    session.history("detection", "r", "undo")


def test_pipeline_numbers_are_checked() -> None:
    assert detect_params(0.05, 0.55, 0.6) == DetectParams(canny_stop=0.05, min_rho_depth=0.55, min_rho_colour=0.6)
    for values, message in (((math.nan, 0.5, 0.5), "Canny stop: nan is not a number"),
                            ((0.05, 2.0, 0.5), "min ρ_D: 2 is outside 0…1"),
                            ((0.05, 0.5, None), "min ρ_C: None is not a number")):
        with pytest.raises(AsisError, match=message):
            detect_params(*values)
    assert check_reviewer("  Ana  ") == "Ana"


def test_a_failed_scan_upload_leaves_nothing_behind(tmp_path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Whatever stops the reading (here a reader's own exception, not an AsisError), the uploaded file is
    removed, so the same upload can be retried."""
    from app import project_session
    from pipeline.io.ply import write_ply
    from pipeline.project import create_project

    rng = np.random.default_rng(0)
    for name in ("first.ply", "extra.ply"):
        write_ply(tmp_path / name, rng.uniform(0, 2, (500, 3)).astype(np.float32),
                  rng.integers(0, 255, (500, 3)).astype(np.uint8))
    project, _ = create_project(tmp_path / "project", [tmp_path / "first.ply"])
    session = ProjectSession(project)
    try:
        content = (tmp_path / "extra.ply").read_bytes()
        real_add_scans = project_session.add_scans

        def crashing(*_: object, **__: object) -> None:
            raise RuntimeError("cv2.error: a reader's own failure")

        monkeypatch.setattr(project_session, "add_scans", crashing)
        with pytest.raises(RuntimeError):
            session.add_scan_upload("extra.ply", content)
        assert sorted(p.name for p in (project.folder / "uploads").iterdir()) == []
        monkeypatch.setattr(project_session, "add_scans", real_add_scans)
        with pytest.raises(AsisError, match="broken.ply"):
            session.add_scan_upload("broken.ply", b"ply\nformat binary_little_endian 1.0\nelement vertex 10\n")
        assert not (project.folder / "uploads" / "broken.ply").exists()
        added = session.add_scan_upload("extra.ply", content)
        assert [s.n_points for s in added] == [500] and len(session.scans) == 2
        assert [s.name for s in project.record.scans] == ["first.ply", "extra.ply"]
    finally:
        session.close()


def test_a_sign_image_becomes_a_library_object_of_a_copied_library(tmp_path) -> None:
    import cv2

    from pipeline.library import load_library
    from pipeline.project import open_project

    project = tiny_project(tmp_path, scan="first.ply", points=500)
    session = ProjectSession(project)
    try:
        sign = cv2.imencode(".png", np.full((40, 60, 3), (0, 140, 0), np.uint8))[1].tobytes()
        with pytest.raises(AsisError, match="object name"):
            session.add_library_image("../evil", (150.0, 100.0), "sign.png", sign)
        with pytest.raises(AsisError, match="width \\(mm\\): nan is not a number"):
            session.add_library_image("first_aid", (math.nan, 100.0), "sign.png", sign)
        with pytest.raises(AsisError, match="not a readable"):
            session.add_library_image("first_aid", (150.0, 100.0), "sign.png", b"not a png")
        assert not (project.folder / "uploads" / "sign.png").exists(), "a refused image is removed"
        assert open_project(project.folder).record.library is None, "a refused image switches no library"
        assert not [p.name for p in project.folder.iterdir() if "library" in p.name], "no copy is left"
        message = session.add_library_image("first_aid", (150.0, 100.0), "sign.png", sign)
        assert message.startswith("first_aid: 150 × 100 mm") and "first_aid" in session.types
        assert session.sizes["first_aid"] == (0.15, 0.1)
        assert open_project(project.folder).record.library == "library"
        assert "first_aid" in load_library(project.folder / "library").names
        assert "first_aid" not in load_library(None).names, "the bundled library is never written"
        assert list((project.folder / "uploads").iterdir()) == [], "the library keeps its own copy"
    finally:
        session.close()


def test_a_library_folder_the_project_does_not_use_is_never_overwritten(tmp_path: Path) -> None:
    import cv2

    project = tiny_project(tmp_path, scan="first.ply", points=500)
    unrelated = project.folder / "library"
    unrelated.mkdir()
    (unrelated / "library.json").write_text('{"objects": []}\n')
    sign = cv2.imencode(".png", np.full((40, 60, 3), (0, 140, 0), np.uint8))[1].tobytes()
    session = ProjectSession(project)
    try:
        with pytest.raises(AsisError, match="exists but the project does not use it"):
            session.add_library_image("first_aid", (150.0, 100.0), "sign.png", sign)
        assert (unrelated / "library.json").read_text() == '{"objects": []}\n'
        assert sorted(p.name for p in unrelated.iterdir()) == ["library.json"]
        assert open_project(project.folder).record.library is None
    finally:
        session.close()


def _write_scan(path: Path, points: int) -> None:
    from pipeline.io.ply import write_ply

    rng = np.random.default_rng(points)
    write_ply(path, rng.uniform(0, 2, (points, 3)).astype(np.float32),
              rng.integers(0, 255, (points, 3)).astype(np.uint8))


def _at_once(*work: object) -> list[BaseException]:
    """Run the callables on two threads at the same time (as viser's callback pool does); their errors."""
    errors: list[BaseException] = []

    def guarded(action) -> None:  # type: ignore[no-untyped-def]
        try:
            action()
        except BaseException as error:
            errors.append(error)

    threads = [threading.Thread(target=guarded, args=(action,)) for action in work]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(30)
    return errors


def test_two_scan_uploads_at_once_keep_both_scans(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Both uploads would take scan number 1 and the later project.json would drop the other's record."""
    import pipeline.project as project_module

    project = tiny_project(tmp_path, scan="first.ply", points=500)
    for name, points in (("b.ply", 300), ("c.ply", 400)):
        _write_scan(tmp_path / name, points)
    real_read = project_module.read_scans

    def slow_read(*args: object, **kwargs: object):  # type: ignore[no-untyped-def]
        scans = real_read(*args, **kwargs)  # type: ignore[arg-type]
        time.sleep(0.3)  # both uploads are read before either is recorded, unless they are serialised
        return scans

    monkeypatch.setattr(project_module, "read_scans", slow_read)
    session = ProjectSession(project)
    try:
        errors = _at_once(*(lambda n=n: session.add_scan_upload(n, (tmp_path / n).read_bytes())
                            for n in ("b.ply", "c.ply")))
        assert errors == []
        reopened = open_project(project.folder)
        assert sorted(s.name for s in reopened.record.scans) == ["b.ply", "c.ply", "first.ply"]
        assert sorted(s.n_points for s in reopened.load_scans()) == [300, 400, 500]
    finally:
        session.close()


def test_two_library_images_at_once_keep_both(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """library.json is read, extended and written: two uploads at once must not lose one entry."""
    import cv2

    import pipeline.library as library_module
    from pipeline.library import load_library

    project = tiny_project(tmp_path, scan="first.ply", points=500)
    real_decode = library_module._decode_front

    def slow_decode(*args: object) -> np.ndarray:
        decoded = real_decode(*args)  # type: ignore[arg-type]
        time.sleep(0.3)
        return decoded

    monkeypatch.setattr(library_module, "_decode_front", slow_decode)
    sign = cv2.imencode(".png", np.full((40, 60, 3), (0, 140, 0), np.uint8))[1].tobytes()
    session = ProjectSession(project)
    try:
        errors = _at_once(*(lambda n=n: session.add_library_image(n, (150.0, 100.0), f"{n}.png", sign)
                            for n in ("sign_a", "sign_b")))
        assert errors == []
        names = load_library(project.folder / "library").names
        assert {"sign_a", "sign_b"} <= set(names) and {"sign_a", "sign_b"} <= set(session.types)
    finally:
        session.close()


def _fake_run(monkeypatch: pytest.MonkeyPatch, walls: list[dict]) -> None:
    """`run_pipeline` finds `walls` and proposes nothing (the walls are what a test looks at)."""
    from types import SimpleNamespace

    from app import project_session
    from pipeline import stages
    from pipeline.finishes.floors import FloorRun
    from pipeline.models import DetectionsFile

    records = [SimpleNamespace(id=w["id"], contract=lambda w=w: w) for w in walls]
    run = SimpleNamespace(detections=[], walls=records, finishes={}, stage_seconds={}, warnings=[],
                          document=lambda *_: DetectionsFile(walls=walls, detections=[]))
    monkeypatch.setattr(project_session, "project_walls",
                        lambda *_, **__: (SimpleNamespace(records=lambda: records, keep=lambda _: None), None))
    monkeypatch.setattr(stages, "detect", lambda *_, **__: run)
    monkeypatch.setattr(project_session.floor_finishes, "project_floors", lambda *_, **__: FloorRun())


def test_a_run_on_new_walls_moves_both_reviews_onto_them(tmp_path: Path, monkeypatch: pytest.MonkeyPatch
                                                         ) -> None:
    """After a run whose walls differ (a new scan changed the cache key), moves and adds use the new frames
    and wall ids, and the ground truth is put on the new walls, in the detections' review and the truth's."""
    from pipeline.evaluate import TruthFile, TruthObject

    project = tiny_project(tmp_path, scan="first.ply", points=500)
    first = {"id": "W1", "origin": [0.0, 0.0, 0.0], "u": [1.0, 0.0, 0.0], "v": [0.0, 0.0, 1.0],
             "normal": [0.0, -1.0, 0.0], "width": 4.0, "height": 2.5}
    second = first | {"id": "W2", "origin": [10.0, 0.0, 0.0]}
    session = ProjectSession(project)
    try:
        kind = session.types[0]
        truth = TruthFile(objects=[TruthObject(id="t1", type=kind, center=(11.0, 0.0, 1.0))])
        (project.folder / "truth.json").write_text(truth.model_dump_json())
        session.truth_at_start = truth
        _fake_run(monkeypatch, [first])
        session.run_pipeline(DetectParams(), Progress())
        added = session.add("detection", "ana", kind, "W1", 1.0, 1.0)
        assert [e.wall for e in session.elements("truth")] == ["W1"]
        _fake_run(monkeypatch, [second])
        session.run_pipeline(DetectParams(), Progress())
        assert [e.wall for e in session.elements("truth")] == ["W2"], "the truth is on the new walls"
        moved = session.move("truth", "ana", "t1", 0.5, 1.0)
        assert moved.after is not None and moved.after["center"] == pytest.approx([10.5, 0.0, 1.0])
        new = session.add("detection", "ana", kind, "W2", 0.5, 0.5)
        assert session.review is not None and session.review.get(new.element).center == pytest.approx(
            (10.5, 0.0, 0.5))
        assert added.element in {d.id for d in session.elements()}, "a decided element survives the run"
    finally:
        session.close()


def test_a_run_tells_the_floors_progress_through_the_runs_own(tmp_path: Path, monkeypatch: pytest.MonkeyPatch
                                                              ) -> None:
    """The Pipeline panel's bar follows the floors stage (`detect_floors` tells it per storey) and its Cancel
    stops it: the floors are given the run's `Progress`."""
    from app import project_session
    from pipeline.finishes.floors import FloorRun

    wall = {"id": "W1", "origin": [0.0, 0.0, 0.0], "u": [1.0, 0.0, 0.0], "v": [0.0, 0.0, 1.0],
            "normal": [0.0, -1.0, 0.0], "width": 4.0, "height": 2.5}
    told: list[tuple[str, float]] = []
    progress = Progress(lambda *update: told.append(update))

    def floors(*_, **kwargs) -> FloorRun:
        kwargs["progress"].update("floor finishes: imaging S1", 0.0)
        return FloorRun()

    session = ProjectSession(tiny_project(tmp_path, points=500))
    try:
        _fake_run(monkeypatch, [wall])
        monkeypatch.setattr(project_session.floor_finishes, "project_floors", floors)
        session.run_pipeline(DetectParams(), progress)
        assert ("floor finishes: imaging S1", 0.0) in told
        progress.cancel()
        with pytest.raises(Cancelled):
            session.run_pipeline(DetectParams(), progress)
    finally:
        session.close()


def test_a_project_name_cannot_lead_an_export_out_of_its_folder(session: ProjectSession) -> None:
    from app.project_session import download_stem

    top = session.elements()[0]
    session.decide("detection", "exporter", top.id, "confirm")
    escape = f"asis-escape-{os.getpid()}"
    session.project.record = session.project.record.model_copy(update={"name": f"../../{escape}"})
    name, content = session.export("ifc")
    assert name == f"{escape}-confirmed.ifc" and b"IFC4" in content[:400]
    assert not Path(f"/{escape}-confirmed.ifc").exists() and not Path(f"/tmp/{escape}-confirmed.ifc").exists()
    assert download_stem("Büro 3/4 <b>") == "B_ro_3_4_b" and download_stem("../..") == "project"


def test_a_truth_file_is_refused_by_its_size_before_it_is_read(session: ProjectSession,
                                                                monkeypatch: pytest.MonkeyPatch) -> None:
    big = session.project.folder / "big_truth.json"
    with big.open("wb") as file:
        file.truncate(21 * 2**20)  # sparse: 21 MB declared, nothing on the disk

    def read_bytes(self: Path) -> bytes:
        raise AssertionError(f"{self} read before its size was checked")

    monkeypatch.setattr(Path, "read_bytes", read_bytes)
    with pytest.raises(AsisError, match="21 MB is more than the 20 MB"):
        session.open_truth_path("ana", "big_truth.json")
    with pytest.raises(AsisError, match="must be given as a path"):
        session.open_truth_path("ana", ["truth.json"])


def _review_one_wall(session: ProjectSession) -> tuple[str, int]:
    """Decide every detection of the wall with the most, as a reviewer who knows the truth: confirm, relabel
    to the truth's type, or reject; (the wall, how many decided). Unknown objects are left alone: they teach
    the library's types nothing."""
    truth = session.truth_document()
    assert truth is not None
    truth = truth.model_copy(update={"objects": [o for o in truth.objects if o.type != UNKNOWN]})
    elements = [d for d in session.elements() if d.type != UNKNOWN]
    walls = sorted({d.wall for d in elements if d.wall is not None})  # free-standing objects hang on none
    wall = max(walls, key=lambda w: sum(d.wall == w for d in elements))
    for element in [d for d in elements if d.wall == wall]:
        distances = [float(np.linalg.norm(np.subtract(o.center, element.center))) for o in truth.objects]
        nearest = truth.objects[int(np.argmin(distances))]
        if min(distances) > 0.05:
            session.decide("detection", "ann", element.id, "reject")
        elif nearest.type != element.type:
            session.relabel("detection", "ann", element.id, nearest.type)
        else:
            session.decide("detection", "ann", element.id, "confirm")
    return wall, sum(d.wall == wall for d in elements)


def test_learning_from_reviews_keeps_the_decisions_and_rescores_the_open_proposals(
        session: ProjectSession, monkeypatch: pytest.MonkeyPatch) -> None:
    from app import project_session
    from pipeline.classify.learned import LEARNED_FILE, project_classifier
    from pipeline.library import load_library

    wall, decided = _review_one_wall(session)
    kept = {d.id: (d.status, d.type) for d in session.elements() if d.status != "proposed"}
    floors = session.floors
    monkeypatch.setattr(project_session.floor_finishes, "project_floors",
                        lambda *_, **__: pytest.fail("re-scoring classified the floors again"))
    message = session.learn_from_reviews(Progress())
    assert session.floors == floors and floors, "the floors stay as the run classified them"
    assert message.startswith(f"learned from {decided} reviewed detections (")
    assert (session.project.folder / LEARNED_FILE).is_file()
    after = {d.id: d for d in session.elements()}
    assert all((after[i].status, after[i].type) == was for i, was in kept.items())  # decisions survive
    assert any(d.status == "proposed" and d.wall != wall for d in after.values())
    classifier, notes = project_classifier(session.project.folder, load_library(session.project.library_folder),
                                           0.005)
    assert notes == [] and classifier.reviewed == decided


def test_too_few_reviews_say_so_and_keep_the_library_trained_classifier(session: ProjectSession) -> None:
    from pipeline.classify.learned import LEARNED_FILE

    for element in [e for e in session.elements() if e.type != UNKNOWN][:2]:
        session.decide("detection", "ann", element.id, "confirm")
    unknown = next(e for e in session.elements() if e.type == UNKNOWN)
    session.decide("detection", "ann", unknown.id, "confirm")  # teaches the library's types nothing
    before = [(d.id, d.score) for d in session.elements()]
    message = session.learn_from_reviews(Progress())
    assert message == ("only 2 reviewed detections to learn from (at least 5 are needed): kept the "
                       "library-trained classifier")
    assert not (session.project.folder / LEARNED_FILE).exists()
    assert [(d.id, d.score) for d in session.elements()] == before


def _covering_finishes(path: Path) -> dict[str, tuple[str, bool]]:
    """Covering name → (finish, reviewed) from the ASIS_Finish psets of an exported IFC."""
    import ifcopenshell
    import ifcopenshell.util.element

    model = ifcopenshell.open(str(path))
    out = {}
    for covering in model.by_type("IfcCovering"):
        pset = ifcopenshell.util.element.get_pset(covering, "ASIS_Finish")
        out[covering.Name] = (pset["Finish"], pset["Reviewed"])
    return out


def test_a_finish_correction_is_stored_at_once_shown_and_exported(session: ProjectSession, tmp_path: Path) -> None:
    from app.cli import main

    wall_id, finish_map = next((w, m) for w in session.walls if (m := session.finish_map(w)) is not None)
    wall = session.walls[wall_id]
    largest = max(finish_map.record(wall["width"], wall["height"]).regions, key=lambda r: r.area_m2)
    u0, v0, u1, v1 = largest.rects[0]
    u, v = (u0 + u1) / 2, (v0 + v1) / 2
    finish = "wood" if largest.finish != "wood" else "tiles"
    for bad in ((wall_id, u, v, "marble"), (wall_id, math.nan, v, finish), ("W99", u, v, finish),
                (wall_id, u, wall["height"] + 1, finish), (wall_id, "1", v, finish)):
        with pytest.raises(AsisError):
            session.correct_finish("fiona", *bad)
    assert session.store.finish_corrections() == [], "nothing refused is stored"

    region = session.correct_finish("fiona", wall_id, u, v, finish)
    assert (region.id, region.finish, region.reviewed, region.confidence) == (largest.id, finish, True, 1.0)
    reopened = ProjectSession(open_project(session.project.folder))  # stored the moment it was made
    try:
        assert reopened.finish_map(wall_id).region(largest.id).finish == finish
        others = {r.id: r.finish for r in finish_map.regions if r.id != largest.id}
        assert {r.id: r.finish for r in reopened.finish_map(wall_id).regions if r.id != largest.id} == others
    finally:
        reopened.close()

    assert main(["review", "export", str(session.project.folder), "--out", str(tmp_path / "reviewed.json")]) == 0
    for exported in (json.loads(session.export("json")[1]), json.loads((tmp_path / "reviewed.json").read_text())):
        by_wall = {f["wall"]: f for f in exported["finishes"]}
        assert next(r for r in by_wall[wall_id]["regions"] if r["id"] == largest.id)["finish"] == finish
    (tmp_path / "app.ifc").write_bytes(session.export("ifc")[1])
    assert main(["export", str(session.project.folder), "--ifc", str(tmp_path / "cli.ifc")]) == 0
    for path in (tmp_path / "app.ifc", tmp_path / "cli.ifc"):
        reviewed = [v for v in _covering_finishes(path).values() if v[1]]
        assert reviewed == [(finish, True)], f"{path.name}: the corrected region's covering alone is reviewed"


def test_a_floor_finish_correction_is_stored_at_once_shown_and_exported(session: ProjectSession,
                                                                        tmp_path: Path) -> None:
    """A reviewer's "this floor region is X" at a world point of a storey: refused for any value a browser may
    send wrong, else stored at once, reapplied on reopen, drawn in the plan's floor map, carried into the JSON,
    IFC and USD exports of the app and of `asis export` / `asis review export`."""
    from app.cli import main

    ((record, floor_map),) = session.floor_maps()
    largest = max(record.regions, key=lambda r: r.area_m2)
    x0, y0, x1, y1 = max(largest.rects, key=lambda r: (r[2] - r[0]) * (r[3] - r[1]))
    x, y = record.origin[0] + (x0 + x1) / 2, record.origin[1] + (y0 + y1) / 2  # world metres
    finish = next(f for f in FLOOR_FINISHES if f != largest.finish)
    far_x = record.origin[0] + floor_map.labels.shape[1] * floor_map.cell_size_m + 1
    unseen = np.argwhere(floor_map.labels == 0)
    for bad, message in (
            (("S1", x, y, "wood"), "'wood' is not one of floor_tiles"),  # a wall finish
            (("S1", x, y, "<b>marble</b>"), "not one of"),
            (("S1", x, y, ["carpet"]), "not one of"),
            (("S9", x, y, finish), "no floor finishes on storey 'S9'"),
            ((None, x, y, finish), "no floor finishes on storey"),
            (("S1", math.nan, y, finish), "x: nan is not a number"),
            (("S1", far_x, y, finish), "x: .* is outside"),
            (("S1", x, "1", finish), "y: '1' is not a number"),
            (("S1", x, True, finish), "is not a number")):
        with pytest.raises(AsisError, match=message):
            session.correct_floor("fiona", *bad)
    if len(unseen):  # a cell the scans did not see: no region there to set
        row, col = unseen[len(unseen) // 2]
        ux = record.origin[0] + (col + 0.5) * floor_map.cell_size_m
        uy = record.origin[1] + floor_map.top_m - (row + 0.5) * floor_map.cell_size_m
        with pytest.raises(AsisError, match="no floor finish region at"):
            session.correct_floor("fiona", "S1", ux, uy, finish)
    with pytest.raises(AsisError, match="reviewer"):
        session.correct_floor("  ", "S1", x, y, finish)
    assert session.store.floor_corrections() == [], "nothing refused is stored"

    region = session.correct_floor("fiona", "S1", x, y, finish)
    assert (region.id, region.finish, region.reviewed, region.confidence) == (largest.id, finish, True, 1.0)
    ((shown_record, shown_map),) = session.floor_maps()  # what the plan draws
    assert shown_map.region(largest.id).finish == finish
    assert next(r for r in shown_record.regions if r.id == largest.id).finish == finish
    others = {r.id: r.finish for r in floor_map.regions if r.id != largest.id}
    assert {r.id: r.finish for r in shown_map.regions if r.id != largest.id} == others, "the other regions stay"
    assert session.floors[0].regions == record.regions, "the run's floors stay as classified (the journal corrects)"
    reopened = ProjectSession(open_project(session.project.folder))  # stored the moment it was made
    try:
        ((_, again),) = reopened.floor_maps()
        assert again.region(largest.id).finish == finish
    finally:
        reopened.close()

    assert main(["review", "export", str(session.project.folder), "--out", str(tmp_path / "reviewed.json")]) == 0
    for exported in (json.loads(session.export("json")[1]), json.loads((tmp_path / "reviewed.json").read_text())):
        (floor,) = exported["floors"]
        corrected = next(r for r in floor["regions"] if r["id"] == largest.id)
        assert (corrected["finish"], corrected["reviewed"]) == (finish, True)
        assert sum(r["reviewed"] for r in floor["regions"]) == 1
    (tmp_path / "app.ifc").write_bytes(session.export("ifc")[1])
    assert main(["export", str(session.project.folder), "--ifc", str(tmp_path / "cli.ifc")]) == 0
    for path in (tmp_path / "app.ifc", tmp_path / "cli.ifc"):
        materials = _floor_covering_materials(path)
        assert materials[largest.id] == (material_name(finish), finish, True), f"{path.name}: the corrected covering"
        assert all(not reviewed for rid, (_, _, reviewed) in materials.items() if rid != largest.id)
    usd = tmp_path / "app.usdz"
    usd.write_bytes(session.export("usd")[1])
    assert f"/World/Floors/S1/{finish}_{largest.id}" in _usd_prims(usd)


def _floor_covering_materials(path: Path) -> dict[int, tuple[str, str, bool]]:
    """Region id → (IfcMaterial name, pset finish, reviewed) of the FLOORING coverings of an exported IFC."""
    import ifcopenshell
    import ifcopenshell.util.element

    model = ifcopenshell.open(str(path))
    out = {}
    for covering in model.by_type("IfcCovering"):
        if covering.PredefinedType != "FLOORING":
            continue
        pset = ifcopenshell.util.element.get_pset(covering, "ASIS_Finish")
        material = ifcopenshell.util.element.get_material(covering)
        out[pset["RegionId"]] = (material.Name, pset["Finish"], pset["Reviewed"])
    return out


def _usd_prims(path: Path) -> set[str]:
    from pxr import Usd

    stage = Usd.Stage.Open(str(path))  # kept while its prims are walked
    return {str(prim.GetPath()) for prim in stage.Traverse()}


def test_an_unknown_object_becomes_a_library_object_in_one_click(session: ProjectSession) -> None:
    from app.review import ReviewError
    from pipeline.library import load_library

    unknowns = [d for d in session.elements() if d.type == UNKNOWN]
    assert unknowns, "the example's protruding distractors are proposed as unknown objects"
    chosen = min(unknowns, key=lambda d: d.width * d.height)
    typed = next(d for d in session.elements() if d.type != UNKNOWN)
    with pytest.raises(AsisError, match="an object name is a letter"):
        session.learn_unknown("ana", chosen.id, "<b>box</b>")
    with pytest.raises(ReviewError, match="not an unknown object: relabel it instead"):
        session.learn_unknown("ana", typed.id, "learned_box")
    with pytest.raises(ReviewError, match="is a type of the library already"):
        session.learn_unknown("ana", chosen.id, typed.type)
    assert "learned_box" not in load_library(session.project.library_folder).names, "nothing written when refused"
    message = session.learn_unknown("ana", chosen.id, "learned_box")
    assert message.startswith("learned_box: ") and "learned_box" in session.types
    entry = load_library(session.project.library_folder).entry("learned_box")
    assert entry is not None and entry.size_mm[:2] == pytest.approx((chosen.width * 1000, chosen.height * 1000),
                                                                    abs=0.1)
    labelled = session.review.get(chosen.id) if session.review is not None else None
    assert labelled is not None and (labelled.type, labelled.status) == ("learned_box", "confirmed")
    session.run_pipeline(DetectParams(), Progress(), wall=chosen.wall)
    proposed = json.loads((session.project.folder / "detections.json").read_text())["detections"]
    again = [d for d in proposed if d["type"] == "learned_box"]  # the review merges it into the confirmed one
    assert any(np.hypot(d["u"] - chosen.u, d["v"] - chosen.v) <= 0.02 for d in again), "the next run finds it"
    assert not [d for d in proposed if d["type"] == UNKNOWN and np.hypot(d["u"] - chosen.u, d["v"] - chosen.v) < 0.05]


def test_the_object_metrics_follow_the_reviews(session: ProjectSession) -> None:
    """The example's truth has free-standing boxes and unknown objects: the Metrics panel's figures for both,
    and a rejection takes a found object out of them."""
    standing, unknowns = session.object_evaluations()
    assert standing is not None and unknowns is not None
    assert standing.summary()["recall"] >= 0.9 and unknowns.summary()["recall"] >= 0.9
    found = standing.pairs[0].detection.id
    session.decide("detection", "rita", found, "reject")
    after, _ = session.object_evaluations()
    assert after is not None and found not in {p.detection.id for p in after.pairs}
    assert after.summary()["found"] == standing.summary()["found"] - 1
