"""The viser app on a small project: serves, binds to loopback, refuses share tunnels, renders in Chromium."""

from __future__ import annotations

import socket

import numpy as np
import pytest

from app.server import App

CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _sign_in(page, url: str, name: str) -> None:
    """Open the app and answer the name dialog every new browser gets."""
    page.goto(url)
    page.get_by_text("Who is reviewing?").wait_for(timeout=30_000)
    page.locator("xpath=//*[normalize-space(text())='Your name']/following::input[1]").fill(name)
    page.get_by_role("button", name="Start reviewing").click()
    page.get_by_text("Who is reviewing?").wait_for(state="hidden", timeout=10_000)


@pytest.fixture(scope="module")
def app(small_example):
    app = App(small_example, port=_free_port(), point_budget=60_000)
    yield app
    app.stop()


def test_binds_to_loopback_and_refuses_share(app: App) -> None:
    assert app.url.startswith("http://127.0.0.1:")
    assert app.server.request_share_url() is None


@pytest.mark.browser
def test_page_renders_the_scans(app: App, tmp_path) -> None:
    playwright = pytest.importorskip("playwright.sync_api")
    with playwright.sync_playwright() as p:
        browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=CHROMIUM_FLAGS)
        page = browser.new_page(viewport={"width": 1000, "height": 700})
        page.goto(app.url)
        page.get_by_text("3 scans").wait_for(timeout=30_000)
        canvas = page.locator("canvas[data-engine^='three.js']")
        canvas.wait_for(timeout=30_000)
        page.wait_for_timeout(3000)
        shot = tmp_path / "canvas.png"
        canvas.screenshot(path=str(shot))
        browser.close()
    import cv2

    image = cv2.imread(str(shot))
    assert image is not None and image.std() > 10, "the 3-D canvas is blank"
    assert len(np.unique(image.reshape(-1, 3), axis=0)) > 200, "the canvas shows no coloured scan points"


@pytest.mark.browser
def test_run_then_confirm_is_stored_and_seen_by_a_second_browser(app: App) -> None:
    playwright = pytest.importorskip("playwright.sync_api")
    with playwright.sync_playwright() as p:
        browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=CHROMIUM_FLAGS)
        page = browser.new_page(viewport={"width": 1000, "height": 900})
        _sign_in(page, app.url, "tester")
        page.get_by_role("button", name="Run on all walls").click()
        page.get_by_text("proposals on").wait_for(timeout=120_000)
        page.get_by_text("0 confirmed").wait_for(timeout=10_000)
        page.get_by_role("button", name="Confirm", exact=True).click()
        page.get_by_text("1 confirmed").wait_for(timeout=10_000)
        decisions = app.store.decisions()
        assert [(d.reviewer, d.action) for d in decisions][-1] == ("tester", "confirm")
        other = browser.new_context().new_page()
        other.goto(app.url)
        other.get_by_text("1 confirmed").wait_for(timeout=20_000)
        browser.close()


def test_export_builds_confirmed_elements(app: App) -> None:
    import json

    from pipeline.models import DetectParams
    from pipeline.progress import Progress

    if app.review is None:  # when the browser test did not run first
        app._run_pipeline(DetectParams(), Progress())
    top = app.review.elements()[0]
    app.review.confirm("exporter", top.id)
    name, content = app._export("json")
    confirmed = json.loads(content)["detections"]
    assert name.endswith("-confirmed.json") and all(d["status"] == "confirmed" for d in confirmed)
    assert top.id in {d["id"] for d in confirmed}
    name, content = app._export("ifc")
    assert name.endswith(".ifc") and b"IFC4" in content[:400]


def test_metrics_follow_decisions(app: App) -> None:
    from pipeline.models import DetectParams
    from pipeline.progress import Progress

    if app.review is None:
        app._run_pipeline(DetectParams(), Progress())
    before = app._evaluation().counts()
    app._set_colouring("evaluation")
    true_positive = next(p.detection for p in app._evaluation().pairs)
    app.review.reject("metrics", true_positive.id)
    after = app._evaluation().counts()
    assert after["tp"] == before["tp"] - 1 and after["fn"] == before["fn"] + 1
    assert "recall" in app.metrics.text.content
    app.review.undo("metrics")
    assert app._evaluation().counts()["tp"] == before["tp"]


