"""The type of a recognised object, decided on every cue, with its runner-ups and a calibrated score.

The paper's candidates and consensus (§2.2–2.4) say where an object is and propose a type; here every
library type of the same footprint is weighed at that place (`features.type_cues`, `model.TypeModel`), the
most probable one is chosen, and the others are kept as alternatives.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from pipeline.classify.features import Cues, look_alikes, patterns, type_cues
from pipeline.classify.model import TypeModel, raw_confidence
from pipeline.consensus import Instance
from pipeline.library import Template
from pipeline.models import DetectParams

_ALTERNATIVES = 2
"""Runner-up types a detection lists."""


@dataclass(frozen=True)
class TypeDecision:
    type: str
    rho_depth: float | None
    """The chosen type's gradient correlation where it fits (the instance's own when the type stands)."""
    score: float
    """Calibrated probability that the detection is right."""
    alternatives: list[tuple[str, float]] = field(default_factory=list)
    """Runner-up types with the probability that each is the right one, best first."""
    cues: list[Cues] = field(default_factory=list)
    """Each candidate type's cues (empty when the type had no look-alike)."""


def decide_type(instance: Instance, relief_mm: np.ndarray, depth_mm: np.ndarray, rgb: np.ndarray,
                templates: list[Template], model: TypeModel, params: DetectParams) -> TypeDecision:
    """The instance's type among the library types of its footprint, and its calibrated score.

    Args:
        instance: a recognised object (consensus output), pixels.
        relief_mm: (H, W) float32 protrusion of the visible wall, mm, 0 where not seen.
        depth_mm: (H, W) float32 signed depth of the visible wall, mm, NaN where not seen or not wall.
        rgb: (H, W, 3) uint8 normalised colour.
        templates: the library at the orthoimage's pixel size.
        model: cue weights and score calibration.
        params: the footprint tolerance and the gradient smoothing of depth recognition.
    """
    by_name = {t.name: t for t in templates}
    rivals = look_alikes(by_name[instance.type], templates, params.footprint_tolerance / 3)
    placed_cues = [(t, c) for t in rivals if (c := type_cues(relief_mm, depth_mm, instance.centre, t,
                                                             sigma_px=params.gradient_sigma_px)) is not None]
    if len(placed_cues) < 2:
        score = float(model.calibrated(raw_confidence(1.0, instance.score)))
        return TypeDecision(instance.type, instance.rho_depth, score)
    fitted = next((c for _, c in placed_cues if c.type == instance.type), placed_cues[0][1])
    shown = patterns(rgb, fitted.centre, [t for t, _ in placed_cues])
    cues = [dataclasses.replace(c, pattern=value) for (_, c), value in zip(placed_cues, shown)]
    probabilities = model.probabilities(cues)
    order = np.argsort(-probabilities, kind="stable")
    best = cues[order[0]]
    top = float(probabilities[order[0]])
    score = float(model.calibrated(raw_confidence(top, instance.score)))
    rest = 1.0 - top
    alternatives = [(cues[k].type, float(probabilities[k]) * (1.0 - score) / rest if rest > 0 else 0.0)
                    for k in order[1 : 1 + _ALTERNATIVES]]
    rho = instance.rho_depth if best.type == instance.type else best.rho_depth
    return TypeDecision(best.type, rho, score, alternatives, cues)
