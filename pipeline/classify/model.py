"""The type decision and its calibrated score (issue 12).

Each candidate type's cues (`features.Cues`) are weighed linearly, and the types compete in a softmax: a
conditional logit, whose weights are fitted on pairs (the right type's cues minus a wrong one's, a logistic
regression without intercept). The detection's score is then mapped to the share of detections that were
right at that score (Platt scaling on seeds that are not the evaluation seeds), so that it means a
probability. Both are fitted by `fit_weights` and `fit_calibration` and stored in `model.json` next to this
module: numbers, never a pickle.
"""

from __future__ import annotations

import functools
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from sklearn.linear_model import LogisticRegression

from pipeline import atomic
from pipeline.classify.features import FEATURES, Cues

MODEL_FILE = Path(__file__).with_name("model.json")


@dataclass(frozen=True)
class TypeModel:
    weights: tuple[float, ...]
    """Per `FEATURES` entry: how much a unit of that cue raises a type's log-odds."""
    calibration_x: tuple[float, ...]
    calibration_y: tuple[float, ...]
    """Raw confidence → probability of being right: increasing knots, linear between, clipped outside."""

    def probabilities(self, cues: list[Cues]) -> np.ndarray:
        """Softmax over the candidate types of their weighed cues."""
        logits = np.array([c.vector() for c in cues]) @ np.array(self.weights)
        logits -= logits.max()
        odds = np.exp(logits)
        return odds / odds.sum()

    def calibrated(self, raw: float | np.ndarray) -> np.ndarray:
        """The probability that a detection of raw confidence `raw` (in [0, 1]) is right; non-decreasing."""
        return np.asarray(np.interp(raw, self.calibration_x, self.calibration_y))

    def save(self, path: Path = MODEL_FILE) -> None:
        atomic.write_text(path, json.dumps({"features": list(FEATURES), "weights": list(self.weights),
                                            "calibration": {"x": list(self.calibration_x),
                                                            "y": list(self.calibration_y)}}, indent=1))


@functools.lru_cache(maxsize=1)
def load_model(path: Path = MODEL_FILE) -> TypeModel:
    """The stored model (bundled with the package; its features must be today's)."""
    stored = json.loads(path.read_text())
    if tuple(stored["features"]) != FEATURES:
        raise ValueError(f"{path}: fitted for features {stored['features']}, not {list(FEATURES)}")
    return TypeModel(tuple(stored["weights"]), tuple(stored["calibration"]["x"]),
                     tuple(stored["calibration"]["y"]))


_LEVEL_Z_FITS = 3.0
"""A relief level this many of its uncertainties off the template's is still the template's (|z| of the right
type ≤ 2.7 at the 67 look-alike places of calibration seeds 101–109, 95 % ≤ 2.0)."""
_PROFILE_FITS = 2.5
"""Likewise the residual profile, in units of the wall's noise (right types ≤ 2.2 there, median 1.4)."""
_PROFILE_SPREAD = 0.5
"""How far beyond `_PROFILE_FITS` counts as one unit of misfit."""
_DRAWING_SHARE = 0.05
"""What a deep product's relief level may differ from its drawing by, as a share of its protrusion."""


def relief_fit(cues: Cues, *, profile: bool = True, protrusion_mm: float = 0.0) -> float:
    """In (0, 1]: 1 while the type's relief agrees with the scan within what noise explains, falling as a normal
    density beyond it. The softmax only says which type fits *best*; this says whether the best fits at all.

    Args:
        cues: the chosen type's cues.
        profile: judge the profile too. Not for a type without look-alikes: its drawing may depart from the
            product's shape far beyond the noise when right (an extinguisher's profile by 13–36 noise units, a call
            point's by 3), and there the profile was never a cue.
        protrusion_mm: the template's; its level may also be off by `_DRAWING_SHARE` of it (an extinguisher drawn
            190 mm deep stood 1.5 mm off, 3.7 uncertainties of a plate's level).
    """
    misfit = 0.0
    if cues.level_z != 0.0:
        uncertainty = abs(cues.level_mm / cues.level_z)
        allowed = max(_LEVEL_Z_FITS * uncertainty, _DRAWING_SHARE * protrusion_mm)
        misfit = max(0.0, abs(cues.level_mm) - allowed) / uncertainty
    if profile:
        misfit += max(0.0, cues.profile - _PROFILE_FITS) / _PROFILE_SPREAD
    return float(np.exp(-0.5 * misfit**2))


