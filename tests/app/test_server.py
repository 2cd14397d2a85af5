"""The viser app on a small project: serves, binds to loopback, refuses share tunnels, renders in Chromium."""

from __future__ import annotations

import socket

import numpy as np
import pytest

from app.scene import preview_indices
from app.server import App

CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def app(small_example):
    app = App(small_example, port=_free_port(), point_budget=60_000)
    yield app
    app.stop()


def test_preview_shares_the_budget() -> None:
    samples = preview_indices(np.array([1000, 3000]), 400)
    assert [len(s) for s in samples] == [100, 300]
    assert all(len(np.unique(s)) == len(s) for s in samples)
    assert [len(s) for s in preview_indices(np.array([10, 20]), 400)] == [10, 20]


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
        page.goto(app.url)
        page.get_by_role("button", name="Run on all walls").click()
        page.get_by_text("proposals on").wait_for(timeout=120_000)
        page.get_by_text("0 confirmed").wait_for(timeout=10_000)
        name = page.locator("xpath=//*[normalize-space(text())='Reviewer']/following::input[1]")
        name.fill("tester")
        name.press("Enter")
        page.wait_for_timeout(500)
        page.get_by_role("button", name="Confirm").click()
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
