"""What depth and colour recognition share: candidate boxes and the matches they produce, in pixels."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

Box = tuple[int, int, int, int]
"""(x0, y0, x1, y1) pixels, end exclusive: columns x0 … x1 − 1, rows y0 … y1 − 1."""


@dataclass(frozen=True)
class Match:
    """A library object recognised at a place of a wall's orthoimage, by one of the two recognisers."""

    type: str
    source: Literal["depth", "colour"]
    box: Box
    """Where the template sits, at its known size."""
    centre: tuple[float, float]
    """(column, row) in pixels, fractional."""
    rho: float


def box_area(box: Box) -> int:
    return max(0, box[2] - box[0]) * max(0, box[3] - box[1])


def intersection(a: Box, b: Box) -> int:
    return box_area((max(a[0], b[0]), max(a[1], b[1]), min(a[2], b[2]), min(a[3], b[3])))


def iou(a: Box, b: Box) -> float:
    shared = intersection(a, b)
    return shared / max(box_area(a) + box_area(b) - shared, 1)


def expand(box: Box, margin_x: int, margin_y: int, shape: tuple[int, int]) -> Box:
    return (max(0, box[0] - margin_x), max(0, box[1] - margin_y), min(shape[1], box[2] + margin_x),
            min(shape[0], box[3] + margin_y))


def crop(image: np.ndarray, box: Box) -> np.ndarray:
    return image[box[1] : box[3], box[0] : box[2]]


def placed(centre: tuple[float, float], shape: tuple[int, int]) -> Box:
    """The box of a template of `shape` (h, w) centred at `centre` (column, row)."""
    x0 = int(round(centre[0] - shape[1] / 2))
    y0 = int(round(centre[1] - shape[0] / 2))
    return (x0, y0, x0 + shape[1], y0 + shape[0])


def cluster_nested(boxes: list[Box]) -> list[Box]:
    """Drop boxes lying fully inside another: the enclosing box is the prototype (paper §2.2)."""
    unique = sorted(set(boxes), key=lambda b: -box_area(b))
    kept: list[Box] = []
    for box in unique:
        if not any(k[0] <= box[0] and k[1] <= box[1] and k[2] >= box[2] and k[3] >= box[3] for k in kept):
            kept.append(box)
    return kept
