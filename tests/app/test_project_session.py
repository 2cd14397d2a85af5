"""The project session without a server: what a browser can do to a project, checked value by value."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from app.project_session import ProjectSession, check_reviewer, detect_params
from pipeline.errors import AsisError
from pipeline.models import DetectParams
from pipeline.progress import Progress


@pytest.fixture(scope="module")
def session(example_copy):
    session = ProjectSession(example_copy)
    session.run_pipeline(DetectParams(), Progress())
    yield session
    session.close()


def test_export_builds_confirmed_elements(session: ProjectSession) -> None:
    top = session.elements()[0]
    session.decide("detection", "exporter", top.id, "confirm")
    name, content = session.export("json")
    confirmed = json.loads(content)["detections"]
    assert name.endswith("-confirmed.json") and all(d["status"] == "confirmed" for d in confirmed)
    assert top.id in {d["id"] for d in confirmed}
    name, content = session.export("ifc")
    assert name.endswith(".ifc") and b"IFC4" in content[:400]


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
    top = session.elements()[0]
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

    from pipeline.io.ply import write_ply
    from pipeline.library import load_library
    from pipeline.project import create_project, open_project

    rng = np.random.default_rng(0)
    write_ply(tmp_path / "first.ply", rng.uniform(0, 2, (500, 3)).astype(np.float32),
              rng.integers(0, 255, (500, 3)).astype(np.uint8))
    project, _ = create_project(tmp_path / "project", [tmp_path / "first.ply"])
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
        message = session.add_library_image("first_aid", (150.0, 100.0), "sign.png", sign)
        assert message.startswith("first_aid: 150 × 100 mm") and "first_aid" in session.types
        assert session.sizes["first_aid"] == (0.15, 0.1)
        assert open_project(project.folder).record.library == "library"
        assert "first_aid" in load_library(project.folder / "library").names
        assert "first_aid" not in load_library(None).names, "the bundled library is never written"
    finally:
        session.close()
