"""Metrics panel: recall, precision, F1 and the median in-plane error against the project's truth file,
updated as decisions are made; and the choice of colouring detections by review status or by evaluation
(the paper's Figure 5: true positive green, false positive red, missed truth blue)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal

import viser

from pipeline.evaluate import Evaluation

Colouring = Literal["review status", "evaluation"]


class MetricsPanel:
    def __init__(self, gui: viser.GuiApi, has_truth: bool, on_colouring: Callable[[Colouring], None]) -> None:
        with gui.add_folder("Metrics"):
            self.text = gui.add_markdown("no truth.json in the project" if not has_truth else "run the pipeline")
            self.colouring = gui.add_dropdown("Colour detections by", ("review status", "evaluation"),
                                              initial_value="review status", disabled=not has_truth)
        self.colouring.on_update(lambda _: on_colouring(self.colouring.value))  # type: ignore[arg-type]

    def show(self, evaluation: Evaluation | None) -> None:
        if evaluation is None:
            return
        summary = evaluation.summary()
        overall = summary["overall"]
        lines = [f"recall **{overall['recall']:.2f}**, precision **{overall['precision']:.2f}**, "
                 f"F1 **{overall['f1']:.2f}** (TP {overall['tp']}, FP {overall['fp']}, FN {overall['fn']}); "
                 f"median error {overall['median_error_mm']} mm", "", "| type | TP | FP | FN |", "|---|---|---|---|"]
        lines += [f"| {kind} | {c['tp']} | {c['fp']} | {c['fn']} |" for kind, c in summary["per_type"].items()]
        self.text.content = "\n".join(lines)
