"""Review-app benchmarks (issue: browser review app), on the bundled example building (11 M points).

Targets: `asis serve` ready (answers HTTP) < 5 s; first rendered frame in headless Chromium < 10 s after the
page is opened; a review click stored in `review.sqlite` and reflected in the page < 200 ms; the server's
memory with the example loaded is printed; a decision journaled within 100 ms of its click reaching the server,
at the default preview budget (issue 14). Each figure is printed with its ratio to the target.
"""

from __future__ import annotations

import json
import shutil
import socket
import sqlite3
import statistics
import subprocess
import sys
import time
from datetime import datetime
from pathlib import Path

from pipeline.decimate import DEFAULT_POINT_BUDGET

CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync"]
CLICKS = 15
LOOK_MS = 1000
"""A reviewer looks at the next proposal before the next click."""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def _project(folder: Path):
    from examples.building import generate_example
    from pipeline.project import is_project, open_project

    project_folder = folder / "seed-0"
    project = open_project(project_folder) if is_project(project_folder) else generate_example(project_folder, seed=0)
    if not (project.folder / "detections.json").is_file():
        subprocess.run([sys.executable, "-m", "app.cli", "detect", str(project.folder)], check=True,
                       stdout=subprocess.DEVNULL)
    (project.folder / "review.sqlite").unlink(missing_ok=True)
    for suffix in ("-wal", "-shm"):
        (project.folder / f"review.sqlite{suffix}").unlink(missing_ok=True)
    return project


def serve_process(folder: Path, port: int, budget: int) -> subprocess.Popen:
    """`asis serve`, returned once it prints its URL (the scene and the GUI are built by then)."""
    server = subprocess.Popen([sys.executable, "-m", "app.cli", "serve", str(folder), "--port", str(port),
                               "--point-budget", str(budget)], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                              text=True)
    for line in server.stdout:  # type: ignore[union-attr]
        if "serving" in line:
            return server
    raise RuntimeError("asis serve ended before printing its URL")


def review_app(folder: Path, budget: int = DEFAULT_POINT_BUDGET) -> None:
    from playwright.sync_api import sync_playwright

    print("\n== review app on the example building ==")
    project = _project(folder)
    points = sum(s.points for s in project.record.scans)
    shutil.rmtree(project.folder / "cache" / "preview", ignore_errors=True)
    for start in ("cold", "warm"):  # cold: a budget served for the first time; warm: the preview cached
        port = free_port()
        started = time.perf_counter()
        server = serve_process(project.folder, port, budget)
        ready = time.perf_counter() - started
        print(f"asis serve ready ({start}): {ready:.2f} s for {points:,} points, {budget:,}-point preview "
              f"(target < 5 s: {ready / 5:.2f}×); server {rss_mb(server.pid):.0f} MB RSS")
        if start == "cold":
            server.terminate()
            server.wait(timeout=30)
    url = f"http://127.0.0.1:{port}"
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=CHROMIUM_FLAGS)
            page = browser.new_page(viewport={"width": 1000, "height": 1400})
            page.add_init_script(_RECORD_FIRST_POINTS_DRAW)
            opened = time.time()
            page.goto(url)
            first_frame = _first_frame(page, opened)
            print(f"first rendered frame in headless Chromium: {first_frame:.2f} s (target < 10 s: "
                  f"{first_frame / 10:.2f}×)")
            page.get_by_text("Who is reviewing?").wait_for(timeout=30_000)
            page.locator("xpath=//*[normalize-space(text())='Your name']/following::input[1]").fill("bench")
            page.get_by_role("button", name="Start reviewing").dispatch_event("click")  # no wait for frames
            page.get_by_text("0 confirmed").wait_for(timeout=30_000)
            proposals = len(json.loads((project.folder / "detections.json").read_text())["detections"])
            print(f"the whole preview first drawn at {_full_preview_frame(page, opened):.1f} s (the building shows "
                  "from the first frame; the rest of the preview streams in behind it)")
            times = _click_latencies(page, project.folder / "review.sqlite", proposals)
            figures = {k: (statistics.median(v), max(v)) for k, v in times.items()}
            print(f"review click (Confirm, {CLICKS}×), median (max): stored in the journal "
                  f"{figures['stored'][0]:.0f} ms ({figures['stored'][1]:.0f}), the update back in the page "
                  f"{figures['answered'][0]:.0f} ms ({figures['answered'][1]:.0f}) — target < 200 ms: "
                  f"{figures['answered'][0] / 200:.2f}× —, shown {figures['shown'][0]:.0f} ms "
                  f"({figures['shown'][1]:.0f}) after the software-WebGL frame in progress")
            print(f"server memory with a browser connected and the example under review: "
                  f"{rss_mb(server.pid):.0f} MB RSS")
            browser.close()
    finally:
        server.terminate()
        server.wait(timeout=30)


