"""The one owner of the viser server: builds the GUI, sends the scene, keeps per-client sessions.

Security: binds to 127.0.0.1 unless told otherwise, and refuses viser's public share tunnel (any browser
could otherwise open the project to the internet through an external relay).
"""

from __future__ import annotations

import logging
import re
import shutil
import tempfile
import threading
from functools import partial
from pathlib import Path

import numpy as np
import viser

from app import scene
from app.panels.export import populate_export
from app.panels.metrics import MetricsPanel
from app.panels.pipeline import populate_pipeline
from app.panels.project import ProjectPanel
from app.panels.review import ReviewPanel
from app.panels.truth import TruthActions, populate_truth_actions
from app.panels.workspace import WorkspacePanel
from app.review import Review
from app.session import Session
from app.store import ReviewStore
from app.truth import from_detections, truth_elements, truth_file
from app.uploads import inside_project, parse_truth, store_image_upload, store_scan_upload
from pipeline import atomic
from pipeline.crop import Crop, wall_crop
from pipeline.decimate import DEFAULT_POINT_BUDGET, cached_preview, voxel_preview
from pipeline.errors import AsisError
from pipeline.evaluate import MATCH_DISTANCE_M, TruthFile, evaluate, read_json_model
from pipeline.library import DEFAULT_LIBRARY, add_image, load_library
from pipeline.models import DetectionsFile, DetectParams
from pipeline.preview import depth_rgb
from pipeline.progress import Progress
from pipeline.project import Project, add_scans, save_project
from pipeline.run import detect
from pipeline.wallcache import cached_wall_set, project_walls
from pipeline.wallimages import WallSet

log = logging.getLogger(__name__)

_FINE_PREVIEW_DEADLINE_S = 5.0


class _LocalOnlyServer(viser.ViserServer):
    """A ViserServer whose share-URL request (sent by any connected browser) is refused."""

    def request_share_url(self, verbose: bool = True) -> str | None:
        log.warning("refused a request for a public share URL: asis never opens a tunnel")
        return None


class ClientSession(Session):
    """A browser's session with its panels and its own scene nodes."""

    workspace: WorkspacePanel
    review: ReviewPanel
    truth: ReviewPanel
    captions: scene.Layer


