"""The review app's views in headless Chromium (issue 14): a wall whole and alone, the overview cut open, the
plan opening a wall by a click, the queue walked across walls one click per proposal without scrolling, the
evidence of a proposal, the reviewer remembered by the browser.

What the 3-D canvas shows is read back with viser's `get_render` (PNG: transparent where nothing is drawn), so
"nothing else drawn" is a fact about pixels, not about scene nodes. With `ASIS_PICTURES=DIR` the tests also
save a screenshot of each view there: the README's pictures (`docs/pictures/`) are made this way.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest

from app.plan import plan_faces
from app.queue import QueueFilter, queue
from app.scene import ROOT, rotation_yaw
from app.server import App, ClientSession
from pipeline.finishes.classes import FLOOR_FINISHES, FLOOR_LEGEND
from tests.app.test_server import _free_port, _proposals, _sign_in, chromium

pytestmark = pytest.mark.browser
VIEWPORT = {"width": 1280, "height": 800}


@pytest.fixture(scope="module")
def app(example_copy) -> Iterator[App]:
    app = App(example_copy, port=_free_port(), point_budget=300_000)  # dense enough for a ceiling to hide
    _proposals(app)
    yield app
    app.stop()


@pytest.fixture(scope="module")
def page(app: App):
    with chromium() as browser:
        page = browser.new_context(viewport=VIEWPORT).new_page()
        _sign_in(page, app.url, "vera")
        yield page


def _picture(page, name: str) -> None:
    """A screenshot of the page for the README, when `ASIS_PICTURES` names a folder."""
    folder = os.environ.get("ASIS_PICTURES")
    if folder:
        Path(folder).mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(Path(folder) / f"{name}.png"))


def _until(condition: Callable[[], bool], what: str, seconds: float = 20.0) -> None:
    deadline = time.time() + seconds
    while not condition():
        if time.time() > deadline:
            raise AssertionError(f"not within {seconds:.0f} s: {what}")
        time.sleep(0.1)


def _settled_box(locator) -> dict:
    """The element's box once the panel stops moving (a folder shown above it pushes it down)."""
    box = locator.bounding_box()
    for _ in range(50):
        time.sleep(0.2)
        now = locator.bounding_box()
        if now == box:
            return now
        box = now
    raise AssertionError("the panel kept moving")


def _click(page, locator) -> None:
    """A click where the element stands once the panel settles (Playwright's own click scrolls it into view
    first, and waits for a frame that software WebGL may take tens of seconds to draw on a loaded machine)."""
    box = _settled_box(locator)
    page.mouse.click(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)


def _choose_element(page, browser: ClientSession, element: str) -> None:
    """Review → Element: `element` chosen from the dropdown, as a reviewer does (the Review tab open), once the
    dropdown lists it (a filter just changed rebuilds the list after the filter's own value is set)."""
    _until(lambda: element in list(browser.review._labels.values()), f"{element} listed in the Element dropdown")
    label = next(k for k, v in list(browser.review._labels.items()) if v == element)
    _click(page, page.get_by_role("combobox", name="Element", exact=True).first)
    page.get_by_role("option", name=label, exact=True).click(timeout=90_000)  # scrolled into a long list's view
    _until(lambda: browser.review.selected == element, f"{element} selected")


def _browser(app: App, reviewer: str = "vera") -> ClientSession:
    _until(lambda: any(c.reviewer == reviewer for c in list(app.clients.values())), f"{reviewer} connected")
    return next(c for c in list(app.clients.values()) if c.reviewer == reviewer)


def _render(browser: ClientSession) -> np.ndarray:
    """(H, W, 4) RGBA of what the browser's canvas draws, transparent where nothing is."""
    camera = browser.client.camera
    time.sleep(1.5)  # the browser takes the new camera and textures
    return browser.client.get_render(camera.image_height, camera.image_width, transport_format="png", timeout=60)


def _settled(browser: ClientSession) -> np.ndarray:
    """A render once two in a row agree: the points sent last have arrived."""
    before = _render(browser).astype(int)
    for _ in range(20):
        now = _render(browser).astype(int)
        if (np.abs(now - before).max(axis=-1) > 40).sum() < 20:
            return now
        before = now
    raise AssertionError("the canvas did not settle")


