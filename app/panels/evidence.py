"""Evidence panel, one per browser: what the selected proposal is judged on — its scan crop in colour and in
relief beside the templates of its type and its runner-up, its scores (ρ_D, ρ_C, α, score, margin, source),
and the relief profile across it against each template's (plotly)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import plotly.graph_objects as go
import viser

from app.markup import plain, text
from app.queue import margin, place
from pipeline.errors import AsisError
from pipeline.evidence import Evidence
from pipeline.models import Detection

_PROFILE_COLOURS = ("rgb(30,30,30)", "rgb(0,140,220)", "rgb(230,120,0)")


def scores_markdown(detection: Detection) -> str:
    def score(value: float | None) -> str:
        return "–" if value is None else f"{value:.2f}"

    runner_up = "" if not detection.alternatives else (
        f"  \nrunner-up **{text(detection.alternatives[0].type)}** {detection.alternatives[0].score:.2f}")
    return (f"**{text(detection.type)}** on {text(place(detection))} · found in {detection.source}  \n"
            f"score {detection.score:.2f} · margin {margin(detection):.2f} · ρ_D {score(detection.rho_depth)} · "
            f"ρ_C {score(detection.rho_colour)} · α {detection.alpha:.2f}{runner_up}")


def profile_figure(found: Evidence) -> go.Figure:
    figure = go.Figure()
    for (name, profile), colour in zip(found.profiles_mm.items(), _PROFILE_COLOURS):
        gaps = [float(mm) if np.isfinite(mm) else None for mm in profile]  # plotly breaks the line at None
        figure.add_trace(go.Scatter(x=found.offsets_mm, y=gaps,
                                    name=plain(name), mode="lines", line={"color": colour, "width": 2}))
    figure.update_layout(title={"text": "relief across the object (mm)", "font": {"size": 12}},
                         margin={"l": 40, "r": 10, "t": 30, "b": 30}, height=220,
                         legend={"orientation": "h", "y": -0.25}, xaxis_title="mm from its centre")
    return figure


class EvidencePanel:
    def __init__(self, gui: viser.GuiApi, evidence: Callable[[str], Evidence | None]) -> None:
        """`evidence(element id)` builds the selected element's evidence (None when there is none)."""
        self._evidence = evidence
        self.scores = gui.add_markdown("select a proposal in the Review tab")
        self.sheet = gui.add_image(np.full((8, 8, 3), 255, np.uint8), label="scan and templates", format="png",
                                   visible=False)
        self.profile = gui.add_plotly(go.Figure(), aspect=1.4, visible=False)
        self._shown: tuple[str, str, float, float] | None = None

    def show(self, detection: Detection | None) -> None:
        """The evidence of `detection`, rebuilt only when it changed (a move or relabel changes it)."""
        key = None if detection is None else (detection.id, detection.type, detection.u, detection.v)
        if key == self._shown:
            return
        try:
            found = None if detection is None else self._evidence(detection.id)
            unread, self._shown = "", key
        except AsisError as error:  # its wall's cached image unreadable: the scores stand, the sheet cannot
            found, unread, self._shown = None, f"  \n*evidence not shown*: {text(str(error))}", None
        self.scores.content = "select a proposal in the Review tab" if detection is None else scores_markdown(
            detection) + unread
        self.sheet.visible = self.profile.visible = found is not None
        if found is not None:
            self.sheet.image = found.sheet
            self.profile.figure = profile_figure(found)
