"""Consensus of depth and colour recognition (paper §2.4; DESIGN.md §3.7).

For each library object a Recognition Coherence Matrix R is built: rows are its colour candidates plus
"none", columns its depth candidates plus "none". An entry is α, from equation (1): |B_C ∪ B_D| / |B_CD|
(pixels of the union over pixels of the box enclosing both) when the boxes overlap, 0 when they do not,
and 0.5 when one side is "none". The largest entry is taken as a recognised instance and its row and
column deleted, until R is empty. The centre is equation (2): (ρ_D·c_D + ρ_C·c_C) / (ρ_D + ρ_C).
We add: one physical object gets one type — instances of all types are ranked by score and any instance
overlapping a better one is dropped.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from pipeline.recognition import Box, Match, box_area, intersection

MISSING_ALPHA = 0.5


@dataclass(frozen=True)
class Instance:
    """A recognised object on one wall, in pixels of its orthoimage."""

    type: str
    centre: tuple[float, float]
    box: Box
    rho_depth: float | None
    rho_colour: float | None
    alpha: float

    @property
    def source(self) -> Literal["depth", "colour", "both"]:
        if self.rho_depth is not None and self.rho_colour is not None:
            return "both"
        return "depth" if self.rho_depth is not None else "colour"

    @property
    def score(self) -> float:
        """Mean of the available ρ, scaled by how well the two boxes agree (one source: α = 0.5)."""
        rhos = [r for r in (self.rho_depth, self.rho_colour) if r is not None]
        return float(np.mean(rhos)) * (0.5 + 0.5 * self.alpha)


def alpha(colour_box: Box, depth_box: Box) -> float:
    """Equation (1) for two present boxes: union over enclosing box when they overlap, else 0."""
    shared = intersection(colour_box, depth_box)
    if shared == 0:
        return 0.0
    union = box_area(colour_box) + box_area(depth_box) - shared
    enclosing = (min(colour_box[0], depth_box[0]), min(colour_box[1], depth_box[1]),
                 max(colour_box[2], depth_box[2]), max(colour_box[3], depth_box[3]))
    return union / box_area(enclosing)


def coherence_matrix(colour: list[Match], depth: list[Match]) -> np.ndarray:
    """R, shape (len(colour) + 1, len(depth) + 1); the last row and column are "none"."""
    matrix = np.full((len(colour) + 1, len(depth) + 1), MISSING_ALPHA)
    for i, c in enumerate(colour):
        for j, d in enumerate(depth):
            matrix[i, j] = alpha(c.box, d.box)
    matrix[-1, -1] = -np.inf  # "none" with "none" is not an instance
    return matrix


def resolve(colour: list[Match], depth: list[Match]) -> list[Instance]:
    """Greedy selection on R for one object type."""
    matrix = coherence_matrix(colour, depth)
    rows, cols = len(colour), len(depth)
    instances = []
    while True:
        if not np.isfinite(matrix).any():
            break
        i, j = np.unravel_index(int(np.argmax(matrix)), matrix.shape)
        c = colour[i] if i < rows else None
        d = depth[j] if j < cols else None
        instances.append(_instance(c, d, float(matrix[i, j])))
        if i < rows:
            matrix[i, :] = -np.inf
        if j < cols:
            matrix[:, j] = -np.inf
    return instances


def _instance(c: Match | None, d: Match | None, value: float) -> Instance:
    if c is not None and d is not None:
        weight = c.rho + d.rho
        centre = ((d.rho * d.centre[0] + c.rho * c.centre[0]) / weight,
                  (d.rho * d.centre[1] + c.rho * c.centre[1]) / weight)
        box = (min(c.box[0], d.box[0]), min(c.box[1], d.box[1]), max(c.box[2], d.box[2]), max(c.box[3], d.box[3]))
        return Instance(d.type, centre, box, d.rho, c.rho, value)
    match = c if c is not None else d
    assert match is not None
    return Instance(match.type, match.centre, match.box, d.rho if d else None, c.rho if c else None, value)


def consensus(matches: list[Match], overlap: float) -> list[Instance]:
    """Per type RCM selection, then one type per physical object (best score wins overlaps).

    Args:
        matches: depth and colour matches of one wall, in pixels.
        overlap: the largest share of the smaller box two kept instances may have in common.

    Returns:
        One instance per physical object, best score first.
    """
    instances = []
    for kind in sorted({m.type for m in matches}):
        colour = [m for m in matches if m.type == kind and m.source == "colour"]
        depth = [m for m in matches if m.type == kind and m.source == "depth"]
        instances.extend(resolve(colour, depth))
    kept: list[Instance] = []
    for instance in sorted(instances, key=lambda x: (-x.score, x.type, x.centre)):
        if all(_overlap(instance.box, other.box) <= overlap for other in kept):
            kept.append(instance)
    return kept


def _overlap(a: Box, b: Box) -> float:
    """Shared pixels over the smaller box: a part of an object counts as the object."""
    return intersection(a, b) / max(min(box_area(a), box_area(b)), 1)
