"""The viser app on a small project: serves, binds to loopback, refuses share tunnels, renders in Chromium."""

from __future__ import annotations

import socket
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
import pytest

from app.server import App
from tests.app.conftest import tiny_project

CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync"]


@contextmanager
def chromium() -> Iterator:
    """Debian's Chromium driven by Playwright (skipped where Playwright is not installed), closed on leaving."""
    playwright = pytest.importorskip("playwright.sync_api")
    with playwright.sync_playwright() as p:
        browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=CHROMIUM_FLAGS)
        try:
            yield browser
        finally:
            browser.close()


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


PROXY_ORIGIN = "https://review.example.org"


@pytest.fixture(scope="module")
def app(example_copy):
    app = App(example_copy, port=_free_port(), point_budget=60_000, allowed_origins=[PROXY_ORIGIN])
    yield app
    app.stop()


def test_binds_to_loopback_and_refuses_share(app: App) -> None:
    assert app.url.startswith("http://127.0.0.1:")
    assert app.server.request_share_url() is None


def _handshake(app: App, origin: str | None) -> bytes | int:
    """The first message the websocket sends to a client of `origin`, or the HTTP status refusing it."""
    import viser
    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    url = app.url.replace("http://", "ws://")
    try:
        with connect(url, origin=origin, subprotocols=[f"viser-v{viser.__version__}"],
                     open_timeout=10, max_size=None) as socket_:
            message = socket_.recv(timeout=10)
            return message if isinstance(message, bytes) else message.encode()
    except InvalidStatus as refused:
        return refused.response.status_code


def test_a_foreign_origin_gets_no_websocket(app: App) -> None:
    """A web page elsewhere (any tab of the reviewer's browser) cannot open the app's websocket: HTTP 403
    before the first message; the app's own pages (and a configured proxy's) get the scene."""
    port = app.server.get_port()
    for foreign in ("http://evil.example", f"http://evil.example:{port}", "null", f"http://127.0.0.1:{port + 1}",
                    f"https://127.0.0.1:{port}", f"http://127.0.0.1.evil.example:{port}"):
        assert _handshake(app, foreign) == 403, foreign
    for own in (f"http://127.0.0.1:{port}", f"http://localhost:{port}", PROXY_ORIGIN, None):
        message = _handshake(app, own)
        assert isinstance(message, bytes) and len(message) > 0, own


def test_a_wall_whose_cached_image_cannot_be_read_is_left_undrawn_and_named(app: App, monkeypatch) -> None:
    """A wall image damaged in the cache after the app opened (a copy cut short): the other walls are drawn,
    and the one left out is named with the way to recompute it, never a traceback in an event handler."""
    from app.project_session import cached_wall_set

    _proposals(app)  # the walls are in the cache
    wall_set = cached_wall_set(app.session.project)  # as the app opens a project run before: read when used
    assert wall_set is not None
    monkeypatch.setattr(app.session, "wall_set", wall_set)
    first = wall_set.records()[0].id
    (png,) = app.session.project.folder.glob(f"cache/walls/*/{first}_rgb.png")
    whole = png.read_bytes()
    try:
        png.write_bytes(whole[:-12])
        unread = app._show_walls("normalised colour")
    finally:
        png.write_bytes(whole)
    assert len(unread) == 1 and unread[0].startswith(f"{first}: {png.parent}: wall cache unreadable: {png.name}")
    assert unread[0].endswith("(`asis walls --force` recomputes it)")
    assert app._show_walls("normalised colour") == []


def test_own_origins_follow_the_bound_host() -> None:
    from app.origins import own_origins

    assert own_origins("127.0.0.1", 8080) == ["http://127.0.0.1:8080", "http://[::1]:8080",
                                              "http://localhost:8080"]
    assert "http://10.0.0.5:8080" in own_origins("10.0.0.5", 8080)
    assert own_origins("127.0.0.1", 80, ["https://proxy.example/"])[-1] == "https://proxy.example"