def test_run_on_one_wall_keeps_the_other_walls(app: App) -> None:
    from pipeline.models import DetectParams
    from pipeline.progress import Progress

    if app.review is None:
        app._run_pipeline(DetectParams(), Progress())
    others = {d.id for d in app.review.elements() if d.wall != "W1"}
    summary = app._run_pipeline(DetectParams(), Progress(), "W1")
    assert "proposals on 1 walls" in summary
    assert others <= {d.id for d in app.review.elements()}


def _proposals(app: App):
    from pipeline.models import DetectParams
    from pipeline.progress import Progress

    if app.review is None:
        app._run_pipeline(DetectParams(), Progress())
    return app.review.elements()


def test_ground_truth_is_edited_saved_and_drives_the_metrics(app: App) -> None:
    import json

    from pipeline.errors import AsisError

    top = _proposals(app)[0]
    app.review.confirm("truth-editor", top.id)
    before = app._evaluation().counts()
    truth = app.truth_review
    assert truth is not None and len(truth.elements()) > 0, "truth.json of the project is loaded as elements"
    matched = next(p.truth.id for p in app._evaluation().pairs if p.detection.id == top.id)
    element = truth.get(matched)
    truth.move("truth-editor", matched, element.u + 0.2, element.v)  # the truth object was misplaced by 20 cm
    after = app._evaluation().counts()
    assert (after["tp"], after["fp"], after["fn"]) == (before["tp"] - 1, before["fp"] + 1, before["fn"] + 1)
    saved = app._save_truth()
    written = json.loads((app.project.folder / "truth.json").read_text())
    moved = next(o for o in written["objects"] if o["id"] == matched)
    assert saved.startswith("truth.json")
    assert np.linalg.norm(np.subtract(moved["center"], element.center)) == pytest.approx(0.2, abs=1e-3)
    truth.undo("truth-editor")
    assert app._evaluation().counts()["tp"] == before["tp"]
    with pytest.raises(AsisError, match="outside the project folder"):
        app._open_truth_path("truth-editor", "../../etc/passwd")
    message = app._open_truth_path("truth-editor", "truth.json")
    assert f"{len(written['objects'])} truth objects" in message


def test_a_wall_crop_holds_its_points_at_full_resolution(app: App) -> None:
    _proposals(app)
    crop = app._crop("W1")
    assert crop.available > 60_000 and len(crop.xyz) == min(crop.available, 1_500_000)


def test_uploaded_scan_is_validated_then_added(tmp_path) -> None:
    from pipeline.errors import AsisError
    from pipeline.io.ply import write_ply
    from pipeline.library import load_library
    from pipeline.project import create_project, open_project

    rng = np.random.default_rng(0)
    for name in ("first.ply", "extra.ply"):
        write_ply(tmp_path / name, rng.uniform(0, 2, (500, 3)).astype(np.float32),
                  rng.integers(0, 255, (500, 3)).astype(np.uint8))
    project, _ = create_project(tmp_path / "project", [tmp_path / "first.ply"])
    app = App(project, port=_free_port())
    try:
        with pytest.raises(AsisError, match="broken.ply"):
            app._upload_scan("broken.ply", b"ply\nformat binary_little_endian 1.0\nelement vertex 10\n")
        assert len(app.project.record.scans) == 1 and not (project.folder / "uploads" / "broken.ply").exists()
        message = app._upload_scan("extra.ply", (tmp_path / "extra.ply").read_bytes())
        assert "500 points added" in message
        assert [s.name for s in app.project.record.scans] == ["first.ply", "extra.ply"]
        assert len(app.scans) == 2 and len(app.project_panel.handles) == 2
        # a sign image becomes a library object of a copy of the bundled library
        import cv2

        sign = cv2.imencode(".png", np.full((40, 60, 3), (0, 140, 0), np.uint8))[1].tobytes()
        with pytest.raises(AsisError, match="object name"):
            app._upload_library_image("../evil", (150.0, 100.0), "sign.png", sign)
        with pytest.raises(AsisError, match="not a readable"):
            app._upload_library_image("first_aid", (150.0, 100.0), "sign.png", b"not a png")
        message = app._upload_library_image("first_aid", (150.0, 100.0), "sign.png", sign)
        assert message.startswith("first_aid: 150 × 100 mm") and "first_aid" in app.types
        assert app.sizes["first_aid"] == (0.15, 0.1)
        assert open_project(project.folder).record.library == "library"
        assert "first_aid" in load_library(project.folder / "library").names
        assert "first_aid" not in load_library(None).names, "the bundled library is never written"
    finally:
        app.stop()