_RECORD_FIRST_POINTS_DRAW = """(() => {
    for (const context of [WebGLRenderingContext, WebGL2RenderingContext]) {
        const draw = context.prototype.drawArrays;
        context.prototype.drawArrays = function (mode, first, count) {
            if (mode === this.POINTS && count >= 1000) {
                const now = performance.timeOrigin + performance.now();
                if (window.__firstPointsDraw === undefined) window.__firstPointsDraw = now;
                if (!(count <= window.__largestPointsDraw)) {
                    window.__largestPointsDraw = count;
                    window.__largestAt = now;
                }
            }
            return draw.call(this, mode, first, count);
        };
    }
    // viser's websocket lives in a worker that posts each batch of messages to the page
    const Worker = window.Worker;
    window.Worker = function (...args) {
        const worker = new Worker(...args);
        worker.addEventListener("message", () => {
            if (window.__firstMessageAfterClick === null) {
                window.__firstMessageAfterClick = performance.timeOrigin + performance.now();
            }
        });
        return worker;
    };
    window.Worker.prototype = Worker.prototype;
})();"""
"""Chromium tells when the scans are first drawn: the first WebGL draw of a thousand points or more (a
screenshot would wait for frames of its own, and under software WebGL a frame of 2 M points takes seconds)."""


def _first_frame(page, opened_epoch: float) -> float:
    """Seconds from opening the page until the 3-D view first draws the scan preview."""
    page.wait_for_function("window.__firstPointsDraw !== undefined", timeout=120_000, polling=50)
    return page.evaluate("window.__firstPointsDraw") / 1000 - opened_epoch


def _full_preview_frame(page, opened_epoch: float, settle_s: float = 8.0) -> float:
    """Seconds from opening the page until its largest point cloud was first drawn (once no larger one has
    come for `settle_s`)."""
    largest, since = 0, time.time()
    while time.time() - since < settle_s and time.time() - opened_epoch < 180:
        now = page.evaluate("window.__largestPointsDraw")
        if now != largest:
            largest, since = now, time.time()
        page.wait_for_timeout(250)
    return page.evaluate("window.__largestAt") / 1000 - opened_epoch


_CLICK_AND_WAIT = """async (expected) => {
    const button = [...document.querySelectorAll('button')].find(b => b.textContent.trim() === 'Confirm');
    window.__firstMessageAfterClick = null;
    const clicked = performance.timeOrigin + performance.now();
    button.click();
    await new Promise(resolve => {
        const seen = () => document.body.innerText.includes(expected);
        if (seen()) { resolve(); return; }
        const observer = new MutationObserver(() => { if (seen()) { observer.disconnect(); resolve(); } });
        observer.observe(document.body, {subtree: true, childList: true, characterData: true});
    });
    const shown = performance.timeOrigin + performance.now();
    return [clicked, window.__firstMessageAfterClick - clicked, shown - clicked];
}"""
"""Timed in the page (a Playwright click waits for the layout to settle first, two frames, which under software
WebGL would be measured instead): from the click event to the server's first answer arriving, and to the DOM
showing the new count (which waits for the frame being drawn)."""


