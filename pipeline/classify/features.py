"""The cues that tell look-alike library types apart at a recognised place (issue 12).

The paper's gradient correlation (§2.2) compares shapes, and a socket and a switch on one 86 mm plate have
the same shape. What differs is measured here, per candidate type, with the template aligned where its
gradient correlates best: the *level* of the relief (a plate measured by a hundred pixels is known to a
fraction of a millimetre, against the wall's own depth noise), the *profile* left once the level is taken
out (recesses, rockers), and the grey-level *pattern* of the front (holes, marks) against the template's.
The last cues are the learned classifier's belief in the type (`learned`; one for a classifier trained from
the library alone, one for a classifier that also learned from reviews), so the fusion's weights are fitted
together with the other cues'.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from pipeline.depth import gradient_image
from pipeline.library import Template
from pipeline.recognition import Box, crop, placed

_PAD_PX = 5
"""Wall around a template, so its outline is part of its gradient image (as in depth recognition)."""
_SEARCH_PX = 2
"""How far from the recognised centre a candidate type's template may sit."""
_RIM_PX = 2
"""The rim of the footprint left out of level and profile: bevels and grazing returns, not the face."""
_RING_PX = 6
"""Width of the wall ring around the footprint whose relief gives the local depth noise."""
_SYSTEMATIC_MM = 0.4
"""What one product differs from its catalogue drawing by (and the orthoimage's bias), in relief level."""

FEATURES = ("level_z2", "profile", "rho_depth", "pattern", "learned_log_p", "reviewed_log_p", "points_log_l")
"""The cue vector of `Cues.vector`, in order."""


@dataclass(frozen=True)
class Cues:
    """How well one library type explains the wall at a recognised place."""

    type: str
    centre: tuple[float, float]
    """Where this type's template fits best (column, row), pixels."""
    rho_depth: float
    """Gradient correlation of the type's depth template there (the paper's ρ_D)."""
    level_mm: float
    """Median of scanned minus template relief over the face: 0 when the plate stands as proud as drawn."""
    level_z: float
    """`level_mm` over its uncertainty (the wall's noise over the face's pixels, and product tolerance)."""
    profile: float
    """Residual relief left once the level is removed, in units of the wall's depth noise (≥ 0)."""
    pattern: float = 0.0
    """Correlation of the grey front with what sets the type's colour template apart from its look-alikes'
    (their mean taken out), so that the shared plate does not count (0 without a colour template)."""
    learned_log_p: float = 0.0
    """Log of the library-trained classifier's probability of this type at the place (`learned`), floored:
    the fusion is a product of experts whose exponent is the cue's weight."""
    reviewed_log_p: float = 0.0
    """The same from a classifier that also learned from the project's reviews (then `learned_log_p` is 0):
    one that has seen this project's products earns its own, larger weight."""
    points_log_l: float = 0.0
    """The raw points' log-likelihood under this type's grey front against its look-alikes of one shape
    (`points.log_likelihoods`: clipped, mean 0 over them); 0 without points, with too few, or without a shape
    sharer."""

    def vector(self) -> np.ndarray:
        return np.array([self.level_z**2, self.profile, self.rho_depth, self.pattern, self.learned_log_p,
                         self.reviewed_log_p, self.points_log_l])


def look_alikes(template: Template, templates: list[Template], tolerance: float) -> list[Template]:
    """The templates a recognised `template` could be instead: same footprint within `tolerance`, and a depth
    image (the cues compare reliefs). `template` itself is among them."""
    height, width = template.shape
    return [t for t in templates if not t.depth_is_box
            and abs(t.shape[0] - height) <= max(1, tolerance * height)
            and abs(t.shape[1] - width) <= max(1, tolerance * width)]