def raw_confidence(type_probability: float, recognition_score: float, fit: float = 1.0) -> float:
    """What is calibrated: that the type is the right one, times how well the object was recognised at all, times
    how well the chosen type's relief fits (`relief_fit`; 1 where no relief was compared)."""
    return type_probability * recognition_score * fit


def fit_weights(samples: list[tuple[list[Cues], int]]) -> tuple[float, ...]:
    """Conditional-logit weights from places whose right type is known.

    The cues are on very different scales (a squared z-score runs to hundreds, a pattern correlation to
    tenths), so the regression sees them standardised and its weights are scaled back.

    Args:
        samples: per place, the cues of each candidate type and the index of the right one.
    """
    differences = []
    for cues, right in samples:
        for k, other in enumerate(cues):
            if k != right:
                differences.append(cues[right].vector() - other.vector())
    if not differences:
        raise ValueError("no place with look-alike candidates to learn from")
    x = np.array(differences)
    scale = np.where(x.std(axis=0) > 0, x.std(axis=0), 1.0)
    x = np.concatenate([x, -x]) / scale
    y = np.concatenate([np.ones(len(differences)), np.zeros(len(differences))])
    model = LogisticRegression(fit_intercept=False, C=10.0, max_iter=1000).fit(x, y)
    return tuple(float(w) for w in model.coef_[0] / scale)


_ONE_WEIGHT_GRID = np.linspace(0.0, 10.0, 1001)
"""A vote's weight is searched here: never against its own evidence."""
_C = 10.0
"""The inverse strength of the weights' L2 penalty on standardised cues, as `fit_weights`' regression has it."""


def fit_one_weight(samples: list[tuple[list[Cues], int]], weights: tuple[float, ...], index: int
                   ) -> tuple[float, ...]:
    """`weights` with entry `index` replaced by the one on `_ONE_WEIGHT_GRID` that maximises the conditional
    logit's likelihood of the right types, penalised as `fit_weights` penalises (a cue that separates the
    calibration places would otherwise take any weight); the others kept (refitting all of them at once is
    unstable, see the README's issue 12)."""
    if not samples:
        raise ValueError("no place with look-alike candidates to learn from")
    base = np.array(weights)
    base[index] = 0.0
    fixed = [np.array([c.vector() for c in cues]) @ base for cues, _ in samples]
    cue = [np.array([c.vector()[index] for c in cues]) for cues, _ in samples]
    differences = np.concatenate([values[right] - np.delete(values, right) for values, (_, right) in zip(cue, samples)])
    scale = float(differences.std()) or 1.0

    def log_likelihood(w: float) -> float:
        total = 0.0
        for logits, values, (_, right) in zip(fixed, cue, samples):
            z = logits + w * values
            total += float(z[right] - z.max() - np.log(np.exp(z - z.max()).sum()))
        # the regression sees each difference twice (x and −x): its penalty over one likelihood is halved
        return total - (w * scale) ** 2 / (4 * _C)

    scores = [log_likelihood(float(w)) for w in _ONE_WEIGHT_GRID]
    base[index] = float(_ONE_WEIGHT_GRID[int(np.argmax(scores))])
    return tuple(float(w) for w in base)


def fit_calibration(raw: np.ndarray, right: np.ndarray, knots: int = 51) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Knots of a logistic curve (Platt scaling on the raw confidence's log-odds) mapping raw confidences to
    the share of right detections; smoother than isotonic steps where wrong detections are few."""
    odds = _log_odds(raw)[:, None]
    model = LogisticRegression(C=10.0, max_iter=1000).fit(odds, right.astype(int))
    if model.coef_[0, 0] <= 0:
        raise ValueError("the raw confidence does not rise with the share of right detections")
    x = np.linspace(0.0, 1.0, knots)
    y = model.predict_proba(_log_odds(x)[:, None])[:, 1]
    return tuple(float(v) for v in x), tuple(float(v) for v in np.maximum.accumulate(y))


def _log_odds(p: np.ndarray) -> np.ndarray:
    clipped = np.clip(p, 1e-4, 1 - 1e-4)
    return np.log(clipped / (1 - clipped))
