"""Pipeline panel: the detection parameters with the paper's defaults, Run on all walls or on one, progress,
Cancel.

The run happens on a worker thread (viser's callbacks must return quickly); its states are
queued → running → done | failed | cancelled, shown with the current stage and a progress bar.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Literal

import viser

from app.panels import ORDER
from pipeline.errors import AsisError, Cancelled
from pipeline.models import DetectParams
from pipeline.progress import Progress

JobState = Literal["idle", "queued", "running", "done", "failed", "cancelled"]


class PipelineJob:
    """One detection run at a time, off the event thread."""

    def __init__(self, work: Callable[[DetectParams, Progress, str | None], str],
                 on_state: Callable[[JobState, str, float], None]):
        self._work, self._on_state = work, on_state
        self._progress: Progress | None = None
        self._thread: threading.Thread | None = None
        self.state: JobState = "idle"

    def start(self, params: DetectParams, wall: str | None = None) -> bool:
        """Run on every wall, or on `wall` only; False when a run is already going."""
        if self._thread is not None and self._thread.is_alive():
            return False
        self._progress = Progress(lambda stage, fraction: self._on_state("running", stage, fraction))
        self._set("queued", "starting", 0.0)
        self._thread = threading.Thread(target=self._run, args=(params, wall), daemon=True)
        self._thread.start()
        return True

    def cancel(self) -> None:
        if self._progress is not None:
            self._progress.cancel()

    def wait(self, timeout: float | None = None) -> None:
        if self._thread is not None:
            self._thread.join(timeout)

    def _run(self, params: DetectParams, wall: str | None) -> None:
        assert self._progress is not None
        self._set("running", "walls", 0.0)
        try:
            summary = self._work(params, self._progress, wall)
        except Cancelled:
            self._set("cancelled", "cancelled", 0.0)
        except AsisError as error:
            self._set("failed", str(error), 0.0)
        else:
            self._set("done", summary, 1.0)

    def _set(self, state: JobState, text: str, fraction: float) -> None:
        self.state = state
        self._on_state(state, text, fraction)


def populate_pipeline(gui: viser.GuiApi, job_work: Callable[[DetectParams, Progress, str | None], str],
                      chosen_wall: Callable[[viser.ClientHandle], str | None]) -> PipelineJob:
    """`chosen_wall(client)` is the wall that browser works on (Run on this wall), None if it chose none."""
    with gui.add_folder("Pipeline", order=ORDER["Pipeline"]):
        canny = gui.add_number("Canny stop", DetectParams().canny_stop, min=0.01, max=1.0, step=0.01)
        rho_depth = gui.add_number("min ρ_D", DetectParams().min_rho_depth, min=0.0, max=1.0, step=0.05)
        rho_colour = gui.add_number("min ρ_C", DetectParams().min_rho_colour, min=0.0, max=1.0, step=0.05)
        run = gui.add_button("Run on all walls")
        run_one = gui.add_button("Run on this wall", hint="the wall chosen in the Workspace panel")
        cancel = gui.add_button("Cancel", disabled=True)
        bar = gui.add_progress_bar(0.0, visible=False)
        status = gui.add_markdown("idle")

    def on_state(state: JobState, text: str, fraction: float) -> None:
        bar.visible = state in ("queued", "running")
        bar.value = 100.0 * fraction
        status.content = f"**{state}**: {text}"
        cancel.disabled = state not in ("queued", "running")
        run.disabled = run_one.disabled = state in ("queued", "running")

    job = PipelineJob(job_work, on_state)

    @run.on_click
    def _(_: viser.GuiEvent) -> None:
        job.start(DetectParams(canny_stop=float(canny.value), min_rho_depth=float(rho_depth.value),
                               min_rho_colour=float(rho_colour.value)))

    @run_one.on_click
    def _(event: viser.GuiEvent) -> None:
        wall = None if event.client is None else chosen_wall(event.client)
        if wall is None:
            if event.client is not None:
                event.client.add_notification("Choose a wall", "in the Workspace panel, then Run on this wall",
                                              auto_close_seconds=4.0)
            return
        job.start(DetectParams(canny_stop=float(canny.value), min_rho_depth=float(rho_depth.value),
                               min_rho_colour=float(rho_colour.value)), wall)

    @cancel.on_click
    def _(_: viser.GuiEvent) -> None:
        job.cancel()

    return job
