"""A wall orthoimage with planted finish regions, drawn with the example building's looks (no scanning): sparse
pixels as a scan leaves them, colour under a lamp's light with noise, range noise by finish."""

from __future__ import annotations

import numpy as np

from examples.building.finishes import FinishRegion, _look, look
from examples.building.plan import Room
from pipeline.finishes.classes import FINISHES, Finish
from pipeline.geometry import WallFrame
from pipeline.wallimages import WallImage
from pipeline.walls import Wall

PIXEL_M = 0.005
WIDTH_M, HEIGHT_M = 4.0, 2.5
LAYOUT: tuple[tuple[Finish, tuple[float, float, float, float]], ...] = (
    ("plaster", (0.0, 0.0, WIDTH_M, HEIGHT_M)),
    ("wood", (0.0, 0.0, 2.0, 1.0)),
    ("tiles", (2.0, 0.0, 4.0, 1.4)),
    ("glass", (0.3, 1.3, 1.5, 2.1)),
    ("concrete", (1.6, 1.2, 2.6, 2.5)),
    ("wallpaper", (2.7, 1.5, 4.0, 2.5)),
)
"""Painting order: a later region covers an earlier one."""
_NOISE_MM: dict[str, float] = {"tiles": 3.0, "glass": 2.5}


def planted_wall(seed: int, *, seen_share: float = 0.6, light: float = 0.75) -> tuple[WallImage, np.ndarray]:
    """The planted wall of `seed` (its looks and noise drawn from it) and its (H, W) true finish per pixel."""
    rng = np.random.default_rng(seed)
    room = Room("R", "S", "Office", "office", 0, 0, 4, 4, tuple(rng.uniform(200, 240, 3)))  # type: ignore[arg-type]
    regions = [FinishRegion("W1", finish, rect, *_look(finish, room, rng)) for finish, rect in LAYOUT]
    rows, cols = int(round(HEIGHT_M / PIXEL_M)), int(round(WIDTH_M / PIXEL_M))
    s = np.broadcast_to((np.arange(cols) + 0.5) * PIXEL_M, (rows, cols)).ravel()
    t = np.broadcast_to(((rows - 1 - np.arange(rows)) + 0.5)[:, None] * PIXEL_M, (rows, cols)).ravel()
    colour = np.zeros((rows * cols, 3))
    classes = np.zeros(rows * cols, np.uint8)
    noise_mm = np.full(rows * cols, 1.0)
    for region in regions:
        u0, v0, u1, v1 = region.rect
        inside = (s >= u0) & (s < u1) & (t >= v0) & (t < v1)
        colour[inside] = look(region, s[inside], t[inside])
        classes[inside] = FINISHES.index(region.finish) + 1
        noise_mm[inside] = _NOISE_MM.get(region.finish, 1.0)
    colour = colour * light * float(rng.uniform(0.9, 1.1)) + rng.normal(0, 2.0, colour.shape)
    valid = rng.random(rows * cols) < seen_share
    rgb = np.where(valid[:, None], np.clip(np.rint(colour), 0, 255), 0).astype(np.uint8).reshape(rows, cols, 3)
    depth = np.where(valid, rng.normal(0, 1, rows * cols) * noise_mm, np.nan).astype(np.float32).reshape(rows, cols)
    valid = valid.reshape(rows, cols)
    frame = WallFrame(np.zeros(3), np.array([1.0, 0, 0]), np.array([0, 0, 1.0]), np.array([0, -1.0, 0]))
    wall = Wall(frame.origin, frame.normal, WIDTH_M, HEIGHT_M, int(valid.sum()), 0.001, "W1")
    count = valid.astype(np.uint16)
    image = WallImage(wall.record(np.zeros(3)), wall, rgb, rgb, depth, count, valid, valid.copy(),
                      np.zeros_like(valid))
    return image, classes.reshape(rows, cols)
