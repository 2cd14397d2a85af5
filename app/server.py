"""The one owner of the viser server: builds the GUI, sends the scene, keeps per-client sessions.

Security: binds to 127.0.0.1 unless told otherwise, and refuses viser's public share tunnel (any browser
could otherwise open the project to the internet through an external relay).
"""

from __future__ import annotations

import logging
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import viser

from app import scene
from app.panels.export import populate_export
from app.panels.metrics import MetricsPanel
from app.panels.pipeline import populate_pipeline
from app.panels.project import bind_scans, populate_project
from app.panels.review import ReviewPanel
from app.review import Review
from app.store import ReviewStore
from pipeline import atomic
from pipeline.bim.ifc import build_ifc, write_ifc
from pipeline.bim.usd import write_usd
from pipeline.errors import AsisError
from pipeline.evaluate import TruthFile, evaluate, read_json_model
from pipeline.library import load_library
from pipeline.models import DetectionsFile, DetectParams
from pipeline.progress import Progress
from pipeline.project import Project
from pipeline.run import detect
from pipeline.wallcache import cached_wall_set, project_walls

log = logging.getLogger(__name__)


class _LocalOnlyServer(viser.ViserServer):
    """A ViserServer whose share-URL request (sent by any connected browser) is refused."""

    def request_share_url(self, verbose: bool = True) -> str | None:
        log.warning("refused a request for a public share URL: asis never opens a tunnel")
        return None


@dataclass
class ClientSession:
    client: viser.ClientHandle
    review: ReviewPanel


