"""Metrics panel: recall, precision, F1 and the Δ1/Δ2 errors (horizontal / vertical along the wall, the
paper's Table 1) against the ground truth, updated as decisions are made, with a small TP/FP/FN chart per
type and the Δ1/Δ2 scatter; and the colouring of detections by review status or by evaluation (the paper's
Figure 5: true positive green, false positive red, missed truth blue, depth-only cyan, colour-only magenta).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal

import numpy as np
import plotly.graph_objects as go
import viser
from plotly.subplots import make_subplots

from app.markup import plain, text
from pipeline.evaluate import NONE, Evaluation
from pipeline.evaluate_freestanding import StandingEvaluation
from pipeline.evaluate_unknowns import UnknownEvaluation

Colouring = Literal["review status", "evaluation"]

_BAR_COLOURS = {"TP": "rgb(40,180,60)", "FP": "rgb(220,50,50)", "FN": "rgb(40,90,230)"}
_MAX_CHARTS_PER_ROW = 4


class MetricsPanel:
    def __init__(self, gui: viser.GuiApi, on_colouring: Callable[[str], None],
                 on_show_truth: Callable[[bool], None]) -> None:
        self.text = gui.add_markdown("no ground truth: open or build one in the Ground truth panel")
        self.colouring = gui.add_dropdown("Colour detections by", ("review status", "evaluation"),
                                          initial_value="review status", disabled=True)
        self.show_truth = gui.add_checkbox("Show ground truth", False, hint="truth objects as white outlines")
        self.confusion = gui.add_markdown("")
        self.objects = gui.add_markdown("")
        self.counts_plot = gui.add_plotly(go.Figure(), aspect=1.6, visible=False)
        self.errors_plot = gui.add_plotly(go.Figure(), aspect=1.2, visible=False)
        self._shown: tuple | None = None
        self.colouring.on_update(lambda _: on_colouring(self.colouring.value))
        self.show_truth.on_update(lambda _: on_show_truth(self.show_truth.value))

    def show(self, evaluation: Evaluation | None, confusion: dict[str, dict[str, int]] | None = None,
             standing: StandingEvaluation | None = None, unknowns: UnknownEvaluation | None = None) -> None:
        """The figures of `evaluation`, the type `confusion` (truth type → detected type → count), and those of
        the free-standing and unknown objects when the truth has them."""
        objects = objects_markdown(standing, unknowns)
        if self.objects.content != objects:
            self.objects.content = objects
        self.colouring.disabled = evaluation is None
        self.counts_plot.visible = self.errors_plot.visible = evaluation is not None
        if evaluation is None:
            return
        text = summary_markdown(evaluation)
        shown = (text, tuple((p.truth.type, round(p.d1_mm, 1), round(p.d2_mm, 1)) for p in evaluation.pairs))
        if shown == self._shown:  # most decisions leave the figures as they were; plotly takes ~0.1 s to build
            return
        self._shown = shown
        self.text.content = text
        self.confusion.content = "" if not confusion else confusion_markdown(confusion)
        self.counts_plot.figure = counts_figure(evaluation)
        self.errors_plot.figure = errors_figure(evaluation)


def _median_abs(values: list[float]) -> str:
    return f"{float(np.median(np.abs(values))):.1f}" if values else "–"


def _figure(value: float | None, unit: str, scale: float = 1.0) -> str:
    return "–" if value is None else f"{value * scale:.1f} {unit}"


def objects_markdown(standing: StandingEvaluation | None, unknowns: UnknownEvaluation | None) -> str:
    """Free-standing objects (`pipeline.evaluate_freestanding`) and unknown mounted ones
    (`pipeline.evaluate_unknowns`) against the truth, one paragraph each; empty when the truth has neither."""
    lines = []
    if standing is not None:
        s = standing.summary()
        within = "–" if s["within_tolerance"] is None else f"{s['within_tolerance']:.0%}"
        centre = _figure(s["median_centre_error_m"], "cm", 100)
        size = _figure(s["median_size_error_m"], "cm", 100)
        lines.append(f"Free-standing objects: recall **{s['recall']:.2f}** ({s['found']} of {s['truth']}), "
                     f"FP {s['false_positives']}; median errors: centre {centre}, size {size}, yaw "
                     f"{_figure(s['median_yaw_error_deg'], '°')}; within 3 cm / 5°: {within}")
    if unknowns is not None:
        u = unknowns.summary()
        recall = "–" if u["recall"] is None else f"{u['recall']:.2f}"
        lines.append(f"Unknown objects: recall **{recall}** ({u['found']} of {u['truth']}), median box error "
                     f"{_figure(u['median_box_error_mm'], 'mm')}; proposed on a library object found "
                     f"{u['on_library']}, on one the library missed {u['on_missed_library']}, elsewhere "
                     f"{u['extra']}")
    return "\n\n".join(lines)


def confusion_markdown(matrix: dict[str, dict[str, int]]) -> str:
    """Rows: truth types (`none`: false detections); columns: detected types (`none`: missed)."""
    types = sorted(({*matrix} | {c for row in matrix.values() for c in row}) - {NONE}) + [NONE]
    lines = ["Type confusion (rows: truth, columns: detected; none: nothing there)", "",
             "| truth \\ detected | " + " | ".join(text(t) for t in types) + " |", "|---" * (len(types) + 1) + "|"]
    lines += [f"| {text(row)} | " + " | ".join(str(matrix[row].get(c, 0)) for c in types) + " |"
              for row in types if row in matrix]
    return "\n".join(lines)


def summary_markdown(evaluation: Evaluation) -> str:
    overall = evaluation.counts()
    d1 = [p.d1_mm for p in evaluation.pairs]
    d2 = [p.d2_mm for p in evaluation.pairs]
    lines = [f"recall **{overall['recall']:.2f}**, precision **{overall['precision']:.2f}**, "
             f"F1 **{overall['f1']:.2f}** (TP {overall['tp']}, FP {overall['fp']}, FN {overall['fn']}); "
             f"median \\|Δ1\\| {_median_abs(d1)} mm, \\|Δ2\\| {_median_abs(d2)} mm", "",
             "| type | TP | FP | FN | Δ1 mm | Δ2 mm |", "|---|---|---|---|---|---|"]
    for kind in evaluation.types():
        c = evaluation.counts(kind)
        pairs = [p for p in evaluation.pairs if p.truth.type == kind]
        lines.append(f"| {text(kind)} | {c['tp']} | {c['fp']} | {c['fn']} | {_median_abs([p.d1_mm for p in pairs])} | "
                     f"{_median_abs([p.d2_mm for p in pairs])} |")
    return "\n".join(lines)


def counts_figure(evaluation: Evaluation) -> go.Figure:
    """One small TP/FP/FN bar chart per type."""
    types = evaluation.types() or ["(none)"]
    columns = min(len(types), _MAX_CHARTS_PER_ROW)
    rows = -(-len(types) // columns)
    figure = make_subplots(rows=rows, cols=columns, subplot_titles=[plain(t) for t in types], shared_yaxes=True)
    for k, kind in enumerate(types):
        counts = evaluation.counts(kind)
        figure.add_trace(go.Bar(x=list(_BAR_COLOURS), y=[counts["tp"], counts["fp"], counts["fn"]],
                                marker_color=list(_BAR_COLOURS.values()), showlegend=False),
                         row=k // columns + 1, col=k % columns + 1)
    figure.update_annotations(font_size=9)
    figure.update_layout(margin={"l": 20, "r": 10, "t": 30, "b": 20}, height=140 * rows + 40,
                         title={"text": "per type", "font": {"size": 11}})
    return figure


def errors_figure(evaluation: Evaluation) -> go.Figure:
    """Δ1 against Δ2 of every match, by type: the paper's localisation error, as a cloud."""
    figure = go.Figure()
    for kind in evaluation.types():
        pairs = [p for p in evaluation.pairs if p.truth.type == kind]
        if pairs:
            figure.add_trace(go.Scatter(x=[p.d1_mm for p in pairs], y=[p.d2_mm for p in pairs], mode="markers",
                                        name=plain(kind), marker={"size": 6}))
    figure.update_layout(margin={"l": 30, "r": 10, "t": 30, "b": 30}, title={"text": "Δ1 / Δ2 (mm)",
                                                                                "font": {"size": 11}},
                         xaxis_title="Δ1 horizontal", yaxis_title="Δ2 vertical", legend={"font": {"size": 9}})
    return figure
