"""The one owner of the viser server: builds the GUI, draws the scene, keeps per-client sessions, and routes
every browser event to the project session (`app/project_session.py`), which decides.

Security: binds to 127.0.0.1 unless told otherwise, refuses viser's public share tunnel (any browser could
otherwise open the project to the internet through an external relay) and websocket handshakes from foreign
origins (`app/origins.py`); user text reaches markdown and plotly only through `app/markup.py`.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable, Sequence
from functools import partial
from typing import cast, get_args

import numpy as np
import viser

from app import camera, scene
from app.origins import start_checked
from app.panels import BROWSER_TABS, ORDER, SHARED_TABS
from app.panels.evidence import EvidencePanel
from app.panels.export import populate_export
from app.panels.metrics import Colouring, MetricsPanel
from app.panels.pipeline import populate_pipeline
from app.panels.project import WALL_IMAGES, ProjectPanel
from app.panels.review import ReviewPanel
from app.panels.truth import populate_truth_actions
from app.panels.view import Building, ViewPanel
from app.panels.workspace import WorkspacePanel
from app.plan import PlanFace, plan_faces
from app.project_session import ProjectSession
from app.session import Session
from app.views import storey_range
from pipeline.decimate import DEFAULT_POINT_BUDGET, cached_preview, voxel_preview
from pipeline.distributed import Cluster
from pipeline.errors import AsisError
from pipeline.models import Detection, DetectParams
from pipeline.preview import depth_rgb
from pipeline.progress import Progress
from pipeline.project import Project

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
    view: ViewPanel
    evidence: EvidencePanel


class App:
    """The asis browser app on one project: the GUI and the scene, over one ProjectSession."""

    def __init__(self, project: Project, *, host: str = "127.0.0.1", port: int = 8080,
                 point_budget: int = DEFAULT_POINT_BUDGET, allowed_origins: Sequence[str] = (),
                 cluster: Cluster | None = None) -> None:
        """`allowed_origins`: origins besides the server's own whose pages may connect
        (`https://review.example.org`: a reverse proxy's public address; scheme and host in any case).
        `cluster`: where the Pipeline panel's runs detect (None: in the server's process).
        Anything failing once the server runs stops it again and closes the journal."""
        self.session = ProjectSession(project, cluster=cluster)
        self.project = project
        try:
            self.server = start_checked(lambda: _LocalOnlyServer(host=host, port=port, verbose=False), host,
                                        allowed_origins)
        except BaseException:
            self.session.close()
            raise
        try:
            self._build(project, host, point_budget)
        except BaseException:  # nothing keeps serving, and the journal is closed
            self.server.stop()
            self.session.close()
            raise

    def _build(self, project: Project, host: str, point_budget: int) -> None:
        """The GUI, the scene and the watcher, once the server runs."""
        self.server.gui.configure_theme(show_share_button=False, control_width="medium", dark_mode=False)
        self.clients: dict[int, ClientSession] = {}
        self._lock = threading.Lock()
        self._draw_lock = threading.RLock()
        self.host = host
        self.point_budget = point_budget
        self.selected_layer = scene.Layer(self.server.scene, f"{scene.ROOT}/selected")
        self._outlines_shown: list[scene.Outline] = []
        self._boxes_shown: list[scene.BoxOutline] = []
        self._outlines_by_wall: dict[str, list[scene.Outline]] = {}
        scans = self.session.scans
        preview = cached_preview(project, scans, point_budget)
        # GUI first: it shares one stream with the scene, and would otherwise wait behind the point clouds.
        gui = self.server.gui
        tabs = gui.add_tab_group(order=ORDER["shared"])
        shared = {name: tabs.add_tab(name) for name in SHARED_TABS}
        with shared["Project"]:
            self.project_panel = ProjectPanel(gui, project, sum(len(i) for i in preview.indices),
                                              self._upload_scan, self._show_walls, self._upload_library_image)
        with shared["Pipeline"]:
            self.job = populate_pipeline(gui, self._run_pipeline, self._chosen_wall, self._learn)
        self.colouring: Colouring = "review status"
        self.show_truth = False
        with shared["Metrics"]:
            self.metrics = MetricsPanel(gui, self._set_colouring, self._set_show_truth)
        with shared["Export"]:
            populate_export(gui, self.session.export)
        low, high = scene.preview_bounds(scans, preview)
        self.centre = (low + high) / 2
        self.centre_world = self.centre + project.offset
        handles = scene.add_scans(self.server, scans, preview, centre=self.centre)
        self.project_panel.bind_scans(handles)
        self.server.scene.set_up_direction("+z")
        self._initial_camera = camera.over_a_corner(low - self.centre, high - self.centre)
        self._building = Building(scans=lambda: list(self.project_panel.handles), walls=lambda: self.session.walls,
                                  texture=self._texture, faces=self._plan_faces, place_walls=self._place_walls,
                                  finishes=self.session.finish_map, correct_finish=self.session.correct_finish,
                                  floors=self.session.floor_maps, correct_floor=self.session.correct_floor,
                                  low=low, high=high,
                                  overview_camera=self._initial_camera)
        self._show_walls(self.project_panel.wall_image.value)
        self._draw_detections()
        if project.record.alignment is not None:
            threading.Thread(target=self._draw_design, daemon=True).start()
        self.server.on_client_connect(self._connect)
        self.server.on_client_disconnect(self._disconnect)
        self._watching = threading.Event()
        threading.Thread(target=self._watch, daemon=True).start()

    @property
    def url(self) -> str:
        host = "127.0.0.1" if self.host in ("127.0.0.1", "localhost") else self.host
        return f"http://{host}:{self.server.get_port()}"

    # routing to the session, then drawing
    def _show_walls(self, mode: str) -> list[str]:
        """The walls' orthoimages in the chosen rendering (normalised, as scanned, depth, hidden); why each wall
        whose cached images cannot be read is left undrawn (the others are drawn)."""
        wall_set = self.session.wall_set
        if wall_set is None or mode not in WALL_IMAGES:
            return []
        unread: list[str] = []
        with self._draw_lock:
            for record in wall_set.records():
                wall = self.session.walls[record.id]
                if mode == "hidden":
                    self.server.scene.remove_by_name(f"{scene.ROOT}/walls/{wall['id']}")
                    continue
                try:
                    image = wall_set.image(record.id)
                except AsisError as error:
                    log.warning("wall %s not drawn: %s", record.id, error)
                    unread.append(f"{record.id}: {error}")
                    continue
                assert image is not None  # one of the set's own walls
                texture = {"colour as scanned": image.rgb_raw, "depth": None}.get(mode, image.rgb)
                scene.add_wall(self.server, wall, depth_rgb(image) if texture is None else texture,
                               self.centre_world)
                scene.add_outlines(self.server.scene, f"{scene.ROOT}/openings/{wall['id']}",
                                   scene.opening_outlines(wall), self.centre_world)
        return unread

    def _draw_design(self) -> None:
        """The aligned design's outlines over the scans (read off the event thread: a design takes seconds)."""
        try:
            overlay = self.session.design_overlay()
        except AsisError as error:
            self.project_panel.design_not_drawn(str(error))
            return
        if overlay is None:
            return
        segments = (overlay.segments - self.centre_world).astype(np.float32)
        with self._draw_lock:
            node = self.server.scene.add_line_segments(f"{scene.ROOT}/design", segments, overlay.colours, thickness=3.0,
                                                       thickness_units="screen")
        self.project_panel.show_design(overlay.designs, overlay.rms_mm, overlay.components,
                                       lambda shown: setattr(node, "visible", shown))
        self._refresh_panels()

    def _run_pipeline(self, params: DetectParams, progress: Progress, wall: str | None = None) -> str:
        summary = self.session.run_pipeline(
            params, progress, wall, on_walls=lambda: self._show_walls(self.project_panel.wall_image.value))
        self._changed(None)
        return summary

    def _learn(self, progress: Progress) -> str:
        summary = self.session.learn_from_reviews(progress)
        self._changed(None)
        return summary

    def _upload_scan(self, name: object, content: object) -> str:
        """Add an uploaded scan to the project (the session validates it), then to the view."""
        added = self.session.add_scan_upload(name, content)
        before = next(k for k, scan in enumerate(self.session.scans) if scan is added[0])
        budget = max(1, self.point_budget // max(1, len(self.session.scans))) * len(added)
        handles = scene.add_scans(self.server, added, voxel_preview(added, budget), centre=self.centre,
                                  first_index=before)
        self.project_panel.bind_scans(handles)
        for client in list(self.clients.values()):
            client.view.send_preview()
        points = sum(s.n_points for s in added)
        return f"{added[0].name}: {len(added)} scans, {points:,} points added; Run recomputes the walls"

    def _upload_library_image(self, name: object, size_mm: object, file_name: object, content: object) -> str:
        message = self.session.add_library_image(name, size_mm, file_name, content)
        for client in list(self.clients.values()):
            client.review.set_types(self.session.types)
            client.truth.set_types(self.session.types)
        return message

    # drawing
    def _set_colouring(self, colouring: str) -> None:
        if colouring in get_args(Colouring):
            self.colouring = cast(Colouring, colouring)
            self._changed(None)

    def _set_show_truth(self, show: bool) -> None:
        self.show_truth = bool(show)
        self._changed(None)

    def _draw_detections(self) -> None:
        """Every detection, missed truth object and (on request) truth object as one outline node; the
        elements selected in any browser as solid boxes."""
        session = self.session
        walls = session.walls
        evaluation = session.evaluation()
        confusion = None if evaluation is None else session.confusion()
        self.metrics.show(evaluation, confusion, *session.object_evaluations())
        by_evaluation = self.colouring == "evaluation" and evaluation is not None
        true_ids = {p.detection.id for p in evaluation.pairs} if evaluation is not None else set()
        outlines: list[scene.Outline] = []
        by_wall: dict[str, list[scene.Outline]] = {}
        colours: dict[str, tuple[int, int, int] | None] = {}
        elements = session.elements()
        boxes: list[scene.BoxOutline] = []
        for detection in elements:
            wall = walls.get(detection.wall) if detection.wall is not None else None
            if wall is None and detection.box is None:
                continue
            colours[detection.id] = None
            if by_evaluation and detection.status != "rejected":
                colours[detection.id] = scene.EVALUATION_COLOURS["tp" if detection.id in true_ids else "fp"]
            if detection.box is not None:  # free-standing: its box's edges, in the 3-D view only
                boxes.append(scene.BoxOutline(detection.box, colours[detection.id] or
                                              scene.STATUS_COLOURS[detection.status]))
                continue
            assert wall is not None and detection.wall is not None
            drawn = scene.detection_outlines(detection, wall, colours[detection.id], mark_source=by_evaluation)
            outlines += drawn
            by_wall.setdefault(detection.wall, []).extend(drawn)
        for obj in evaluation.missed if by_evaluation and evaluation is not None else []:
            if obj.wall in walls:
                width, height = (obj.size or (0.1, 0.1))[:2]
                missed = scene.Outline(obj.center, width, height, walls[obj.wall], scene.EVALUATION_COLOURS["missed"])
                outlines.append(missed)
                by_wall.setdefault(obj.wall, []).append(missed)
        for truth in session.elements("truth") if self.show_truth else []:
            if truth.wall in walls:
                shown = scene.Outline(truth.center, truth.width, truth.height, walls[truth.wall], scene.TRUTH_COLOUR,
                                      0.008)
                outlines.append(shown)
                by_wall.setdefault(truth.wall, []).append(shown)
        self._outlines_by_wall = by_wall
        if outlines != self._outlines_shown:
            scene.add_outlines(self.server.scene, f"{scene.ROOT}/outlines", outlines, self.centre_world)
            self._outlines_shown = outlines
        if boxes != self._boxes_shown:
            scene.add_box_outlines(self.server.scene, f"{scene.ROOT}/boxes", boxes, self.centre_world)
            self._boxes_shown = boxes
        selected = {c.review.selected for c in list(self.clients.values())} & set(colours)
        self.selected_layer.sync({d.id: ((d, colours[d.id]), self._selected_drawing(d, walls, colours[d.id]))
                                  for d in elements if d.id in selected})

    def _selected_drawing(self, detection: Detection, walls: dict[str, dict], colour: tuple[int, int, int] | None
                          ) -> Callable[..., object]:
        """How the selected element is drawn: a solid off its wall, or its box for a free-standing one."""
        if detection.wall is None:
            return partial(scene.add_selected_box, self.server.scene, detection=detection,
                           centre_world=self.centre_world, colour=colour)
        return partial(scene.add_selected, self.server.scene, detection=detection, wall=walls[detection.wall],
                       centre_world=self.centre_world, colour=colour)

    def _draw_captions(self, client: ClientSession, elements: list) -> None:
        """Type and score of the chosen wall's elements in that browser's 3-D view (all walls': only the
        selected); the wall view labels its own."""
        walls = self.session.walls
        in_3d = client.view.view.mode == "3-D"
        shown = [d for d in elements if in_3d and d.wall in walls and (
            d.wall == client.wall if client.wall is not None else d.id == client.review.selected)]
        client.captions.sync({d.id: (d, partial(scene.add_caption, client.client.scene, detection=d,
                                                wall=walls[d.wall], centre_world=self.centre_world))
                              for d in shown})

    def _refresh_panels(self) -> None:
        elements = self.session.elements()
        counts: dict[str, int] = {}
        for detection in elements:
            if detection.wall is not None:
                counts[detection.wall] = counts.get(detection.wall, 0) + 1
        for client in list(self.clients.values()):
            client.workspace.show_walls(counts)
            client.review.refresh()
            client.truth.refresh()
            self._draw_captions(client, elements)
            client.view.mark(self._outlines_by_wall, elements, client.review.selected)
            client.evidence.show(next((d for d in elements if d.id == client.review.selected), None))

    def _changed(self, _element: str | None) -> None:
        with self._draw_lock:  # the watcher, the pipeline worker and GUI callbacks all redraw
            self._draw_detections()
            self._refresh_panels()

    def _watch(self) -> None:
        """Decisions written by another server or thread show in every browser within a second."""
        seen: tuple[int, ...] = ()
        while not self._watching.wait(0.5):
            try:
                latest = self.session.refresh()
                if latest != seen:
                    seen = latest
                    self._changed(None)
            except Exception:  # a journal fault must not end the watching for good
                log.exception("refreshing the review from the journal failed")

    def _connect(self, client: viser.ClientHandle) -> None:
        session = self.session
        browser = ClientSession(client)
        browser.captions = scene.Layer(client.scene, f"{scene.ROOT}/captions")
        browser.view = ViewPanel(browser, self._building, self.centre, self.centre_world)
        tabs = client.gui.add_tab_group(order=ORDER["browser"])
        own = {name: tabs.add_tab(name) for name in BROWSER_TABS}
        with own["Review"]:
            browser.review = ReviewPanel(browser, "Review", session, "detection", self._changed, self.centre_world)
        browser.view.selection = browser.review.chosen
        with own["Walls"]:
            browser.workspace = WorkspacePanel(browser, lambda: session.walls, session.crop, self.centre,
                                               residuals=session.design_residuals)
        with own["Evidence"]:
            browser.evidence = EvidencePanel(client.gui, partial(session.evidence, "detection"))
        with own["Ground truth"]:
            browser.truth = ReviewPanel(browser, "Ground truth", session, "truth", self._changed,
                                        self.centre_world)
            populate_truth_actions(browser, session, lambda: self._changed(None))
        with self._lock:
            self.clients[client.client_id] = browser
        position, look_at = self._initial_camera
        client.camera.position = tuple(position)
        client.camera.look_at = tuple(look_at)
        client.camera.up_direction = (0.0, 0.0, 1.0)
        self._changed(None)
        browser.workspace.greet()
        self._send_fine_preview(browser)

    def _send_fine_preview(self, browser: ClientSession) -> None:
        """The rest of the preview, cut as that browser's view is, once the browser reports its camera, i.e.
        once it has taken the shared scene (or after a few seconds): the first picture does not wait for it."""
        once = threading.Lock()

        def send(_: object = None) -> None:
            if once.acquire(blocking=False):
                browser.view.send_preview()

        browser.client.camera.on_update(send)
        deadline = threading.Timer(_FINE_PREVIEW_DEADLINE_S, send)
        deadline.daemon = True
        deadline.start()

    def _texture(self, wall_id: str) -> np.ndarray | None:
        """The wall's orthoimage as the Project panel renders walls (normalised when the 3-D view hides them)."""
        wall_set = self.session.wall_set
        image = None if wall_set is None else wall_set.image(wall_id)
        if image is None:
            return None
        mode = self.project_panel.wall_image.value
        return {"colour as scanned": image.rgb_raw, "depth": depth_rgb(image)}.get(mode, image.rgb)

    def _place_walls(self, browser: Session) -> dict[str, dict]:
        """The walls of the place the browser chose (all, while its panels are being built)."""
        client = self.clients.get(browser.client.client_id)
        return client.workspace.listed() if client is not None else self.session.walls

    def _plan_faces(self, browser: Session) -> list[PlanFace]:
        """The plan of the browser's place: its storey (each building's lowest when the place is the whole
        survey)."""
        walls = list(self._place_walls(browser).values())
        shown = []
        for building in dict.fromkeys(w.get("building") for w in walls):
            own = [w for w in walls if w.get("building") == building]
            storeys = {w.get("storey") for w in own}
            lowest = min(storeys, key=lambda s: storey_range([w for w in own if w.get("storey") == s])[0])
            shown += [w for w in own if w.get("storey") == lowest]
        return plan_faces(shown, self.session.elements())

    def _chosen_wall(self, client: viser.ClientHandle) -> str | None:
        browser = self.clients.get(client.client_id)
        return None if browser is None else browser.wall

    def _disconnect(self, client: viser.ClientHandle) -> None:
        with self._lock:
            self.clients.pop(client.client_id, None)
        for handle in list(self.project_panel.handles):
            handle.forget(client.client_id)

    def stop(self) -> None:
        self._watching.set()
        self.job.cancel()
        self.job.wait(5.0)
        self.server.stop()
        self.session.close()