@pytest.mark.browser
def test_page_renders_the_scans(app: App, tmp_path) -> None:
    with chromium() as browser:
        page = browser.new_page(viewport={"width": 1000, "height": 700})
        page.goto(app.url)
        page.get_by_text("3 scans").wait_for(timeout=30_000)
        canvas = page.locator("canvas[data-engine^='three.js']")
        canvas.wait_for(timeout=30_000)
        page.wait_for_timeout(3000)
        shot = tmp_path / "canvas.png"
        canvas.screenshot(path=str(shot))
    import cv2

    image = cv2.imread(str(shot))
    assert image is not None and image.std() > 10, "the 3-D canvas is blank"
    assert len(np.unique(image.reshape(-1, 3), axis=0)) > 200, "the canvas shows no coloured scan points"


@pytest.mark.browser
def test_run_then_confirm_is_stored_and_seen_by_a_second_browser(app: App) -> None:
    with chromium() as browser:
        page = browser.new_page(viewport={"width": 1000, "height": 900})
        _sign_in(page, app.url, "tester")
        page.get_by_role("tab", name="Pipeline").click()
        page.get_by_role("button", name="Run on all walls").click()
        page.get_by_text("proposals on").wait_for(timeout=120_000)
        page.get_by_text("0 confirmed").wait_for(timeout=30_000)
        page.get_by_role("button", name="Confirm", exact=True).click()
        page.get_by_text("1 confirmed").wait_for(timeout=10_000)
        decisions = app.session.store.decisions()
        assert [(d.reviewer, d.action) for d in decisions][-1] == ("tester", "confirm")
        other = browser.new_context().new_page()
        other.goto(app.url)
        other.get_by_text("1 confirmed").wait_for(timeout=20_000)


def _proposals(app: App):
    from pipeline.models import DetectParams
    from pipeline.progress import Progress

    if app.session.review is None:  # when the browser test that runs the pipeline did not run first
        app.session.run_pipeline(DetectParams(), Progress())
    return app.session.elements()


@pytest.mark.browser
def test_a_reviewer_walks_one_wall_and_corrects_the_truth(app: App) -> None:
    from app.scene import wall_rotation

    _proposals(app)
    with chromium() as browser:
        page = browser.new_page(viewport={"width": 1000, "height": 2400})
        _sign_in(page, app.url, "walker")
        page.get_by_role("tab", name="Walls").click()
        page.get_by_role("combobox", name="Wall", exact=True).click()
        page.get_by_role("option", name="W2", exact=True).click()
        page.get_by_role("tab", name="Review").click()
        page.get_by_text("on W2 (score").first.wait_for(timeout=20_000)
        session = next(s for s in app.clients.values() if s.reviewer == "walker")
        assert session.wall == "W2"
        handles = app.project_panel.handles
        assert all(session.client.client_id in h.fine for h in handles), "the fine preview followed the coarse one"
        assert sum(len(h.parts[1]) for h in handles) > 10 * sum(len(h.parts[0]) for h in handles)
        handles[0].set_visible(False)  # a scan's toggle hides both parts, in every browser
        assert not handles[0].coarse.visible and not handles[0].fine[session.client.client_id].visible
        handles[0].set_visible(True)
        wall = app.session.walls["W2"]
        def facing() -> float:
            look = np.subtract(session.client.camera.look_at, session.client.camera.position)
            return float(np.dot(look / np.linalg.norm(look), wall["normal"]))

        for _ in range(50):  # the browser reports its camera back a moment after taking the new one
            if facing() < -0.99:
                break
            page.wait_for_timeout(100)
        assert facing() < -0.99, "the camera faces the wall"
        listed = {app.session.review.get(e).wall for e in session.review._labels.values()}
        assert listed == {"W2"}, "the review lists the chosen wall's elements"
        chosen = session.review.selected
        page.get_by_role("button", name="Confirm", exact=True).click()
        page.wait_for_timeout(500)
        assert app.session.review.get(chosen).status == "confirmed"
        last = app.session.store.decisions()[-1]
        assert (last.reviewer, last.action) == ("walker", "confirm")
        # the drag handle lies in the wall plane; letting it go moves the element there
        handle = session.review.handle
        assert np.allclose(handle.wxyz, wall_rotation(wall)) and handle.visible
        element = app.session.review.get(session.review.selected)
        session.review._dragged(np.asarray(handle.position) + np.asarray(wall["u"]) * 0.05)
        moved = app.session.review.get(element.id)
        assert moved.u == pytest.approx(element.u + 0.05, abs=1e-3) and moved.v == pytest.approx(element.v, abs=1e-3)
        # the ground truth: add the confirmed detections, resize one, save truth.json
        page.get_by_role("tab", name="Ground truth").click()
        page.get_by_role("button", name="Add confirmed detections to the truth").click()
        page.get_by_text("confirmed detections added").wait_for(timeout=10_000)
        truth_selected = session.truth.selected
        width = page.locator("xpath=(//*[normalize-space(text())='Width (mm)'])[last()]/following::input[1]")
        width.fill("123")
        width.press("Enter")
        for _ in range(100):  # the typed value reaches the server before Resize reads it
            if session.truth.width.value == 123:
                break
            page.wait_for_timeout(100)
        page.get_by_role("button", name="Resize").last.click()
        for _ in range(100):
            if app.session.truth_review.get(truth_selected).width == pytest.approx(0.123):
                break
            page.wait_for_timeout(100)
        assert app.session.truth_review.get(truth_selected).width == pytest.approx(0.123)
        page.get_by_role("button", name="Save truth.json").click()
        page.get_by_text("objects", exact=False).last.wait_for(timeout=10_000)
    import json

    saved = json.loads((app.project.folder / "truth.json").read_text())
    assert next(o for o in saved["objects"] if o["id"] == truth_selected)["size"][0] == pytest.approx(0.123)


