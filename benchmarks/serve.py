"""Review-app benchmarks (issue: browser review app), on the bundled example building (11 M points).

Targets: `asis serve` ready (answers HTTP) < 5 s; first rendered frame in headless Chromium < 10 s after the
page is opened; a review click stored in `review.sqlite` and reflected in the page < 200 ms; the server's
memory with the example loaded is printed. Each figure is printed with its ratio to the target.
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

import numpy as np

CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync"]
CLICKS = 15


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _rss_mb(pid: int) -> float:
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


def _serve(folder: Path, port: int, budget: int) -> subprocess.Popen:
    """`asis serve`, returned once it prints its URL (the scene and the GUI are built by then)."""
    server = subprocess.Popen([sys.executable, "-m", "app.cli", "serve", str(folder), "--port", str(port),
                               "--point-budget", str(budget)], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                              text=True)
    for line in server.stdout:  # type: ignore[union-attr]
        if "serving" in line:
            return server
    raise RuntimeError("asis serve ended before printing its URL")


def review_app(folder: Path, budget: int = 2_000_000) -> None:
    from playwright.sync_api import sync_playwright

    print("\n== review app on the example building ==")
    project = _project(folder)
    points = sum(s.points for s in project.record.scans)
    shutil.rmtree(project.folder / "cache" / "preview", ignore_errors=True)
    for start in ("cold", "warm"):  # cold: the preview is computed and cached; warm: read from the cache
        port = _free_port()
        started = time.perf_counter()
        server = _serve(project.folder, port, budget)
        ready = time.perf_counter() - started
        print(f"asis serve ready ({start}): {ready:.2f} s for {points:,} points, {budget:,}-point preview "
              f"(target < 5 s: {ready / 5:.2f}×); server {_rss_mb(server.pid):.0f} MB RSS")
        if start == "cold":
            server.terminate()
            server.wait(timeout=30)
    url = f"http://127.0.0.1:{port}"
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=CHROMIUM_FLAGS)
            page = browser.new_page(viewport={"width": 1000, "height": 1400})
            opened = time.perf_counter()
            page.goto(url)
            first_frame = _first_frame(page, opened)
            print(f"first rendered frame in headless Chromium: {first_frame:.2f} s (target < 10 s: "
                  f"{first_frame / 10:.2f}×)")
            page.get_by_text("Who is reviewing?").wait_for(timeout=30_000)
            page.locator("xpath=//*[normalize-space(text())='Your name']/following::input[1]").fill("bench")
            page.get_by_role("button", name="Start reviewing").click()
            page.get_by_text("0 confirmed").wait_for(timeout=30_000)
            proposals = len(json.loads((project.folder / "detections.json").read_text())["detections"])
            stored, shown = _click_latencies(page, project.folder / "review.sqlite", proposals)
            print(f"review click (Confirm, {CLICKS}×): stored in the journal median {statistics.median(stored):.0f} ms "
                  f"(max {max(stored):.0f}), reflected in the page median {statistics.median(shown):.0f} ms "
                  f"(max {max(shown):.0f}); target < 200 ms: {statistics.median(shown) / 200:.2f}×")
            print(f"server memory with a browser connected and the example under review: "
                  f"{_rss_mb(server.pid):.0f} MB RSS")
            browser.close()
    finally:
        server.terminate()
        server.wait(timeout=30)


def _first_frame(page, opened: float) -> float:
    """Seconds from opening the page until the 3-D canvas shows the scans (not a blank clear colour)."""
    import cv2

    canvas = page.locator("canvas[data-engine^='three.js']")
    canvas.wait_for(timeout=60_000)
    box = canvas.bounding_box()
    while time.perf_counter() - opened < 120:
        shot = page.screenshot(clip=box, timeout=120_000)  # the page, not the element: no wait for stability
        image = cv2.imdecode(np.frombuffer(shot, np.uint8), cv2.IMREAD_COLOR)
        if image is not None and len(np.unique(image.reshape(-1, 3)[::7], axis=0)) > 200:
            return time.perf_counter() - opened
        time.sleep(0.05)
    raise TimeoutError("the canvas stayed blank for 120 s")


_CLICK_AND_WAIT = """async (expected) => {
    const button = [...document.querySelectorAll('button')].find(b => b.textContent.trim() === 'Confirm');
    const clicked = performance.timeOrigin + performance.now();
    button.click();
    await new Promise(resolve => {
        const seen = () => document.body.innerText.includes(expected);
        if (seen()) { resolve(); return; }
        const observer = new MutationObserver(() => { if (seen()) { observer.disconnect(); resolve(); } });
        observer.observe(document.body, {subtree: true, childList: true, characterData: true});
    });
    return [clicked, performance.timeOrigin + performance.now() - clicked];
}"""
"""Timed in the page (a Playwright click waits for the layout to settle first, two frames, which under software
WebGL would be measured instead): from the click event to the DOM showing the new count."""


def _click_latencies(page, journal: Path, proposals: int) -> tuple[list[float], list[float]]:
    """Per Confirm click: ms until the decision is in the journal (its timestamp), and until the page shows it."""
    stored, shown = [], []
    db = sqlite3.connect(f"file:{journal}?mode=ro", uri=True)
    for k in range(1, CLICKS + 1):
        clicked_ms, reflected_ms = page.evaluate(_CLICK_AND_WAIT, f"{proposals - k} proposed, {k} confirmed")
        at = db.execute("SELECT at FROM decisions ORDER BY seq DESC LIMIT 1").fetchone()[0]
        stored.append(datetime.fromisoformat(at).timestamp() * 1000 - clicked_ms)
        shown.append(reflected_ms)
        page.wait_for_timeout(300)  # a reviewer looks before the next click
    db.close()
    return stored, shown