def type_cues(relief_mm: np.ndarray, depth_mm: np.ndarray, centre: tuple[float, float],
              template: Template, *, sigma_px: float) -> Cues | None:
    """The relief cues of `template` at `centre`; None where its neighbourhood leaves the image.

    Args:
        relief_mm: (H, W) float32 protrusion of the visible wall, mm (0 where not seen, as depth recognition
            correlates it).
        depth_mm: (H, W) float32 signed depth of the visible wall, mm, NaN where not seen or not wall.
        centre: the recognised centre (column, row), pixels.
        template: the candidate type at the orthoimage's pixel size.
        sigma_px: smoothing of depth before its gradient is correlated.
    """
    height, width = template.shape
    margin = _PAD_PX + _SEARCH_PX
    box = placed(centre, template.shape)
    area = (box[0] - margin, box[1] - margin, box[2] + margin, box[3] + margin)
    if area[0] < 0 or area[1] < 0 or area[2] > relief_mm.shape[1] or area[3] > relief_mm.shape[0]:
        return None
    template_gradient = gradient_image(np.pad(template.depth_mm, _PAD_PX), sigma_px)
    scores = cv2.matchTemplate(gradient_image(crop(relief_mm, area), sigma_px), template_gradient,
                               cv2.TM_CCOEFF_NORMED)
    _, rho, _, (x, y) = cv2.minMaxLoc(np.nan_to_num(scores))
    fitted: Box = (area[0] + x + _PAD_PX, area[1] + y + _PAD_PX, area[0] + x + _PAD_PX + width,
                   area[1] + y + _PAD_PX + height)
    face = np.zeros(template.shape, bool)
    face[_RIM_PX:-_RIM_PX, _RIM_PX:-_RIM_PX] = True
    face &= np.isfinite(crop(depth_mm, fitted))
    noise = _wall_noise(depth_mm, fitted)
    if face.sum() < 10:
        return Cues(template.name, _centre(fitted), float(rho), 0.0, 0.0, 0.0)
    residual = (crop(depth_mm, fitted) - template.depth_mm)[face]
    level = float(np.median(residual))
    uncertainty = np.sqrt(noise**2 / face.sum() * 4 + _SYSTEMATIC_MM**2)  # ×4: neighbouring pixels share points
    profile = float(np.sqrt(np.mean((residual - level) ** 2))) / noise
    return Cues(template.name, _centre(fitted), float(rho), level, level / uncertainty, profile)


def _centre(box: Box) -> tuple[float, float]:
    return ((box[0] + box[2]) / 2, (box[1] + box[3]) / 2)


def _wall_noise(depth_mm: np.ndarray, box: Box) -> float:
    """Robust spread of the wall's depth in a ring around `box`, mm (at least 0.3 mm)."""
    outer = (max(0, box[0] - _RING_PX), max(0, box[1] - _RING_PX), min(depth_mm.shape[1], box[2] + _RING_PX),
             min(depth_mm.shape[0], box[3] + _RING_PX))
    ring = np.isfinite(crop(depth_mm, outer))
    ring[box[1] - outer[1] - 1 : box[3] - outer[1] + 1, box[0] - outer[0] - 1 : box[2] - outer[0] + 1] = False
    values = crop(depth_mm, outer)[ring]
    values = values[np.abs(values) < 5.0]  # another object's edge in the ring is not wall noise
    if values.size < 10:
        return 1.0
    return max(0.3, 1.4826 * float(np.median(np.abs(values - np.median(values)))))


def patterns(rgb: np.ndarray, centre: tuple[float, float], templates: list[Template]) -> list[float]:
    """Per template, the mean product of the standardised grey front at `centre` with the template's
    standardised grey front minus the mean of all `templates`' (a linear discriminant between look-alikes;
    brightness and contrast of the scan do not count). 0 for a template without colour."""
    shape = templates[0].shape
    box = placed(centre, shape)
    if box[0] < 0 or box[1] < 0 or box[2] > rgb.shape[1] or box[3] > rgb.shape[0]:
        return [0.0] * len(templates)
    front = _standard(_grey(crop(rgb, box)))
    drawn = [None if t.colour is None else _standard(cv2.resize(_grey(t.colour), (shape[1], shape[0])))
             for t in templates]
    present = [d for d in drawn if d is not None]
    if len(present) < 2:
        return [0.0] * len(templates)
    mean = np.mean(present, axis=0)
    return [0.0 if d is None else float(np.mean(front * (d - mean))) for d in drawn]


def _standard(image: np.ndarray) -> np.ndarray:
    return (image - image.mean()) / max(float(image.std()), 1e-3)


def _grey(image: np.ndarray) -> np.ndarray:
    """Grey, slightly blurred: sub-pixel misalignment of small details must not decide."""
    grey = cv2.cvtColor(np.ascontiguousarray(image, np.uint8), cv2.COLOR_RGB2GRAY).astype(np.float32)
    return cv2.GaussianBlur(grey, (0, 0), 0.8)