XSS_TYPES = ('<img src=x onerror="window.__xss=1">', "<script>window.__xss=2</script>",
             '<iframe srcdoc="<script>parent.__xss=3</script>"></iframe>')
XSS_NAME = "<img src=x onerror=window.__xss=4>"


@pytest.mark.browser
def test_user_text_stays_text_in_the_browser(app: App) -> None:
    """A truth file whose types are HTML, and a reviewer named in HTML: every browser shows the characters
    (the Metrics table, the truth panel) and runs none of it."""
    import json

    _proposals(app)
    objects = [o for o in json.loads((app.project.folder / "truth.json").read_text())["objects"]
               if o.get("box") is None][:3]  # wall objects: the Metrics table counts those
    for obj, kind in zip(objects, XSS_TYPES, strict=True):
        obj["type"] = kind
    truth = json.dumps({"objects": objects}).encode()
    app.session.open_truth_upload("attacker", "<b>bold</b>.json", truth)
    with chromium() as browser:
        page = browser.new_page(viewport={"width": 1000, "height": 2400})
        page.add_init_script("window.__xss = undefined;")
        _sign_in(page, app.url, XSS_NAME)
        page.get_by_role("tab", name="Metrics").click()
        page.get_by_text("recall", exact=False).first.wait_for(timeout=20_000)  # the Metrics table is drawn
        page.wait_for_timeout(1000)
        assert page.locator("iframe, img[src='x']").count() == 0, "no element of the payload was created"
        assert page.evaluate("window.__xss") is None, "no script of the payload ran"
        for kind in XSS_TYPES:  # the Metrics table lists every truth type, as its characters
            page.get_by_text(kind, exact=True).first.wait_for(timeout=30_000)
    assert any(d.reviewer == "attacker" for d in app.session.store.decisions())