@pytest.mark.browser
def test_a_reviewer_walks_one_wall_and_corrects_the_truth(app: App) -> None:
    from app.scene import wall_rotation

    _proposals(app)
    playwright = pytest.importorskip("playwright.sync_api")
    with playwright.sync_playwright() as p:
        browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=CHROMIUM_FLAGS)
        page = browser.new_page(viewport={"width": 1000, "height": 2400})
        _sign_in(page, app.url, "walker")
        page.locator("xpath=//*[normalize-space(text())='Wall']/following::input[1]").click()
        page.get_by_role("option", name="W2", exact=True).click()
        page.get_by_text("on W2 (score").first.wait_for(timeout=10_000)
        session = next(s for s in app.sessions.values() if s.reviewer == "walker")
        assert session.wall == "W2"
        handles = app.project_panel.handles
        assert all(session.client.client_id in h.fine for h in handles), "the fine preview followed the coarse one"
        assert sum(len(h.parts[1]) for h in handles) > 10 * sum(len(h.parts[0]) for h in handles)
        handles[0].set_visible(False)  # a scan's toggle hides both parts, in every browser
        assert not handles[0].coarse.visible and not handles[0].fine[session.client.client_id].visible
        handles[0].set_visible(True)
        wall = app.walls["W2"]
        def facing() -> float:
            look = np.subtract(session.client.camera.look_at, session.client.camera.position)
            return float(np.dot(look / np.linalg.norm(look), wall["normal"]))

        for _ in range(50):  # the browser reports its camera back a moment after taking the new one
            if facing() < -0.99:
                break
            page.wait_for_timeout(100)
        assert facing() < -0.99, "the camera faces the wall"
        listed = {app.review.get(e).wall for e in session.review._labels.values()}
        assert listed == {"W2"}, "the review lists the chosen wall's elements"
        chosen = session.review.selected
        page.get_by_role("button", name="Confirm", exact=True).click()
        page.wait_for_timeout(500)
        assert app.review.get(chosen).status == "confirmed"
        assert (app.store.decisions()[-1].reviewer, app.store.decisions()[-1].action) == ("walker", "confirm")
        # the drag handle lies in the wall plane; letting it go moves the element there
        handle = session.review.handle
        assert np.allclose(handle.wxyz, wall_rotation(wall)) and handle.visible
        element = app.review.get(session.review.selected)
        session.review._dragged(np.asarray(handle.position) + np.asarray(wall["u"]) * 0.05)
        moved = app.review.get(element.id)
        assert moved.u == pytest.approx(element.u + 0.05, abs=1e-3) and moved.v == pytest.approx(element.v, abs=1e-3)
        # the ground truth: add the confirmed detections, resize one, save truth.json
        page.get_by_role("button", name="Add confirmed detections to the truth").click()
        page.get_by_text("confirmed detections added").wait_for(timeout=10_000)
        truth_selected = session.truth.selected
        width = page.locator("xpath=(//*[normalize-space(text())='Width (mm)'])[last()]/following::input[1]")
        width.fill("123")
        width.press("Enter")
        page.wait_for_timeout(300)
        page.get_by_role("button", name="Resize").last.click()
        page.wait_for_timeout(500)
        assert app.truth_review.get(truth_selected).width == pytest.approx(0.123)
        page.get_by_role("button", name="Save truth.json").click()
        page.get_by_text("objects", exact=False).last.wait_for(timeout=10_000)
        browser.close()
    import json

    saved = json.loads((app.project.folder / "truth.json").read_text())
    assert next(o for o in saved["objects"] if o["id"] == truth_selected)["size"][0] == pytest.approx(0.123)