def _drawn_box(render: np.ndarray) -> tuple[int, int, int, int, float]:
    """(x0, y0, x1, y1, share of the box drawn) of everything drawn."""
    drawn = render[..., 3] > 0
    rows, cols = np.flatnonzero(drawn.any(axis=1)), np.flatnonzero(drawn.any(axis=0))
    x0, x1, y0, y1 = cols[0], cols[-1], rows[0], rows[-1]
    return x0, y0, x1, y1, float(drawn[y0 : y1 + 1, x0 : x1 + 1].mean())


def _assert_whole_and_alone(render: np.ndarray, wall: dict) -> None:
    x0, y0, x1, y1, filled = _drawn_box(render)
    height, width = render.shape[:2]
    assert x0 > 2 and y0 > 2 and x1 < width - 3 and y1 < height - 3, "the wall's four corners are inside the canvas"
    panel = 330 * width / VIEWPORT["width"]  # the render is drawn at the canvas's (adaptive) resolution
    assert x1 < width - panel, "left of the control panel"
    assert filled > 0.97, "nothing is drawn but the wall's rectangle"
    assert (x1 - x0) / (y1 - y0) == pytest.approx(wall["width"] / wall["height"], rel=0.06), "the whole wall"


def _choose_wall(page, wall: str) -> None:
    page.get_by_role("tab", name="Walls").click()
    page.get_by_role("combobox", name="Wall", exact=True).click()
    page.get_by_role("option", name=wall, exact=True).click()


def test_the_wall_view_shows_one_whole_wall_and_nothing_else(app: App, page) -> None:
    longest = max(app.session.walls.values(), key=lambda w: w["width"])
    _choose_wall(page, longest["id"])
    browser = _browser(app)
    _until(lambda: browser.view.view.mode == "wall", "the wall view opens")
    _assert_whole_and_alone(_render(browser), longest)
    _picture(page, "wall-view")
    # a 12 m wall (the example's longest is shorter): the same view, textured in one colour
    twelve = {**longest, "id": "twelve", "width": 12.0, "height": 2.8}
    browser.view.view.open_wall(twelve, np.full((560, 2400, 3), 90, np.uint8))
    _assert_whole_and_alone(_render(browser), twelve)
    page.get_by_role("button", name="3-D", exact=True).click()
    _until(lambda: browser.view.view.mode == "3-D", "back in 3-D")


def test_the_wall_view_shows_the_finishes_on_request(app: App, page) -> None:
    """A run classifies each wall's finishes; the wall view lays them over the texture with their legend, and a
    reviewer corrects a region by choosing a finish and clicking it (stored at once, drawn again)."""
    browser = _browser(app)
    _choose_wall(page, "W2")
    _until(lambda: browser.view.view.mode == "wall" and browser.view.view.wall["id"] == "W2", "W2's wall view")
    assert app.session.finish_map("W2") is not None, "the run classified the wall's finishes"
    before = _settled(browser)
    page.get_by_label("Show finishes").check()
    page.get_by_text("■", exact=False).first.wait_for(timeout=20_000)
    shown = _settled(browser)
    tinted = np.abs(shown - before).max(axis=-1) > 8
    wall = before[..., 3] > 0
    assert tinted[wall].mean() > 0.3 and tinted[~wall].mean() < 0.01, "the finish map lies on the wall"
    # a reviewer corrects the region near the wall's top left corner: chosen finish, button, click on it
    page.get_by_role("combobox", name="Finish", exact=True).click()
    page.get_by_role("option", name="glass", exact=True).click()
    page.get_by_role("button", name="Set a region's finish (then click it)").click()
    x0, y0, x1, y1, _ = _drawn_box(before)
    canvas = page.locator("canvas[data-engine^='three.js']").bounding_box()
    scale = canvas["width"] / before.shape[1]
    page.mouse.click(canvas["x"] + (x0 + 0.08 * (x1 - x0)) * scale, canvas["y"] + (y0 + 0.12 * (y1 - y0)) * scale)
    _until(lambda: len(app.session.store.finish_corrections("W2")) == 1, "the correction is in the journal")
    stored = app.session.store.finish_corrections("W2")[0]
    assert (stored.reviewer, stored.correction.finish) == ("vera", "glass")
    w2 = app.session.walls["W2"]
    assert stored.correction.u_m < 0.2 * w2["width"] and stored.correction.v_m > 0.8 * w2["height"], "where clicked"
    corrected = app.session.finish_map("W2")
    assert corrected.region(corrected.region_at(stored.correction.u_m, stored.correction.v_m)).finish == "glass"
    page.get_by_text("is now glass", exact=False).wait_for(timeout=20_000)
    redrawn = np.abs(_settled(browser) - shown).max(axis=-1) > 8
    assert redrawn[wall].mean() > 0.01, "the overlay shows the corrected region"
    page.get_by_label("Show finishes").uncheck()
    page.get_by_role("button", name="3-D", exact=True).click()


