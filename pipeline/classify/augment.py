"""Training places rendered from a library's templates, so the learned classifier works before any review.

Each library type is drawn many times onto a patch of wall as a scan would show it: catalogue-like jitter of
its relief (level, scale of the face detail) and of its colour (faint detail, tint), a small rotation, scale
and shift, range noise, blur and missing pixels (point density), exposure and white balance. "Not an object"
places are plain wall, plates of a library footprint standing at a height no look-alike has, flat colour
patches (posters) and library objects displaced by most of their size. Every place is then described by
`descriptor.describe`, exactly as a scanned candidate is.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from pipeline.classify.descriptor import describe_windows, window
from pipeline.library import Template
from pipeline.models import OrthoParams
from pipeline.ortho import fill_pinholes

NOT_AN_OBJECT = "none"
"""The class of places where no library object is."""
_MARGIN_PX = 12
"""Wall drawn around the footprint (the descriptor's ring and the shifts fit in it)."""
_SPARSE_SHARE = 0.5
"""Renderings made as a sparse scan would show them."""
_SPARSE_POINTS_PER_PX = (0.1, 0.8)
_LEVEL_GAP_MM = 5.0
"""An unknown plate stands at least this far from every level of a library type of its footprint."""


def training_places(templates: list[Template], *, per_type: int, pixel_size_m: float, seed: int = 0
                    ) -> tuple[np.ndarray, list[str]]:
    """Descriptors of rendered places and their classes (a library type name or `NOT_AN_OBJECT`).

    Args:
        templates: the library at `pixel_size_m`.
        per_type: renderings per library type, and per distinct footprint for "not an object".
        pixel_size_m: metres per pixel of the templates.
        seed: the augmentations' random seed (the same seed renders the same places).

    Returns (n, descriptor.SIZE) float32 descriptors and their n class names.
    """
    rng = np.random.default_rng(seed)
    rows: list[np.ndarray] = []
    labels: list[str] = []
    drawings = [_Drawing.of(t) for t in templates]
    for template, drawing in zip(templates, drawings):
        windows = [_window(*_render(drawing, rng), template.shape, rng) for _ in range(per_type)]
        rows.append(_described(windows, template.shape, pixel_size_m))
        labels += [template.name] * per_type
    footprints = {t.shape: t for t in templates}
    for shape, template in footprints.items():
        levels = [_face_level(t) for t in templates if t.shape == shape and not t.depth_is_box]
        windows = [_window(*_not_an_object(template, drawings, levels, k % 4, rng), shape, rng)
                   for k in range(per_type)]
        rows.append(_described(windows, shape, pixel_size_m))
        labels += [NOT_AN_OBJECT] * per_type
    return np.concatenate(rows).astype(np.float32), labels


def _window(rgb: np.ndarray, depth: np.ndarray, shape: tuple[int, int], rng: np.random.Generator
            ) -> tuple[np.ndarray, np.ndarray]:
    """The descriptor's window of a rendered patch, about its centre give or take a pixel (as placed)."""
    centre = (depth.shape[1] / 2 + rng.uniform(-1.0, 1.0), depth.shape[0] / 2 + rng.uniform(-1.0, 1.0))
    return window(rgb, depth, centre, shape)


def _described(windows: list[tuple[np.ndarray, np.ndarray]], shape: tuple[int, int], pixel_size_m: float
               ) -> np.ndarray:
    rgb = np.stack([colour for colour, _ in windows])
    depth = np.stack([depth for _, depth in windows])
    return describe_windows(rgb, depth, shape, pixel_size_m=pixel_size_m)


def _face_level(template: Template) -> float:
    return float(np.median(template.depth_mm[2:-2, 2:-2])) if min(template.shape) > 4 else template.protrusion_mm


def _wall(shape: tuple[int, int], rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A patch of plain wall: colour of a painted wall (mostly light), depth 0."""
    height, width = shape[0] + 2 * _MARGIN_PX, shape[1] + 2 * _MARGIN_PX
    grey = rng.uniform(150.0, 250.0) if rng.random() < 0.8 else rng.uniform(60.0, 250.0)
    tint = rng.normal(0.0, 6.0, 3)
    rgb = np.broadcast_to(np.clip(grey + tint, 0, 255), (height, width, 3)).astype(np.float32)
    return rgb.copy(), np.zeros((height, width), np.float32)


@dataclass(frozen=True)
class _Drawing:
    """A template with what every rendering of it shares, worked out once (a median per rendering cost a
    tenth of training)."""

    template: Template
    level: float
    """`_face_level` of the template, mm."""
    plate: np.ndarray | None
    """(3,) median colour of its front (None without a colour template)."""

    @classmethod
    def of(cls, template: Template) -> _Drawing:
        colour = template.colour
        plate = None if colour is None else np.median(colour.reshape(-1, 3).astype(np.float32), axis=0)
        return cls(template, _face_level(template), plate)


def _render(drawing: _Drawing, rng: np.random.Generator, *, footprint: tuple[int, int] | None = None,
            offset_px: tuple[float, float] = (0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """The drawing's template on a patch of wall around `footprint` (default: its own) with every augmentation;
    (rgb uint8, depth mm with NaN holes)."""
    template = drawing.template
    rgb, depth = _wall(footprint or template.shape, rng)
    relief = template.depth_mm.astype(np.float32)
    level = drawing.level
    detail = (relief - level) * rng.uniform(0.6, 1.4)  # recesses and rockers differ from their drawing
    relief = np.where(relief > 0, (level + detail) * rng.normal(1.0, 0.03) + rng.normal(0.0, 1.0), 0.0)
    front = _catalogue_colour(drawing, rgb[0, 0], rng)
    matrix = _placement(template.shape, depth.shape, rng, offset_px)
    size = (depth.shape[1], depth.shape[0])
    cover = cv2.warpAffine(np.ones(template.shape, np.float32), matrix, size, flags=cv2.INTER_LINEAR)
    depth = cv2.warpAffine(np.maximum(relief, 0).astype(np.float32), matrix, size, flags=cv2.INTER_LINEAR)
    drawn = cv2.warpAffine(front, matrix, size, flags=cv2.INTER_LINEAR)
    rgb = drawn + (1.0 - cover[..., None]) * rgb
    return _scanned(rgb, depth, rng)


def _catalogue_colour(drawing: _Drawing, wall: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """The template's front with fainter or stronger detail and a tint (a catalogue image is not the product);
    the wall's colour where the template has none."""
    template = drawing.template
    if template.colour is None or drawing.plate is None:
        return np.broadcast_to(wall, template.shape + (3,)).astype(np.float32).copy()
    front = template.colour.astype(np.float32)
    contrast = rng.uniform(0.5, 1.5)
    return np.clip(drawing.plate + (front - drawing.plate) * contrast + rng.normal(0.0, 4.0, 3), 0,
                   255).astype(np.float32)


def _placement(shape: tuple[int, int], patch: tuple[int, int], rng: np.random.Generator,
               offset_px: tuple[float, float]) -> np.ndarray:
    """Affine map of a template into the patch's centre: rotation, scale and sub-pixel shift."""
    angle = rng.normal(0.0, 1.0)
    scale = rng.uniform(0.97, 1.03)
    centre = ((shape[1] - 1) / 2, (shape[0] - 1) / 2)
    matrix = cv2.getRotationMatrix2D(centre, angle, scale)
    matrix[0, 2] += (patch[1] - shape[1]) / 2 + rng.uniform(-1.0, 1.0) + offset_px[0]
    matrix[1, 2] += (patch[0] - shape[0]) / 2 + rng.uniform(-1.0, 1.0) + offset_px[1]
    return matrix


def _scanned(rgb: np.ndarray, depth: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """What a scan makes of a drawn patch: blur, range noise, exposure, white balance, and its point density:
    a few missing pixels, or (half the places) a sparse scan of 0.1–0.8 points a pixel whose pinholes the
    orthoimage fills from their neighbours (`ortho.fill_pinholes`), as far or grazing walls of a building are
    seen. Taught on dense renderings only, the network was sure of rockers and shutters a sparse scan cannot
    show, and outvoted the relief level that does tell a socket from a switch there."""
    depth = cv2.GaussianBlur(depth, (0, 0), rng.uniform(0.3, 1.0))
    depth = depth + _noise(rng, rng.uniform(0.5, 2.5), depth.shape)
    rgb = cv2.GaussianBlur(rgb, (0, 0), rng.uniform(0.3, 1.2))
    rgb = rgb * (rng.uniform(0.7, 1.25) * rng.uniform(0.92, 1.08, 3)).astype(np.float32)
    rgb = np.clip(rgb + _noise(rng, rng.uniform(1.0, 6.0), rgb.shape), 0, 255).astype(np.uint8)
    if rng.random() < _SPARSE_SHARE:
        observed = rng.random(depth.shape) < rng.uniform(*_SPARSE_POINTS_PER_PX)
        (rgb,), depth, seen = fill_pinholes([np.where(observed[..., None], rgb, 0).astype(np.uint8)],
                                            np.where(observed, depth, 0.0).astype(np.float32), observed,
                                            OrthoParams().pinhole_px)
        depth[~seen] = np.nan
    else:
        depth[rng.random(depth.shape) < rng.uniform(0.0, 0.2)] = np.nan
    return rgb, depth.astype(np.float32)


def _noise(rng: np.random.Generator, sigma: float, shape: tuple[int, ...]) -> np.ndarray:
    """Normal noise in float32, drawn as such: float64 draws and their conversion were a fifth of training."""
    return rng.standard_normal(shape, dtype=np.float32) * np.float32(sigma)


def _not_an_object(template: Template, drawings: list[_Drawing], levels: list[float], kind: int,
                   rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A place of `template`'s footprint where no library object is (four kinds, in turn)."""
    if kind == 1:  # a plate of this outline at a height no library type of it has (a thermostat)
        height = _free_level(levels, rng)
        plate = np.full(template.shape, height, np.float32)
        plate[[0, -1], :] = plate[:, [0, -1]] = 0.6 * height
        colour = np.clip(rng.uniform(60, 250) + rng.normal(0, 8, 3), 0, 255)
        stand_in = Template(template.entry, np.broadcast_to(colour, template.shape + (3,)).astype(np.uint8),
                            plate, depth_is_box=False)
        return _render(_Drawing.of(stand_in), rng)
    if kind == 2:  # a flat patch of colour (a poster, a sticker)
        colour = np.clip(rng.uniform(0, 255, 3), 0, 255).astype(np.uint8)
        flat = Template(template.entry, np.broadcast_to(colour, template.shape + (3,)).copy(),
                        np.full(template.shape, rng.uniform(0.0, 2.0), np.float32), depth_is_box=False)
        return _render(_Drawing.of(flat), rng)
    if kind == 3:  # a library object, displaced by most of the footprint
        other = drawings[int(rng.integers(len(drawings)))]
        direction = rng.normal(size=2)
        direction /= max(float(np.linalg.norm(direction)), 1e-6)
        shape = other.template.shape
        reach = (np.array([template.shape[1] + shape[1], template.shape[0] + shape[0]]) / 2
                 * rng.uniform(0.6, 0.9))  # overlapping the footprint by a rim at most
        offset = direction * reach
        return _render(other, rng, footprint=template.shape, offset_px=(float(offset[0]), float(offset[1])))
    rgb, depth = _wall(template.shape, rng)
    return _scanned(rgb, depth, rng)


def _free_level(levels: list[float], rng: np.random.Generator) -> float:
    """A protrusion 3–60 mm at least `_LEVEL_GAP_MM` from every level in `levels`."""
    for _ in range(100):
        height = float(rng.uniform(3.0, 60.0))
        if all(abs(height - level) >= _LEVEL_GAP_MM for level in levels):
            return height
    return 60.0