def _overview_camera(low: np.ndarray, high: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(position, look_at) framing the whole box from above one corner, as point-cloud viewers open: the
    building at a glance; choosing a wall then takes the camera inside, square to it."""
    radius = float(np.linalg.norm(high - low)) / 2
    direction = np.array([-0.55, -0.75, 0.65])
    distance = 1.1 * radius / np.tan(np.deg2rad(25.0))
    return (low + high) / 2 + direction / np.linalg.norm(direction) * distance, (low + high) / 2


class App:
    """The asis browser app on one project."""

    def __init__(self, project: Project, *, host: str = "127.0.0.1", port: int = 8080,
                 point_budget: int = DEFAULT_POINT_BUDGET) -> None:
        self.project = project
        self.server = _LocalOnlyServer(host=host, port=port, verbose=False)
        self.server.gui.configure_theme(show_share_button=False, control_width="medium", dark_mode=False)
        self.sessions: dict[int, ClientSession] = {}
        self._lock = threading.Lock()
        self._draw_lock = threading.RLock()
        self.host = host
        self.point_budget = point_budget
        self.store = ReviewStore(project.folder / "review.sqlite")
        self.review: Review | None = None
        self.truth_review: Review | None = None
        self.walls: dict[str, dict] = {}
        self.wall_set: WallSet | None = None
        self.scans = project.load_scans()
        self.selected_layer = scene.Layer(self.server.scene, "/selected")
        self._outlines_shown: list[scene.Outline] = []
        preview = cached_preview(project, self.scans, point_budget)
        # GUI first: it shares one stream with the scene, and would otherwise wait behind the point clouds.
        self.project_panel = ProjectPanel(self.server.gui, project, sum(len(i) for i in preview.indices),
                                          self._upload_scan, self._show_walls, self._upload_library_image)
        self.job = populate_pipeline(self.server.gui, self._run_pipeline, self._chosen_wall)
        self.types: list[str] = []
        self.sizes: dict[str, tuple[float, float]] = {}
        self._take_library()
        populate_export(self.server.gui, self._export)
        truth_path = project.folder / "truth.json"
        self.truth_at_start = read_json_model(truth_path, TruthFile, "truth file") if truth_path.is_file() else None
        self.colouring = "review status"
        self.show_truth = False
        self.metrics = MetricsPanel(self.server.gui, self._set_colouring, self._set_show_truth)
        low, high = scene.preview_bounds(self.scans, preview)
        centre = (low + high) / 2
        self.centre = centre
        self.centre_world = centre + project.offset
        handles = scene.add_scans(self.server, self.scans, preview, centre=centre)
        self.project_panel.bind_scans(handles)
        self.server.scene.set_up_direction("+z")
        self._initial_camera = _overview_camera(low - centre, high - centre)
        self._load_existing()
        self.server.on_client_connect(self._connect)
        self.server.on_client_disconnect(self._disconnect)
        self._watching = threading.Event()
        threading.Thread(target=self._watch, daemon=True).start()

    @property
    def url(self) -> str:
        host = "127.0.0.1" if self.host in ("127.0.0.1", "localhost") else self.host
        return f"http://{host}:{self.server.get_port()}"

    # walls, proposals and truth
    def _load_existing(self) -> None:
        """Walls from the cache and proposals from detections.json, when a run was made before."""
        wall_set = cached_wall_set(self.project)
        if wall_set is not None:
            self._take_walls(wall_set)
        detections = self.project.folder / "detections.json"
        if detections.is_file():
            document = read_json_model(detections, DetectionsFile, "detections file")
            self.walls = {w["id"]: w for w in document.walls}  # type: ignore[attr-defined]
            self.review = Review(self.store, document.detections, document.walls)  # type: ignore[attr-defined]
        self._start_truth()
        self._draw_detections()

    def _take_walls(self, wall_set: WallSet) -> None:
        self.wall_set = wall_set
        self.walls = {image.record.id: image.record.contract() for image in wall_set.images}
        self._show_walls(self.project_panel.wall_image.value)

    def _show_walls(self, mode: str) -> None:
        """The walls' orthoimages in the chosen rendering (normalised, as scanned, depth, hidden)."""
        if self.wall_set is None:
            return
        with self._draw_lock:
            for image in self.wall_set.images:
                wall = self.walls[image.record.id]
                if mode == "hidden":
                    self.server.scene.remove_by_name(f"/walls/{wall['id']}")
                    continue
                texture = {"colour as scanned": image.rgb_raw, "depth": None}.get(mode, image.rgb)
                scene.add_wall(self.server, wall, depth_rgb(image) if texture is None else texture,
                               self.centre_world)
                scene.add_outlines(self.server.scene, f"/openings/{wall['id']}", scene.opening_outlines(wall),
                                   self.centre_world)

    def _start_truth(self) -> None:
        """The ground truth as a review of its own, once there are walls to put its objects on."""
        if self.truth_review is not None or not self.walls:
            return
        base = [] if self.truth_at_start is None else truth_elements(self.truth_at_start,
                                                                     list(self.walls.values()), self.sizes)
        self.truth_review = Review(self.store, base, list(self.walls.values()), target="truth")

    def _run_pipeline(self, params: DetectParams, progress: Progress, wall: str | None = None) -> str:
        wall_set, _ = project_walls(self.project, progress)
        self._take_walls(wall_set)
        library = load_library(self.project.library_folder)
        run = detect(wall_set, library, params=params, walls=None if wall is None else [wall], progress=progress)
        proposals = list(run.detections)
        if wall is not None and self.review is not None:  # the other walls keep their proposals
            proposals += [d for d in self.review.proposals() if d.wall != wall]
        document = run.document(params, library).model_copy(update={
            "walls": list(self.walls.values()), "detections": proposals})
        atomic.write_text(self.project.folder / "detections.json", document.model_dump_json(indent=1) + "\n")
        with self._lock:
            if self.review is None:
                self.review = Review(self.store, proposals, document.walls)
            else:
                self.review.rebase(proposals)
            self._start_truth()
        self._changed(None)
        return f"{len(run.detections)} proposals on {len(run.walls)} walls"

    # ground truth actions
    def _truth(self) -> Review:
        if self.truth_review is None:
            raise AsisError("the project has no walls yet: run the pipeline first")
        return self.truth_review

    def _truth_from_confirmed(self, reviewer: str) -> str:
        truth = self._truth()
        detections = [] if self.review is None else self.review.elements()
        new = from_detections(detections, truth.elements(), self.walls, MATCH_DISTANCE_M)
        truth.put_all(reviewer, "add", new)
        self._changed(None)
        return f"{len(new)} confirmed detections added; the truth holds {len(truth.elements())} objects"

    def _open_truth(self, reviewer: str, name: str, document: TruthFile) -> str:
        elements = truth_elements(document, list(self.walls.values()), self.sizes)
        self._truth().put_all(reviewer, "load", elements, replace=True)
        self._changed(None)
        return f"{name}: {len(elements)} truth objects"

    def _open_truth_path(self, reviewer: str, typed: str) -> str:
        path = inside_project(self.project.folder, typed)
        if not path.is_file():
            raise AsisError(f"{typed}: no such file in the project folder")
        return self._open_truth(reviewer, path.name, parse_truth(path.name, path.read_bytes()))

    def _save_truth(self) -> str:
        document = truth_file(self._truth().elements(), list(self.walls.values()))
        atomic.write_text(self.project.folder / "truth.json", document.model_dump_json(indent=1) + "\n")
        return f"truth.json: {len(document.objects)} objects"

    def _truth_actions(self) -> TruthActions:
        return TruthActions(
            from_confirmed=self._truth_from_confirmed, open_path=self._open_truth_path, save=self._save_truth,
            open_upload=lambda reviewer, name, content: self._open_truth(reviewer, name, parse_truth(name, content)))

    # uploads, crops, export
    def _upload_scan(self, name: str, content: bytes) -> str:
        """Validate an uploaded scan like `asis init` does, add it to the project and to the view."""
        path = store_scan_upload(self.project.folder, name, content)
        try:
            added = add_scans(self.project, [path])
        except AsisError:
            path.unlink(missing_ok=True)
            raise
        budget = max(1, self.point_budget // max(1, len(self.scans) + len(added))) * len(added)
        handles = scene.add_scans(self.server, added, voxel_preview(added, budget), centre=self.centre,
                                  first_index=len(self.scans))
        self.project_panel.bind_scans(handles)
        for session in list(self.sessions.values()):
            for handle in handles:
                handle.send_fine(session.client)
        self.scans += added
        points = sum(s.n_points for s in added)
        return f"{path.name}: {len(added)} scans, {points:,} points added; Run recomputes the walls"

    def _take_library(self) -> None:
        """The library's types and sizes, updated in place: the panels hold these very objects."""
        library = load_library(self.project.library_folder)
        self.types[:] = library.names
        self.sizes.clear()
        self.sizes.update({e.name: (e.size_mm[0] / 1000, e.size_mm[1] / 1000) for e in library.entries})

    def _upload_library_image(self, name: str, size_mm: tuple[float, float], file_name: str, content: bytes) -> str:
        """A sign image as a library object, like `asis library add-image`; a project on the bundled library
        gets its own copy first (the bundled one is never written)."""
        if not re.fullmatch(r"[A-Za-z][A-Za-z0-9_\-]{0,63}", name):
            raise AsisError(f"{name!r}: an object name is a letter then letters, digits, _ or - (64 at most)")
        image = store_image_upload(self.project.folder, file_name, content)
        if self.project.library_folder is None:
            shutil.copytree(DEFAULT_LIBRARY, self.project.folder / "library", dirs_exist_ok=True)
            self.project.record = self.project.record.model_copy(update={"library": "library"})
            save_project(self.project)
        entry = add_image(self.project.library_folder, name, image, size_mm)
        self._take_library()
        for session in list(self.sessions.values()):
            session.review.set_types(self.types)
            session.truth.set_types(self.types)
        return f"{entry.name}: {entry.size_mm[0]:g} × {entry.size_mm[1]:g} mm; the next run looks for it"

    def _crop(self, wall: str) -> Crop:
        return wall_crop(self.scans, self.walls[wall], self.project.offset)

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
        from pipeline.bim.ifc import build_ifc, write_ifc  # IfcOpenShell and USD load in ~0.6 s: on first use
        from pipeline.bim.usd import write_usd

        with tempfile.TemporaryDirectory() as folder:
            path = Path(folder) / f"{name}-confirmed.{'ifc' if kind == 'ifc' else 'usdz'}"
            library = load_library(self.project.library_folder)
            if kind == "ifc":
                write_ifc(path, build_ifc(walls, confirmed, library, project_name=name))
            else:
                write_usd(path, walls, confirmed, library, project_name=name)
            return path.name, path.read_bytes()

    # drawing
    def _set_colouring(self, colouring: str) -> None:
        self.colouring = colouring
        self._changed(None)

    def _set_show_truth(self, show: bool) -> None:
        self.show_truth = show
        self._changed(None)

    def _truth_document(self) -> TruthFile | None:
        if self.truth_review is None:
            return self.truth_at_start
        elements = self.truth_review.elements()
        return truth_file(elements, list(self.walls.values())) if elements else None

    def _evaluation(self):
        truth = self._truth_document()
        if self.review is None or truth is None:
            return None
        document = DetectionsFile(walls=list(self.walls.values()), detections=self.review.elements())
        return evaluate(document, truth)  # proposed and confirmed count; rejected ones do not

    def _draw_detections(self) -> None:
        """Every detection, missed truth object and (on request) truth object as one outline node; the
        elements selected in any browser as solid boxes."""
        evaluation = self._evaluation()
        self.metrics.show(evaluation)
        by_evaluation = self.colouring == "evaluation" and evaluation is not None
        true_ids = {p.detection.id for p in evaluation.pairs} if evaluation is not None else set()
        outlines: list[scene.Outline] = []
        colours: dict[str, tuple[int, int, int] | None] = {}
        elements = [] if self.review is None else self.review.elements()
        for detection in elements:
            wall = self.walls.get(detection.wall)
            if wall is None:
                continue
            colours[detection.id] = None
            if by_evaluation and detection.status != "rejected":
                colours[detection.id] = scene.EVALUATION_COLOURS["tp" if detection.id in true_ids else "fp"]
            outlines += scene.detection_outlines(detection, wall, colours[detection.id], mark_source=by_evaluation)
        for obj in evaluation.missed if by_evaluation else []:
            if obj.wall in self.walls:
                width, height = (obj.size or (0.1, 0.1))[:2]
                outlines.append(scene.Outline(obj.center, width, height, self.walls[obj.wall],
                                              scene.EVALUATION_COLOURS["missed"]))
        if self.show_truth and self.truth_review is not None:
            outlines += [scene.Outline(e.center, e.width, e.height, self.walls[e.wall], scene.TRUTH_COLOUR, 0.008)
                         for e in self.truth_review.elements() if e.wall in self.walls]
        if outlines != self._outlines_shown:
            scene.add_outlines(self.server.scene, "/outlines", outlines, self.centre_world)
            self._outlines_shown = outlines
        selected = {s.review.selected for s in list(self.sessions.values())} & set(colours)
        self.selected_layer.sync({d.id: ((d, colours[d.id]), partial(
            scene.add_selected, self.server.scene, detection=d, wall=self.walls[d.wall],
            centre_world=self.centre_world, colour=colours[d.id])) for d in elements if d.id in selected})

    def _draw_captions(self, session: ClientSession, elements: list) -> None:
        """Type and score of the chosen wall's elements in that browser (all walls': only the selected)."""
        shown = [d for d in elements if d.wall in self.walls and (
            d.wall == session.wall if session.wall is not None else d.id == session.review.selected)]
        session.captions.sync({d.id: (d, partial(scene.add_caption, session.client.scene, detection=d,
                                                 wall=self.walls[d.wall], centre_world=self.centre_world))
                               for d in shown})

    def _refresh_panels(self) -> None:
        elements = [] if self.review is None else self.review.elements()
        counts: dict[str, int] = {}
        for detection in elements:
            counts[detection.wall] = counts.get(detection.wall, 0) + 1
        for session in list(self.sessions.values()):
            session.workspace.show_walls(counts)
            session.review.refresh()
            session.truth.refresh()
            self._draw_captions(session, elements)

    def _changed(self, _element: str | None) -> None:
        with self._draw_lock:  # the watcher, the pipeline worker and GUI callbacks all redraw
            self._draw_detections()
            self._refresh_panels()

    def _watch(self) -> None:
        """Decisions written by another server or thread show in every browser within a second."""
        seen: tuple[int, ...] = ()
        while not self._watching.wait(0.5):
            reviews = [r for r in (self.review, self.truth_review) if r is not None]
            for review in reviews:
                review.refresh()
            latest = tuple(r.last_seq for r in reviews)
            if latest != seen:
                seen = latest
                self._changed(None)

    def _connect(self, client: viser.ClientHandle) -> None:
        session = ClientSession(client)
        session.captions = scene.Layer(client.scene, "/captions")
        session.workspace = WorkspacePanel(session, lambda: self.walls, self._crop, self.centre, self.centre_world)
        session.review = ReviewPanel(session, "Review", lambda: self.review, self._changed, self.types, self.sizes,
                                     self.centre_world)
        session.truth = ReviewPanel(session, "Ground truth", lambda: self.truth_review, self._changed, self.types,
                                    self.sizes, self.centre_world, decides=False)
        populate_truth_actions(session, self._truth_actions())
        with self._lock:
            self.sessions[client.client_id] = session
        position, look_at = self._initial_camera
        client.camera.position = tuple(position)
        client.camera.look_at = tuple(look_at)
        client.camera.up_direction = (0.0, 0.0, 1.0)
        self._changed(None)
        session.workspace.ask_name()
        self._send_fine_preview(client)

    def _send_fine_preview(self, client: viser.ClientHandle) -> None:
        """The rest of the preview once the browser reports its camera, i.e. once it has taken the shared scene
        (or after a few seconds): the first picture does not wait for it."""
        once = threading.Lock()

        def send(_: object = None) -> None:
            if not once.acquire(blocking=False):
                return
            for handle in list(self.project_panel.handles):
                handle.send_fine(client)

        client.camera.on_update(send)
        deadline = threading.Timer(_FINE_PREVIEW_DEADLINE_S, send)
        deadline.daemon = True
        deadline.start()

    def _chosen_wall(self, client: viser.ClientHandle) -> str | None:
        session = self.sessions.get(client.client_id)
        return None if session is None else session.wall

    def _disconnect(self, client: viser.ClientHandle) -> None:
        with self._lock:
            self.sessions.pop(client.client_id, None)
        for handle in list(self.project_panel.handles):
            handle.fine.pop(client.client_id, None)

    def stop(self) -> None:
        self._watching.set()
        self.job.cancel()
        self.server.stop()
        self.store.close()