def _fine_clouds(app: App, browser: ClientSession) -> list:
    """The point clouds of the scans' fine parts sent to this browser (none without detail): a new cut is on
    its way once none of those before it is left (the view's section changes before they are sent)."""
    clouds = (handle.fine.get(browser.client.client_id) for handle in app.project_panel.handles)
    return [cloud for cloud in clouds if cloud is not None]


def _replaced(clouds: list, before: list) -> bool:
    return not any(cloud is old for cloud in clouds for old in before)


def _outline_pixels(browser: ClientSession, cycles: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """(H, W) pixels where the proposals' outlines show, and the render with them: those that change every time
    the outlines are hidden (for this browser alone, as the views hide shared nodes). A pixel that changed once
    may be a point flickering over a line."""
    outline: np.ndarray | bool = True
    for _ in range(cycles):
        shown = _settled(browser)
        hidden = browser.client.scene.add_frame(f"{ROOT}/outlines", show_axes=False, visible=False)
        without = _render(browser).astype(int)
        hidden.remove()
        outline = outline & (np.abs(shown - without).max(axis=-1) > 40)
    return np.asarray(outline), shown


def test_the_overview_shows_the_proposals_not_the_ceiling(app: App, page) -> None:
    browser = _browser(app)
    sent = _fine_clouds(app, browser)
    page.get_by_role("button", name="3-D", exact=True).click()
    _until(lambda: browser.view.view.mode == "3-D" and browser.view.view.section is not None, "cut open")
    _until(lambda: _replaced(_fine_clouds(app, browser), sent), "the section's points are sent", 60.0)
    cut_open, cut_render = _outline_pixels(browser)
    _picture(page, "overview-cut-open")
    page.get_by_text("Cut open", exact=True).click()
    sent = _fine_clouds(app, browser)
    page.get_by_label("Cut the building open").uncheck()
    _until(lambda: _replaced(_fine_clouds(app, browser), sent), "the whole building's points are sent", 60.0)
    whole, whole_render = _outline_pixels(browser)
    page.get_by_label("Cut the building open").check()
    # where the ceiling is drawn over the cut-open view lie the far walls: their outlines show cut open, and
    # the ceiling hides them whole (those on the wall nearest the camera show either way, seen through its points)
    ceiling = np.abs(whole_render - cut_render).max(axis=-1) > 40
    far_cut, far_whole = int(cut_open[ceiling].sum()), int(whole[ceiling].sum())
    assert far_cut >= 50 and far_whole <= far_cut / 4, (far_cut, far_whole)


def _pixel_of(browser: ClientSession, point_viewer: np.ndarray, size: tuple[float, float]) -> tuple[float, float]:
    """Where a point (viewer frame) is drawn on a canvas of `size` (width, height, CSS pixels): the browser's own
    camera, as three.js projects."""
    camera = browser.client.camera
    position, look_at = np.asarray(camera.position), np.asarray(camera.look_at)
    forward = (look_at - position) / np.linalg.norm(look_at - position)
    right = np.cross(forward, np.asarray(camera.up_direction))
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    ray = point_viewer - position
    half = np.tan(camera.fov / 2)
    x = (ray @ right) / (ray @ forward) / (half * camera.aspect)
    y = (ray @ up) / (ray @ forward) / half
    return (x + 1) / 2 * size[0], (1 - y) / 2 * size[1]


def test_the_plan_opens_a_wall_by_clicking_it(app: App, page) -> None:
    browser = _browser(app)
    page.get_by_role("button", name="Plan", exact=True).click()
    _until(lambda: browser.view.view.mode == "plan", "the plan view opens")
    time.sleep(2.0)  # the browser reports the plan camera back
    _picture(page, "plan-view")
    face = next(f for f in plan_faces(list(app.session.walls.values()), []) if f.wall == "W4")
    quarter = face.start + (face.end - face.start) / 4  # the label sits at the middle, over the canvas
    box = page.locator("canvas[data-engine^='three.js']").bounding_box()
    x, y = _pixel_of(browser, quarter - app.centre_world, (box["width"], box["height"]))
    page.mouse.click(box["x"] + x, box["y"] + y)
    _until(lambda: browser.view.view.mode == "wall" and browser.view.view.wall["id"] == "W4", "W4's wall view")
    assert browser.wall == "W4", "the browser works on the wall it clicked"


def test_the_plan_shows_the_floor_finishes_under_the_walls(app: App, page) -> None:
    browser = _browser(app)
    page.get_by_role("button", name="Plan", exact=True).click()
    _until(lambda: browser.view.view.mode == "plan", "the plan view opens")
    time.sleep(2.0)  # the browser reports the plan camera back
    before = _settled(browser).astype(int)
    page.get_by_label("Show floor finishes").check()
    ((record, _),) = app.session.floor_maps()
    shown = {r.finish for r in record.regions}
    for finish in shown:  # the legend
        page.get_by_text(finish, exact=False).first.wait_for(timeout=20_000)
    x0, y0, x1, y1, _ = _drawn_box(before)

    def tinted() -> float:
        """Share of the plan's box that differs from the plan without floors (the labels' edges do a little)."""
        return float((np.abs(_settled(browser) - before).max(axis=-1) > 8)[y0 : y1 + 1, x0 : x1 + 1].mean())

    _picture(page, "plan-floor-finishes")
    shown = tinted()
    assert shown > 0.3, "the floor map lies inside the plan's walls"
    page.get_by_label("Show floor finishes").uncheck()
    _until(lambda: tinted() < shown / 4, "the map is taken away")


def test_a_reviewer_sets_a_floor_region_s_finish_by_a_click_on_the_plan(app: App, page) -> None:
    """With the floor finishes shown, a floor finish chosen and the button pressed, a click on the plan sets the
    region under it: stored in the journal at once (storey and world point), drawn again in its new colour."""
    browser = _browser(app)
    page.get_by_role("button", name="Plan", exact=True).click()
    _until(lambda: browser.view.view.mode == "plan", "the plan view opens")
    page.get_by_label("Show floor finishes").check()
    ((record, _),) = app.session.floor_maps()
    box = page.locator("canvas[data-engine^='three.js']").bounding_box()
    time.sleep(2.0)  # the browser reports the plan camera back
    shown = _settled(browser)
    scale = shown.shape[1] / box["width"]

    def on_canvas(region, rect) -> tuple[np.ndarray, tuple[float, float]]:
        middle = np.array([record.origin[0] + (rect[0] + rect[2]) / 2, record.origin[1] + (rect[1] + rect[3]) / 2,
                           record.origin[2]])
        return middle, _pixel_of(browser, middle - app.centre_world, (box["width"], box["height"]))

    # the middle of a large rectangle of a large region, left of the control panel
    candidates = [(region, *on_canvas(region, rect)) for region in sorted(record.regions, key=lambda r: -r.area_m2)
                  for rect in sorted(region.rects, key=lambda r: -(r[2] - r[0]) * (r[3] - r[1]))[:3]]
    region, middle, (x, y) = next((r, m, p) for r, m, p in candidates
                                  if 20 < p[0] < box["width"] - 400 and 20 < p[1] < box["height"] - 20)
    finish = next(f for f in FLOOR_FINISHES if f != region.finish)

    def patch(render: np.ndarray) -> np.ndarray:
        """The median colour around the point clicked."""
        col, row = round(x * scale), round(y * scale)
        return np.median(render[row - 3 : row + 4, col - 3 : col + 4, :3].reshape(-1, 3), axis=0)

    page.get_by_role("combobox", name="Floor finish", exact=True).click()
    page.get_by_role("option", name=finish, exact=True).click()
    page.get_by_role("button", name="Set a floor region's finish (then click it)").click()
    _until(lambda: browser.view.view._plan_next is not None, "the next click on the plan is the floor's")
    page.mouse.click(box["x"] + x, box["y"] + y)
    _until(lambda: len(app.session.store.floor_corrections()) == 1,
           f"the correction is in the journal (the page says {browser.view.floor_status.content!r})")
    stored = app.session.store.floor_corrections()[0]
    assert (stored.reviewer, stored.correction.storey, stored.correction.finish) == ("vera", record.storey, finish)
    assert np.hypot(stored.correction.x_m - middle[0], stored.correction.y_m - middle[1]) < 0.05, "where clicked"
    page.get_by_text(f"is now {finish}", exact=False).first.wait_for(timeout=20_000)
    ((_, corrected),) = app.session.floor_maps()
    assert corrected.region(region.id).finish == finish
    assert browser.view.view.mode == "plan", "the click opened no wall"
    _until(lambda: _distance(patch(_settled(browser)), FLOOR_LEGEND[finish])
           < _distance(patch(shown), FLOOR_LEGEND[finish]) - 20, "the region is drawn in its new finish's colour")
    _picture(page, "plan-floor-corrected")
    page.get_by_label("Show floor finishes").uncheck()


def _distance(colour: np.ndarray, legend: tuple[int, int, int]) -> float:
    return float(np.linalg.norm(colour - np.asarray(legend, float)))


def test_the_evidence_tab_shows_crop_and_templates(app: App, page) -> None:
    """A wall proposal with a runner-up chosen in Review → Element: the Evidence tab shows its scores, its crop
    beside its type's and its runner-up's templates (three rows of the sheet) and the relief profile."""
    browser = _browser(app)
    listed = set(browser.review._labels.values())
    chosen = max((d for d in app.session.elements() if d.id in listed and d.wall is not None and d.alternatives),
                 key=lambda d: d.score)
    page.get_by_role("tab", name="Review").click()
    _choose_element(page, browser, chosen.id)
    page.get_by_role("tab", name="Evidence").click()
    page.get_by_text("ρ_D", exact=False).first.wait_for(timeout=20_000)
    _until(lambda: page.evaluate("Math.max(...[...document.images].map(i => i.naturalHeight))") >= 3 * 168,
           "the sheet of scan and template images")
    assert page.locator(".js-plotly-plot").count() >= 1, "the relief profile"
    _picture(page, "evidence")
    assert browser.evidence.sheet.visible
    page.get_by_role("tab", name="Review").click()


def _wall_shown(browser) -> str | None:
    return browser.view.view.wall["id"] if browser.view.view.mode == "wall" else None


def test_the_queue_walks_every_proposal_across_walls_one_click_each(app: App, page) -> None:
    """All walls listed (the queue), the wall view following the proposal: Confirm or Reject once per proposal,
    each clicked where it is, without scrolling; the walls visited in the queue's order."""
    browser = _browser(app)
    page.get_by_role("tab", name="Walls").click()
    page.get_by_role("combobox", name="Wall", exact=True).click()
    page.get_by_role("option", name="all walls", exact=True).click()
    page.get_by_role("tab", name="Review").click()
    page.get_by_role("button", name="Wall", exact=True).click()
    _until(lambda: browser.wall is None and browser.view.view.mode == "wall", "the queue over all walls")
    page.get_by_role("button", name="Whole wall").wait_for(timeout=20_000)  # the wall view's controls shown
    expected = [d.id for d in queue(app.session.elements(), QueueFilter())]
    total, reviewed = len(app.session.elements()), len(app.session.elements()) - len(expected)
    assert len({app.session.review.get(e).wall for e in expected}) >= 2
    visited, walls_seen = [], []
    for k, _ in enumerate(expected):
        _until(lambda: browser.review.selected is not None, "a proposal selected")
        visited.append(browser.review.selected)
        if k:  # the view follows the selection once it has drawn the wall (or the 3-D view of no wall)
            wanted = app.session.review.get(browser.review.selected).wall
            _until(lambda: _wall_shown(browser) == wanted, f"the view of {wanted or 'no wall'}")
        walls_seen.append(_wall_shown(browser))
        button = _settled_box(page.get_by_role("button", name="Reject" if k % 3 == 2 else "Confirm", exact=True))
        assert button["y"] + button["height"] < VIEWPORT["height"], "reachable without scrolling"
        page.mouse.click(button["x"] + button["width"] / 2, button["y"] + button["height"] / 2)
        page.get_by_text(f"{reviewed + k + 1} of {total} reviewed", exact=False).first.wait_for(timeout=30_000)
    assert visited == expected, "the least certain first, across walls"
    # the wall view follows the queue; a free-standing proposal (no wall) is shown in 3-D, then the wall view again
    # (the first was selected before the reviewer chose the wall view: that choice holds, on some wall)
    followed = [app.session.review.get(e).wall for e in expected]
    assert walls_seen[1:] == followed[1:] and None in followed[1:], "the wall view followed the queue"
    assert all(d.status != "proposed" for d in app.session.elements())
    assert page.evaluate("window.scrollY") == 0


def test_the_reviewer_is_remembered_by_the_browser(app: App, page) -> None:
    page.reload()
    page.get_by_text("Reviewing as vera").wait_for(timeout=20_000)
    assert page.get_by_text("Who is reviewing?").count() == 0
    _until(lambda: len([c for c in list(app.clients.values()) if c.reviewer == "vera"]) >= 1, "vera again")


def test_a_large_section_waits_until_the_reviewer_asks_for_it(app: App, page, monkeypatch) -> None:
    """The first picture is the small shared preview; a section over the limit is sent on request."""
    from app.panels import view

    browser = _browser(app)
    monkeypatch.setattr(view, "DETAIL_POINTS", 1_000)
    page.get_by_role("button", name="3-D", exact=True).click()
    page.get_by_text("Cut open", exact=True).click()  # a page just loaded: the folder is closed
    button = page.get_by_role("button", name="Load every point of the section")
    button.wait_for(timeout=20_000)
    client = browser.client.client_id
    handles = app.project_panel.handles
    assert not any(client in h.fine for h in handles), "no fine points before they are asked for"
    button.click()
    _until(lambda: all(client in h.fine for h in handles), "the section's fine points sent")


def _room_faces(storey: str, room: str, x0: float, z: float) -> list[dict]:
    """The four inner faces of a 4 × 4 m room with its south-west corner at (x0, 0, z)."""
    corners = [(x0, 0.0), (x0 + 4, 0.0), (x0 + 4, 4.0), (x0, 4.0)]
    faces = []
    for k, (start, end) in enumerate(zip(corners, corners[1:] + corners[:1])):
        u = np.subtract(end, start) / 4.0
        faces.append({"id": f"{storey}{room}-{k}", "storey": storey, "room": f"{storey}-{room}",
                      "origin": [start[0], start[1], z], "u": [u[0], u[1], 0.0], "v": [0.0, 0.0, 1.0],
                      "normal": [-u[1], u[0], 0.0], "width": 4.0, "height": 2.7, "openings": []})
    return faces


def test_a_multi_room_building_opens_on_its_ground_floor_and_each_place(tmp_path, page) -> None:
    """Two storeys of two rooms: the plan shows the ground floor's faces and opens one by a click; choosing an
    upper room closes the plan and the section box around it."""
    from pipeline.io.ply import write_ply
    from pipeline.project import create_project

    rng = np.random.default_rng(0)
    points = rng.uniform((0, 0, 0), (8, 4, 5.7), (20_000, 3)).astype(np.float32)
    write_ply(tmp_path / "scan.ply", points, rng.integers(0, 255, (20_000, 3)).astype(np.uint8))
    project = create_project(tmp_path / "building", [tmp_path / "scan.ply"])[0]
    app = App(project, port=_free_port(), point_budget=10_000)
    try:
        walls = [*_room_faces("S1", "R1", 0.0, 0.0), *_room_faces("S1", "R2", 4.0, 0.0),
                 *_room_faces("S2", "R1", 0.0, 3.0), *_room_faces("S2", "R2", 4.0, 3.0)]
        app.session.walls = {w["id"]: w for w in walls}
        context = page.context.browser.new_context(viewport=VIEWPORT)  # the module's Chromium, a fresh profile
        fresh = context.new_page()
        _sign_in(fresh, app.url, "olga")
        browser = _browser(app, "olga")
        app._changed(None)
        fresh.get_by_role("button", name="Plan", exact=True).click()
        _until(lambda: browser.view.view.mode == "plan", "the plan view")
        faces = app._plan_faces(browser)
        assert {app.session.walls[f.wall]["storey"] for f in faces} == {"S1"} and len(faces) == 8
        time.sleep(2.0)
        face = next(f for f in faces if f.wall == "S1R2-0")
        quarter = face.start + (face.end - face.start) / 4
        box = fresh.locator("canvas[data-engine^='three.js']").bounding_box()
        x, y = _pixel_of(browser, quarter - app.centre_world, (box["width"], box["height"]))
        fresh.mouse.click(box["x"] + x, box["y"] + y)
        _until(lambda: browser.view.view.wall is not None and browser.view.view.wall["id"] == "S1R2-0",
               "the clicked face's wall view")
        fresh.get_by_role("button", name="Plan", exact=True).click()
        fresh.get_by_role("tab", name="Walls").click()
        fresh.get_by_role("combobox", name="Place", exact=True).click()
        fresh.get_by_role("option", name="S2 · S2-R1", exact=True).click()
        _until(lambda: {f.wall for f in app._plan_faces(browser)} == {f"S2R1-{k}" for k in range(4)},
               "the upper room's plan")
        section = browser.view.section()
        assert section is not None
        assert section.low[2] == pytest.approx(2.7, abs=0.06) and section.high[2] == pytest.approx(5.2, abs=0.06)
        assert section.high[0] == pytest.approx(4.3, abs=0.06), "the box closed around the room"
        context.close()
    finally:
        app.stop()


def test_a_reviewer_corrects_a_free_standing_box_by_its_typed_fields(app: App, page) -> None:
    """Review → Element: a free-standing object (on the floor), Free-standing box: its centre, yaw and sides
    typed, Apply box: the server holds the typed box (its bottom where it stood), the journal the resize, and the
    transform handle stands at the new centre, turned by the new yaw."""
    standing = min((d for d in app.session.elements() if d.wall is None and d.box is not None), key=lambda d: d.id)
    assert standing.box is not None
    browser = _browser(app)
    page.set_viewport_size({"width": VIEWPORT["width"], "height": 1800})  # the whole panel in view
    _click(page, page.get_by_role("tab", name="Review"))
    if not page.get_by_role("combobox", name="Status", exact=True).is_visible():
        _click(page, page.get_by_text("Filter", exact=True))
    _click(page, page.get_by_role("combobox", name="Status", exact=True))
    _click(page, page.get_by_role("option", name="all", exact=True))  # a decided object's box is corrected too
    _until(lambda: browser.review._filter.status == "all", "the filter admits every status")
    _choose_element(page, browser, standing.id)
    _click(page, page.get_by_text("Free-standing box", exact=True).first)
    fields = browser.review.box_fields
    _until(lambda: fields.sides[1].value == pytest.approx(standing.box.size[1] * 1000, abs=0.1),
           "the fields show the selected box")
    bottom = standing.box.center[2] - standing.box.size[2] / 2
    x, y = round(standing.box.center[0] + 0.05, 3), round(standing.box.center[1] - 0.04, 3)
    yaw = round((standing.box.yaw_deg + 180.0 + 12.5) % 360.0 - 180.0, 1)
    sides = (round(standing.box.size[0] * 1000) + 40, round(standing.box.size[1] * 1000) + 30, 1234)
    typed = (("Centre x (m)", fields.x, x), ("Centre y (m)", fields.y, y), ("Yaw (°)", fields.yaw_deg, yaw),
             ("Box x (mm)", fields.sides[0], sides[0]), ("Box y (mm)", fields.sides[1], sides[1]),
             ("Box height (mm)", fields.sides[2], sides[2]))
    for name, field, value in typed:
        entry = page.locator(f"xpath=(//*[normalize-space(text())='{name}'])[1]/following::input[1]")
        entry.fill(str(value), timeout=90_000)
        entry.press("Enter", timeout=90_000)
        _until(lambda field=field, value=value: field.value == pytest.approx(value), f"{name} reached the server")
    before = len(app.session.store.decisions())
    _click(page, page.get_by_role("button", name="Apply box").first)
    _until(lambda: len(app.session.store.decisions()) > before, "the correction journalled")
    held = app.session.review.get(standing.id).box
    assert held is not None
    assert held.center == pytest.approx((x, y, bottom + 1.234 / 2), abs=1e-3), "moved in plan, standing where it stood"
    assert held.size == pytest.approx((sides[0] / 1000, sides[1] / 1000, 1.234), abs=1e-4)
    assert held.yaw_deg == pytest.approx(yaw, abs=1e-6)
    last = app.session.store.decisions()[-1]
    assert (last.reviewer, last.action, last.element) == ("vera", "resize", standing.id)
    assert last.after is not None and last.after["box"] == held.model_dump(mode="json")
    handle = browser.review.box_handle  # moved by the redraw that follows the decision
    _until(lambda: np.allclose(np.asarray(handle.position) + app.centre_world, held.center, atol=1e-3),
           "the handle at the new centre")
    assert rotation_yaw(handle.wxyz) == pytest.approx(yaw, abs=0.01)
    time.sleep(3.0)  # the redrawn box reaches the canvas
    _picture(page, "free-standing-box")
    page.set_viewport_size(VIEWPORT)