class App:
    """The asis browser app on one project."""

    def __init__(self, project: Project, *, host: str = "127.0.0.1", port: int = 8080,
                 point_budget: int = 2_000_000) -> None:
        self.project = project
        self.server = _LocalOnlyServer(host=host, port=port, verbose=False)
        self.server.gui.configure_theme(show_share_button=False, control_width="medium", dark_mode=False)
        self.sessions: dict[int, ClientSession] = {}
        self._lock = threading.Lock()
        self._draw_lock = threading.Lock()
        self.host = host
        self.store = ReviewStore(project.folder / "review.sqlite")
        self.review: Review | None = None
        self.walls: dict[str, dict] = {}
        scans = project.load_scans()
        budget = min(point_budget, sum(s.n_points for s in scans))
        # GUI first: it shares one stream with the scene, and would otherwise wait behind the point clouds.
        folder = populate_project(self.server.gui, project, budget)
        self.job = populate_pipeline(self.server.gui, self._run_pipeline, lambda: sorted(self.walls))
        library = load_library(project.library_folder)
        self.types = library.names
        self.sizes = {e.name: (e.size_mm[0] / 1000, e.size_mm[1] / 1000) for e in library.entries}
        populate_export(self.server.gui, self._export)
        truth_path = project.folder / "truth.json"
        self.truth = read_json_model(truth_path, TruthFile, "truth file") if truth_path.is_file() else None
        self.colouring = "review status"
        self.metrics = MetricsPanel(self.server.gui, self.truth is not None, self._set_colouring)
        centre = scene.scene_centre(scans)
        self.centre = centre
        self.centre_world = centre + project.offset
        handles = scene.add_scans(self.server, scans, point_budget=budget, centre=centre)
        bind_scans(self.server.gui, folder, handles)
        self.server.scene.set_up_direction("+z")
        self._initial_camera = self._overview_camera(scans, centre)
        self._load_existing()
        self.server.on_client_connect(self._connect)
        self.server.on_client_disconnect(self._disconnect)
        self._watching = threading.Event()
        threading.Thread(target=self._watch, daemon=True).start()

    @property
    def url(self) -> str:
        host = "127.0.0.1" if self.host in ("127.0.0.1", "localhost") else self.host
        return f"http://{host}:{self.server.get_port()}"

    def _overview_camera(self, scans: list, centre: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Eye height at one end of the longer horizontal axis, looking along it: a corridor seen from inside."""
        high = np.max([s.xyz.max(axis=0) for s in scans], axis=0) - centre
        long_axis = int(np.argmax(high[:2]))
        position = np.zeros(3)
        position[long_axis] = -0.9 * high[long_axis]
        position[2] = 1.6 - float(centre[2]) if high[2] > 1.0 else high[2]
        look_at = -position * np.array([1.0, 1.0, 0.0])
        look_at[2] = position[2] - 0.2
        return position, look_at

    def _load_existing(self) -> None:
        """Walls from the cache and proposals from detections.json, when a run was made before."""
        wall_set = cached_wall_set(self.project)
        if wall_set is not None:
            self._show_walls(wall_set)
        detections = self.project.folder / "detections.json"
        if detections.is_file():
            document = read_json_model(detections, DetectionsFile, "detections file")
            self.walls = {w["id"]: w for w in document.walls}  # type: ignore[attr-defined]
            self.review = Review(self.store, document.detections, document.walls)  # type: ignore[attr-defined]
            self._draw_detections()

    def _show_walls(self, wall_set) -> None:
        for image in wall_set.images:
            scene.add_wall(self.server, image.record.contract(), image.rgb, self.centre_world)

    def _run_pipeline(self, params: DetectParams, progress: Progress, wall: str | None = None) -> str:
        wall_set, _ = project_walls(self.project, progress)
        self._show_walls(wall_set)
        library = load_library(self.project.library_folder)
        run = detect(wall_set, library, params, walls=None if wall is None else [wall], progress=progress)
        proposals = list(run.detections)
        if wall is not None and self.review is not None:  # the other walls keep their proposals
            proposals += [d for d in self.review.proposals() if d.wall != wall]
        document = run.document(params, library).model_copy(update={
            "walls": [image.record.contract() for image in wall_set.images], "detections": proposals})
        atomic.write_text(self.project.folder / "detections.json", document.model_dump_json(indent=1) + "\n")
        with self._lock:
            self.walls = {w["id"]: w for w in document.walls}
            if self.review is None:
                self.review = Review(self.store, proposals, document.walls)
            else:
                self.review.rebase(proposals)
        self._changed(None)
        return f"{len(run.detections)} proposals on {len(run.walls)} walls"

    def _export(self, kind: str) -> tuple[str, bytes]:
        """The confirmed elements as a file for the browser to download: JSON, IFC or USDZ."""
        if self.review is None:
            raise AsisError("nothing to export yet: run the pipeline and confirm detections")
        confirmed = [d for d in self.review.elements() if d.status == "confirmed"]
        walls = list(self.walls.values())
        name = self.project.record.name
        if kind == "json":
            document = DetectionsFile(walls=walls, detections=confirmed)
            return f"{name}-confirmed.json", document.model_dump_json(indent=1).encode()
        with tempfile.TemporaryDirectory() as folder:
            path = Path(folder) / f"{name}-confirmed.{'ifc' if kind == 'ifc' else 'usdz'}"
            library = load_library(self.project.library_folder)
            if kind == "ifc":
                write_ifc(path, build_ifc(walls, confirmed, library, project_name=name))
            else:
                write_usd(path, walls, confirmed, library, project_name=name)
            return path.name, path.read_bytes()

    def _set_colouring(self, colouring: str) -> None:
        self.colouring = colouring
        self._changed(None)

    def _evaluation(self):
        if self.review is None or self.truth is None:
            return None
        document = DetectionsFile(walls=list(self.walls.values()), detections=self.review.elements())
        return evaluate(document, self.truth)  # proposed and confirmed count; rejected ones do not

    def _draw_detections(self) -> None:
        if self.review is None:
            return
        selected = {s.review.selected for s in list(self.sessions.values())}
        evaluation = self._evaluation()
        self.metrics.show(evaluation)
        self.server.scene.remove_by_name("/detections")  # deleted elements must disappear too
        by_evaluation = self.colouring == "evaluation" and evaluation is not None
        true_ids = {p.detection.id for p in evaluation.pairs} if evaluation is not None else set()
        for detection in self.review.elements():
            wall = self.walls.get(detection.wall)
            if wall is None:
                continue
            colour = None
            if by_evaluation and detection.status != "rejected":
                colour = scene.EVALUATION_COLOURS["tp" if detection.id in true_ids else "fp"]
            scene.add_detection(self.server, detection, wall, self.centre_world, selected=detection.id in selected,
                                colour=colour)
        self.server.scene.remove_by_name("/missed")
        if by_evaluation:
            for k, obj in enumerate(evaluation.missed):
                scene.add_missed(self.server, f"/missed/{k}", obj, self.walls.values(), self.centre_world)

    def _refresh_panels(self) -> None:
        for session in list(self.sessions.values()):
            session.review.refresh()

    def _changed(self, _element: str | None) -> None:
        with self._draw_lock:  # the watcher, the pipeline worker and GUI callbacks all redraw
            self._draw_detections()
            self._refresh_panels()

    def _watch(self) -> None:
        """Decisions written by another server or thread show in every browser within a second."""
        seen = -1
        while not self._watching.wait(0.5):
            review = self.review
            if review is None:
                continue
            review.refresh()
            if review.last_seq != seen:
                seen = review.last_seq
                self._changed(None)

    def _connect(self, client: viser.ClientHandle) -> None:
        panel = ReviewPanel(client, lambda: self.review, self._changed, self.types, self.sizes, self.centre_world)
        panel.refresh()
        with self._lock:
            self.sessions[client.client_id] = ClientSession(client, panel)
        position, look_at = self._initial_camera
        client.camera.position = tuple(position)
        client.camera.look_at = tuple(look_at)
        client.camera.up_direction = (0.0, 0.0, 1.0)

    def _disconnect(self, client: viser.ClientHandle) -> None:
        with self._lock:
            self.sessions.pop(client.client_id, None)

    def stop(self) -> None:
        self._watching.set()
        self.job.cancel()
        self.server.stop()
        self.store.close()
