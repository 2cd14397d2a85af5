"""Pipeline panel: the detection parameters with the paper's defaults, Run on all walls or on one, Learn from
reviews (the type classifier refitted on this project's decisions, the open proposals re-scored), progress,
Cancel.

The run happens on a worker thread (viser's callbacks must return quickly); its states are
queued → running → done | failed | cancelled, shown with the current stage and a progress bar. The worker is
supervised: whatever it raises (ours, or a library's such as `cv2.error`) ends the job `failed` with a message
in the browser and Run enabled again; a bug's traceback goes to the log.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from typing import Literal

import viser

from app.markup import text
from app.project_session import detect_params
from app.session import failure
from pipeline.errors import Cancelled
from pipeline.models import DetectParams
from pipeline.progress import Progress

log = logging.getLogger(__name__)

JobState = Literal["idle", "queued", "running", "done", "failed", "cancelled"]


class PipelineJob:
    """One detection run at a time, off the event thread."""

    def __init__(self, work: Callable[[DetectParams, Progress, str | None], str],
                 on_state: Callable[[JobState, str, float], None]):
        self._work, self._on_state = work, on_state
        self._progress: Progress | None = None
        self._thread: threading.Thread | None = None
        self.state: JobState = "idle"
        self.started_by: viser.ClientHandle | None = None
        """Who started the running (or last) run, e.g. the browser to tell how it ended."""
        self._starting = threading.Lock()

    def start(self, params: DetectParams, wall: str | None = None, *,
              started_by: viser.ClientHandle | None = None, task: Callable[[Progress], str] | None = None) -> bool:
        """Run on every wall, or on `wall` only, or `task` instead (learning from the reviews); False (and
        nothing changed) when a run is already going."""
        with self._starting:  # two browsers pressing Run at once start one run
            if self._thread is not None and self._thread.is_alive():
                return False
            self.started_by = started_by
            self._progress = Progress(lambda stage, fraction: self._on_state("running", stage, fraction))
            self._set("queued", "starting", 0.0)
            self._thread = threading.Thread(target=self._run, args=(params, wall, task), daemon=True)
            self._thread.start()
            return True

    def cancel(self) -> None:
        if self._progress is not None:
            self._progress.cancel()

    def wait(self, timeout: float | None = None) -> None:
        if self._thread is not None:
            self._thread.join(timeout)

    def _run(self, params: DetectParams, wall: str | None, task: Callable[[Progress], str] | None) -> None:
        assert self._progress is not None
        try:
            self._set("running", "walls", 0.0)
            summary = self._work(params, self._progress, wall) if task is None else task(self._progress)
        except Cancelled:
            self._end("cancelled", "cancelled", 0.0)
        except Exception as error:  # whatever the run raised, the job ends and Run comes back
            self._end("failed", failure(error), 0.0)
        else:
            self._end("done", summary, 1.0)

    def _set(self, state: JobState, message: str, fraction: float) -> None:
        self.state = state
        self._on_state(state, message, fraction)

    def _end(self, state: JobState, message: str, fraction: float) -> None:
        """The final state, even when showing it fails (the state then still says the job is over)."""
        try:
            self._set(state, message, fraction)
        except Exception:
            self.state = state
            log.exception("showing the end of a pipeline run failed")


def populate_pipeline(gui: viser.GuiApi, job_work: Callable[[DetectParams, Progress, str | None], str],
                      chosen_wall: Callable[[viser.ClientHandle], str | None],
                      learn: Callable[[Progress], str] | None = None) -> PipelineJob:
    """`chosen_wall(client)` is the wall that browser works on (Run on this wall), None if it chose none;
    `learn(progress)` refits the classifier on the reviews and re-scores the open proposals."""
    canny = gui.add_number("Canny stop", DetectParams().canny_stop, min=0.01, max=1.0, step=0.01)
    rho_depth = gui.add_number("min ρ_D", DetectParams().min_rho_depth, min=0.0, max=1.0, step=0.05)
    rho_colour = gui.add_number("min ρ_C", DetectParams().min_rho_colour, min=0.0, max=1.0, step=0.05)
    run = gui.add_button("Run on all walls")
    run_one = gui.add_button("Run on this wall", hint="the wall chosen in the Workspace panel")
    learning = gui.add_button("Learn from reviews", hint="the type classifier refitted on this project's "
                              "confirmed, relabelled and rejected detections; the open proposals re-scored")
    cancel = gui.add_button("Cancel", disabled=True)
    bar = gui.add_progress_bar(0.0, visible=False)
    status = gui.add_markdown("idle")

    def on_state(state: JobState, message: str, fraction: float) -> None:
        bar.visible = state in ("queued", "running")
        bar.value = 100.0 * fraction  # type: ignore[misc]  # viser 1.1 props hide the setter
        status.content = f"**{state}**: {text(message)}"
        cancel.disabled = state not in ("queued", "running")
        run.disabled = run_one.disabled = learning.disabled = state in ("queued", "running")
        client = job.started_by
        if state == "failed" and client is not None:
            client.add_notification("Run failed", message, color="red", auto_close_seconds=8.0)

    job = PipelineJob(job_work, on_state)

    def start(client: viser.ClientHandle | None, wall: str | None) -> None:
        try:
            params = detect_params(canny.value, rho_depth.value, rho_colour.value)
        except Exception as error:
            if client is not None:
                client.add_notification("Not run", failure(error), color="red", auto_close_seconds=6.0)
            return
        if not job.start(params, wall, started_by=client) and client is not None:
            client.add_notification("Not run", "a run is already going; wait for it or cancel it",
                                    auto_close_seconds=4.0)

    @run.on_click
    def _(event: viser.GuiEvent) -> None:
        start(event.client, None)

    @run_one.on_click
    def _(event: viser.GuiEvent) -> None:
        wall = None if event.client is None else chosen_wall(event.client)
        if wall is None:
            if event.client is not None:
                event.client.add_notification("Choose a wall", "in the Workspace panel, then Run on this wall",
                                              auto_close_seconds=4.0)
            return
        start(event.client, wall)

    @learning.on_click
    def _(event: viser.GuiEvent) -> None:
        if learn is None:
            return
        if not job.start(DetectParams(), started_by=event.client, task=learn) and event.client is not None:
            event.client.add_notification("Not started", "a run is already going; wait for it or cancel it",
                                          auto_close_seconds=4.0)

    @cancel.on_click
    def _(_: viser.GuiEvent) -> None:
        job.cancel()

    return job
