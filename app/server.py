"""The one owner of the viser server: builds the GUI, sends the scene, keeps per-client sessions.

Security: binds to 127.0.0.1 unless told otherwise, and refuses viser's public share tunnel (any browser
could otherwise open the project to the internet through an external relay).
"""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass

import numpy as np
import viser

from app import scene
from app.panels.project import bind_scans, populate_project
from pipeline.project import Project

log = logging.getLogger(__name__)


class _LocalOnlyServer(viser.ViserServer):
    """A ViserServer whose share-URL request (sent by any connected browser) is refused."""

    def request_share_url(self, verbose: bool = True) -> str | None:
        log.warning("refused a request for a public share URL: asis never opens a tunnel")
        return None


@dataclass
class ClientSession:
    client: viser.ClientHandle


class App:
    """The asis browser app on one project."""

    def __init__(self, project: Project, *, host: str = "127.0.0.1", port: int = 8080,
                 point_budget: int = 2_000_000) -> None:
        self.project = project
        self.server = _LocalOnlyServer(host=host, port=port, verbose=False)
        self.server.gui.configure_theme(show_share_button=False, control_width="medium", dark_mode=False)
        self.sessions: dict[int, ClientSession] = {}
        self._lock = threading.Lock()
        self.server.on_client_connect(self._connect)
        self.server.on_client_disconnect(self._disconnect)
        self.host = host
        scans = project.load_scans()
        budget = min(point_budget, sum(s.n_points for s in scans))
        # GUI first: it shares one stream with the scene, and would otherwise wait behind the point clouds.
        folder = populate_project(self.server.gui, project, budget)
        centre = scene.scene_centre(scans)
        self.centre = centre
        handles = scene.add_scans(self.server, scans, point_budget=budget, centre=centre)
        bind_scans(self.server.gui, folder, handles)
        self.server.scene.set_up_direction("+z")
        self._initial_camera = self._overview_camera(scans, centre)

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

    def _connect(self, client: viser.ClientHandle) -> None:
        with self._lock:
            self.sessions[client.client_id] = ClientSession(client)
        position, look_at = self._initial_camera
        client.camera.position = tuple(position)
        client.camera.look_at = tuple(look_at)
        client.camera.up_direction = (0.0, 0.0, 1.0)

    def _disconnect(self, client: viser.ClientHandle) -> None:
        with self._lock:
            self.sessions.pop(client.client_id, None)

    def stop(self) -> None:
        self.server.stop()