def _click_latencies(page, journal: Path, proposals: int) -> dict[str, list[float]]:
    """Per Confirm click, ms until: the decision is in the journal (its timestamp), the server's update reaches
    the page, the page shows it."""
    times: dict[str, list[float]] = {"stored": [], "answered": [], "shown": []}
    db = sqlite3.connect(f"file:{journal}?mode=ro", uri=True)
    for k in range(1, CLICKS + 1):
        clicked_ms, answered_ms, shown_ms = page.evaluate(_CLICK_AND_WAIT, f"{proposals - k} proposed, {k} confirmed")
        at = db.execute("SELECT at FROM decisions ORDER BY seq DESC LIMIT 1").fetchone()[0]
        times["stored"].append(datetime.fromisoformat(at).timestamp() * 1000 - clicked_ms)
        times["answered"].append(answered_ms)
        times["shown"].append(shown_ms)
        page.wait_for_timeout(LOOK_MS)
    db.close()
    return times


def decision_latency(folder: Path, budget: int = DEFAULT_POINT_BUDGET) -> None:
    """Server side, the app in this process: from a Confirm click's message reaching the server (viser's
    websocket handler) to its decision's time in the journal, and to the page showing the new count."""
    from playwright.sync_api import sync_playwright
    from viser import _messages

    from app.server import App

    print(f"\n== review decisions, server side, {budget:,}-point preview ==")
    project = _project(folder)
    app = App(project, port=free_port(), point_budget=budget)
    arrivals: list[float] = []

    def connected(client) -> None:
        client._websock_connection.register_handler(_messages.GuiUpdateMessage,
                                                    lambda _client, _message: arrivals.append(time.time()))

    app.server.on_client_connect(connected)
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=CHROMIUM_FLAGS)
            page = browser.new_page(viewport={"width": 1280, "height": 800})
            page.add_init_script(_RECORD_FIRST_POINTS_DRAW)
            page.goto(app.url)
            page.get_by_text("Who is reviewing?").wait_for(timeout=60_000)
            page.locator("xpath=//*[normalize-space(text())='Your name']/following::input[1]").fill("bench")
            page.get_by_role("button", name="Start reviewing").dispatch_event("click")
            page.get_by_text("0 confirmed").wait_for(timeout=60_000)
            page.wait_for_timeout(5000)  # the first budget drawn, the fine part (if any) on its way
            proposals = len(app.session.elements())
            stored, answered, seen = [], [], []
            for k in range(1, CLICKS + 1):
                _, answered_ms, shown_ms = page.evaluate(_CLICK_AND_WAIT, f"{proposals - k} proposed, {k} confirmed")
                decision = app.session.store.decisions()[-1]
                at = datetime.fromisoformat(decision.at).timestamp()
                arrived = max(t for t in arrivals if t <= at + 1e-3)
                stored.append(max(0.0, (at - arrived) * 1000))  # the journal keeps whole milliseconds
                answered.append(answered_ms)
                seen.append(shown_ms)
                page.wait_for_timeout(LOOK_MS)
            browser.close()
    finally:
        app.stop()
    shown = sum(len(h.parts[0]) for h in app.project_panel.handles)
    print(f"first budget: {shown:,} shared points; a section's fine part is sent unasked up to "
          f"{_detail_limit():,} points")
    print(f"click reached the server → decision in the journal ({CLICKS}×): median {statistics.median(stored):.1f} ms,"
          f" max {max(stored):.1f} ms (target < 100 ms: median {statistics.median(stored) / 100:.3f}×, worst "
          f"{max(stored) / 100:.2f}×); journal times are "
          "whole milliseconds")
    print(f"click in the page → the server's update back: median {statistics.median(answered):.0f} ms (max "
          f"{max(answered):.0f}); → the page showing it: median {statistics.median(seen):.0f} ms (max {max(seen):.0f})"
          " under software WebGL")


def _detail_limit() -> int:
    from app.panels.view import DETAIL_POINTS

    return DETAIL_POINTS
