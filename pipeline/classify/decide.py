"""The type of a recognised object, decided on every cue, with its runner-ups and a calibrated score.

The paper's candidates and consensus (§2.2–2.4) say where an object is and propose a type; here every
library type of the same footprint is weighed at that place (`features.type_cues`, `model.TypeModel`), the
learned classifier's probabilities (`learned.Classifier`) among the cues, the most probable one is chosen,
and the others are kept as alternatives.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from pipeline.classify.descriptor import describe
from pipeline.classify.features import Cues, look_alikes, patterns, type_cues
from pipeline.classify.learned import Classifier
from pipeline.classify.model import TypeModel, raw_confidence, relief_fit
from pipeline.classify.points import WallPoints, grey_front, log_likelihoods, one_shape
from pipeline.consensus import Instance
from pipeline.library import Template
from pipeline.models import DetectParams
from pipeline.recognition import placed

_ALTERNATIVES = 2
"""Runner-up types a detection lists."""
_LOG_P_FLOOR = float(np.log(1e-3))
"""The learned cue's floor: one confident network must not veto every other cue."""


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
    relief_fit: float = 1.0
    """How well the chosen type's relief fits the scan (`model.relief_fit`; 1 where no relief was compared)."""


def decide_type(instance: Instance, relief_mm: np.ndarray, depth_mm: np.ndarray, rgb: np.ndarray,
                templates: list[Template], model: TypeModel, params: DetectParams, *,
                classifier: Classifier | None = None, pixel_size_m: float = 0.005,
                points: WallPoints | None = None) -> TypeDecision:
    """The instance's type among the library types of its footprint, and its calibrated score.

    Args:
        instance: a recognised object (consensus output), pixels.
        relief_mm: (H, W) float32 protrusion of the visible wall, mm, 0 where not seen.
        depth_mm: (H, W) float32 signed depth of the visible wall, mm, NaN where not seen or not wall.
        rgb: (H, W, 3) uint8 normalised colour.
        templates: the library at the orthoimage's pixel size.
        model: cue weights and score calibration.
        params: the footprint tolerance and the gradient smoothing of depth recognition.
        classifier: the learned classifier of the library (None: its cue counts for no type).
        pixel_size_m: metres per pixel of the images.
        points: the wall's raw points, read near the place when look-alikes of one shape compete (None: that
            cue counts for no type).
    """
    by_name = {t.name: t for t in templates}
    rivals = [_as_installed(t, classifier) for t in look_alikes(by_name[instance.type], templates,
                                                              params.footprint_tolerance / 3)]
    placed_cues = [(t, c) for t in rivals if (c := type_cues(relief_mm, depth_mm, instance.centre, t,
                                                             sigma_px=params.gradient_sigma_px)) is not None]
    if len(placed_cues) < 2:
        fit = 1.0
        if placed_cues:
            template, cue = placed_cues[0]
            fit = relief_fit(cue, profile=False, protrusion_mm=template.protrusion_mm)
        score = float(model.calibrated(raw_confidence(1.0, instance.score, fit)))
        return TypeDecision(instance.type, instance.rho_depth, score, relief_fit=fit)
    fitted = next((c for _, c in placed_cues if c.type == instance.type), placed_cues[0][1])
    shown = patterns(rgb, fitted.centre, [t for t, _ in placed_cues])
    learned = _learned_log_p(classifier, rgb, depth_mm, fitted.centre, by_name[instance.type].shape,
                             [c.type for _, c in placed_cues], pixel_size_m)
    raw = _points_log_l(points, [t for t, _ in placed_cues], instance.type, fitted.centre)
    reviewed = classifier is not None and classifier.reviewed > 0
    cues = [dataclasses.replace(c, pattern=value, learned_log_p=0.0 if reviewed else log_p,
                                reviewed_log_p=log_p if reviewed else 0.0, points_log_l=log_l)
            for (_, c), value, log_p, log_l in zip(placed_cues, shown, learned, raw)]
    probabilities = model.probabilities(cues)
    order = np.argsort(-probabilities, kind="stable")
    best = cues[order[0]]
    top = float(probabilities[order[0]])
    fit = relief_fit(best, protrusion_mm=by_name[best.type].protrusion_mm)
    score = float(model.calibrated(raw_confidence(top, instance.score, fit)))
    rest = 1.0 - top
    alternatives = [(cues[k].type, float(probabilities[k]) * (1.0 - score) / rest if rest > 0 else 0.0)
                    for k in order[1 : 1 + _ALTERNATIVES]]
    rho = instance.rho_depth if best.type == instance.type else best.rho_depth
    return TypeDecision(best.type, rho, score, alternatives, cues, fit)


def _learned_log_p(classifier: Classifier | None, rgb: np.ndarray, depth_mm: np.ndarray,
                   centre: tuple[float, float], shape: tuple[int, int], types: list[str],
                   pixel_size_m: float) -> list[float]:
    """Per type, the log of the classifier's probability at the place (floored); 0 for all without one."""
    if classifier is None:
        return [0.0] * len(types)
    probabilities = classifier.probabilities(describe(rgb, depth_mm, centre, shape, pixel_size_m=pixel_size_m)[None])[0]
    index = {name: k for k, name in enumerate(classifier.classes)}
    return [max(_LOG_P_FLOOR, float(np.log(max(probabilities[index[t]], 1e-12)))) if t in index else _LOG_P_FLOOR
            for t in types]


def _points_log_l(points: WallPoints | None, templates: list[Template], chosen: str,
                  centre: tuple[float, float]) -> list[float]:
    """Per type, the raw points' log-likelihood among the types of `chosen`'s shape (`points.log_likelihoods`);
    0 for the others, and for all without points, with too few or with no type of that shape but `chosen`."""
    values = [0.0] * len(templates)
    sharing = one_shape(templates, chosen)
    if points is None or len(sharing) < 2:
        return values
    plate = points.near(placed(centre, templates[sharing[0]].shape))
    found = log_likelihoods(plate, [grey_front(templates[k]) for k in sharing])
    if found is not None:
        for k, value in zip(sharing, found):
            values[k] = float(value)
    return values


def _as_installed(template: Template, classifier: Classifier | None) -> Template:
    """`template` with its relief raised by what the reviews measured this project's products to stand above
    their drawing (`Classifier.level_offsets_mm`); as drawn without reviews."""
    offset = 0.0 if classifier is None else dict(classifier.level_offsets_mm).get(template.name, 0.0)
    if offset == 0.0:
        return template
    raised = np.where(template.depth_mm > 0, template.depth_mm + offset, 0.0).astype(np.float32)
    return dataclasses.replace(template, depth_mm=raised)