@pytest.mark.browser
def test_a_reviewer_makes_an_unknown_object_a_library_object(app: App) -> None:
    """Review → Filter → Type unknown, Unknown object → New type, New library object from the scan: the project's
    library on disk gets the entry (its colour and depth templates, its measured size) and the element is
    relabelled and confirmed in the store (viser swallows a callback's exception: the server's state says)."""
    import json

    import cv2

    from pipeline.library import load_library
    from pipeline.models import UNKNOWN

    unknowns = [d for d in _proposals(app) if d.type == UNKNOWN and d.status == "proposed"]
    assert unknowns, "the example's protruding distractors are proposed as unknown objects"
    with chromium() as browser:
        page = browser.new_page(viewport={"width": 1000, "height": 2400})
        _sign_in(page, app.url, "teacher")
        page.get_by_role("tab", name="Review").click()
        page.get_by_text("Filter", exact=True).click()
        page.get_by_role("combobox", name="Type", exact=True).first.click()
        page.get_by_role("option", name=UNKNOWN, exact=True).click()
        session = next(s for s in app.clients.values() if s.reviewer == "teacher")
        for _ in range(100):  # the filter reaches the server, which selects the first unknown of the queue
            chosen = session.review.chosen()
            if chosen is not None and chosen.type == UNKNOWN:
                break
            page.wait_for_timeout(100)
        assert chosen is not None and chosen.type == UNKNOWN, "the queue lists the unknown objects alone"
        page.get_by_text("Unknown object", exact=True).click()
        name = page.locator("xpath=(//*[normalize-space(text())='New type'])[last()]/following::input[1]")
        name.fill("taught_box")
        name.press("Enter")
        for _ in range(100):  # the typed name reaches the server before the button reads it
            if session.review.new_type.value == "taught_box":
                break
            page.wait_for_timeout(100)
        page.get_by_role("button", name="New library object from the scan").click()
        page.get_by_text("Library object added").wait_for(timeout=30_000)
    folder = app.project.library_folder
    assert folder is not None, "the project now has a library of its own"
    entry = load_library(folder).entry("taught_box")
    assert entry is not None, "library.json on disk has the new object"
    assert entry.size_mm[0] == pytest.approx(chosen.width * 1000, abs=0.1)
    assert entry.size_mm[1] == pytest.approx(chosen.height * 1000, abs=0.1)
    assert entry.size_mm[2] == pytest.approx(chosen.depth * 1000, abs=1.0)
    written = next(o for o in json.loads((folder / "library.json").read_text())["objects"] if o["name"] == "taught_box")
    colour = cv2.imread(str(folder / written["colour"]))
    depth = np.load(folder / written["depth"])
    assert colour is not None and colour.shape[:2] == depth.shape, "colour and depth templates of one crop"
    assert depth.max() > 0.5 * entry.size_mm[2], "the depth template holds the object's relief (mm)"
    labelled = app.session.review.get(chosen.id)
    assert (labelled.type, labelled.status) == ("taught_box", "confirmed")
    steps = [(d.reviewer, d.action, d.element) for d in app.session.store.decisions()][-2:]
    assert steps == [("teacher", "relabel", chosen.id), ("teacher", "confirm", chosen.id)]


def test_the_origin_check_fails_closed_when_viser_changes(monkeypatch: pytest.MonkeyPatch) -> None:
    """Should viser stop starting its websocket server the way app/origins.py hooks, the app refuses to
    serve rather than serve unchecked."""
    import viser

    from app import origins

    monkeypatch.setattr(origins, "_VISER_HANDLER", "SomeOtherServer.handler")
    with pytest.raises(origins.OriginCheckUnavailable, match="without the origin check"):
        origins.start_checked(lambda: viser.ViserServer(host="127.0.0.1", port=_free_port(), verbose=False),
                              "127.0.0.1")


def test_allowed_origins_match_as_browsers_send_them() -> None:
    """Browsers send scheme and host in lower case and leave out a default port: a configured origin in
    another spelling must still match, and a non-default port is kept."""
    from app.origins import own_origins

    allowed = ["HTTPS://Review.Example.ORG:443/", "http://Proxy.LOCAL:8443", "http://[::1]:9000"]
    assert own_origins("127.0.0.1", 80, allowed)[-3:] == ["https://review.example.org",
                                                          "http://proxy.local:8443", "http://[::1]:9000"]


def test_a_failure_after_the_server_started_stops_it_and_closes_the_journal(tmp_path, monkeypatch) -> None:
    """Anything raised while the App builds its GUI and scene (here the preview) leaves no server running
    and no journal open."""
    import time

    from app import server as server_module
    from app.project_session import ProjectSession

    project = tiny_project(tmp_path)
    closed: list[ProjectSession] = []
    real_close = ProjectSession.close

    def close(self: ProjectSession) -> None:
        closed.append(self)
        real_close(self)

    def broken_preview(*_: object, **__: object) -> None:
        raise RuntimeError("the preview cache broke")

    monkeypatch.setattr(ProjectSession, "close", close)
    monkeypatch.setattr(server_module, "cached_preview", broken_preview)
    port = _free_port()
    with pytest.raises(RuntimeError, match="preview cache broke"):
        App(project, port=port)
    assert len(closed) == 1, "the journal is closed"
    deadline = time.monotonic() + 5
    while True:
        with socket.socket() as probe:
            try:
                probe.bind(("127.0.0.1", port))
                break
            except OSError:
                assert time.monotonic() < deadline, "the server still listens"
                time.sleep(0.1)
