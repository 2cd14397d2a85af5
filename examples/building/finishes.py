"""Wall finishes of the example building, per region of each face, and how each looks to the scanner.

Every face starts in its room's base finish (painted plaster, wallpaper in some offices, exposed concrete in the
stairwell and some stores); on top come a feature wall of another finish, a wood-panelled dado, the bathrooms'
and the kitchen's tiles (`House.tiles`) and a glazed panel (back-painted glass) in corridors and meeting rooms.
Regions are rectangles in face metres, painted in order (a later region covers an earlier one), so the truth is
exact. Looks vary by seed (tones, board widths, patterns); everything is drawn from its own random stream, so
the rest of the building (plan, components, stations) is the same as without finishes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from examples.building.plan import Face, Plan, Room
from pipeline.finishes.classes import Finish

Rect = tuple[float, float, float, float]
"""(u0, v0, u1, v1), face metres."""

WALLPAPER_COLOURS = ((226.0, 214.0, 190.0), (200.0, 214.0, 204.0), (214.0, 196.0, 204.0), (190.0, 204.0, 222.0),
                     (230.0, 226.0, 206.0))
WOOD_TONES = ((188.0, 140.0, 92.0), (160.0, 112.0, 70.0), (128.0, 86.0, 54.0), (176.0, 128.0, 96.0))
GLASS_TINTS = ((40.0, 92.0, 88.0), (48.0, 52.0, 58.0), (40.0, 64.0, 110.0), (70.0, 96.0, 60.0))
GLOSSY: frozenset[Finish] = frozenset({"tiles", "glass"})
"""Finishes the scanner's flash reflects off head on, and whose range is noisier (their own meshes)."""


@dataclass(frozen=True)
class FinishRegion:
    """One rectangle of a face in one finish, with what its look depends on."""

    face: str
    finish: Finish
    rect: Rect
    colour: tuple[float, float, float]
    """Base colour, RGB 0–255."""
    accent: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Second colour of a pattern (wallpaper), RGB 0–255."""
    scale_m: float = 0.1
    """Pattern pitch: wallpaper stripes, wood boards."""
    pattern: int = 0
    """Wallpaper: 0 stripes, 1 diamonds."""


def plan_finishes(plan: Plan, tiles: list[tuple[str, float, float, float, float]], seed: int) -> list[FinishRegion]:
    """Every face's finish regions in painting order: base, feature wall, dado, tiles, glass panel."""
    rng = np.random.default_rng([seed, 7])
    regions: list[FinishRegion] = []
    bases = _base_finishes(plan, rng)
    for room in plan.rooms:
        faces = [f for f in plan.faces if f.room == room.id]
        base = bases[room.id]
        look = _look(base, room, rng)
        regions += [FinishRegion(f.id, base, (0.0, 0.0, f.width, f.height), *look) for f in faces]
        if room.kind in ("office", "meeting") and rng.random() < 0.6:
            feature = faces[int(rng.integers(len(faces)))]
            other: Finish = "wallpaper" if base != "wallpaper" else "plaster"
            regions.append(FinishRegion(feature.id, other, (0.0, 0.0, feature.width, feature.height),
                                        *_look(other, room, rng)))
        if room.kind == "meeting" or (room.kind in ("office", "corridor") and rng.random() < 0.45):
            top = float(rng.uniform(0.9, 1.15))
            wood = _look("wood", room, rng)
            regions += [FinishRegion(f.id, "wood", (0.0, 0.0, f.width, top), *wood) for f in faces]
        if room.kind in ("corridor", "meeting"):
            panel = _glass_panel(plan, faces, rng)
            if panel is not None:
                regions.append(FinishRegion(panel[0], "glass", panel[1], *_look("glass", room, rng)))
    tile_colour = (200.0, 222.0, 232.0)  # `scene.tiled` draws them
    regions += [FinishRegion(face, "tiles", (u0, v0, u1, v1), tile_colour, scale_m=0.15)
                for face, u0, v0, u1, v1 in tiles]
    return regions


def _base_finishes(plan: Plan, rng: np.random.Generator) -> dict[str, Finish]:
    """Concrete in the stairwell (and some stores), wallpaper in some offices (at least one per building)."""
    bases: dict[str, Finish] = {}
    for room in plan.rooms:
        if room.kind == "stair" or (room.kind == "storage" and rng.random() < 0.5):
            bases[room.id] = "concrete"
        elif room.kind in ("office", "meeting") and rng.random() < 0.35:
            bases[room.id] = "wallpaper"
        else:
            bases[room.id] = "plaster"
    if "wallpaper" not in bases.values():
        offices = [r.id for r in plan.rooms if r.kind == "office"]
        bases[offices[int(rng.integers(len(offices)))]] = "wallpaper"
    return bases


def _look(finish: Finish, room: Room, rng: np.random.Generator
          ) -> tuple[tuple[float, float, float], tuple[float, float, float], float, int]:
    """(colour, accent, scale_m, pattern) of a finish in a room."""
    def pick(options: tuple[tuple[float, float, float], ...]) -> tuple[float, float, float]:
        colour = np.array(options[int(rng.integers(len(options)))]) + rng.uniform(-6, 6, 3)
        return float(colour[0]), float(colour[1]), float(colour[2])

    if finish == "wallpaper":
        base = pick(WALLPAPER_COLOURS)
        contrast = float(rng.uniform(14, 24))
        accent = (base[0] - contrast, base[1] - contrast * 0.8, base[2] - contrast * 1.1)
        return base, accent, float(rng.uniform(0.04, 0.08)), int(rng.integers(2))
    if finish == "wood":
        return pick(WOOD_TONES), (0.0, 0.0, 0.0), float(rng.uniform(0.09, 0.14)), 0
    if finish == "glass":
        return pick(GLASS_TINTS), (0.0, 0.0, 0.0), 0.0, 0
    if finish == "concrete":
        grey = float(rng.uniform(150, 180))
        return (grey + 2, grey, grey - 4), (0.0, 0.0, 0.0), float(rng.uniform(0.1, 0.15)), 0
    return room.paint, (0.0, 0.0, 0.0), 0.0, 0


def _glass_panel(plan: Plan, faces: list[Face], rng: np.random.Generator) -> tuple[str, Rect] | None:
    """A glazed panel 1–1.8 m wide from ~0.9 to ~2 m on a face wide enough, clear of its doors and windows."""
    wide = [f for f in faces if f.width >= 2.5]
    for _ in range(30):
        if not wide:
            return None
        face = wide[int(rng.integers(len(wide)))]
        width = float(rng.uniform(1.0, min(1.8, face.width - 1.0)))
        u0 = float(rng.uniform(0.4, face.width - width - 0.4))
        rect = (u0, float(rng.uniform(0.85, 1.0)), u0 + width, min(float(rng.uniform(1.9, 2.1)), face.height - 0.3))
        if all(rect[2] + 0.1 < o.u0 or rect[0] - 0.1 > o.u1 for o in plan.openings[face.id]):
            return face.id, rect
    return None


def finish_albedo(face: Face, regions: list[FinishRegion]):
    """Albedo (n, 3) → (n, 3) of a face's matte surface: each point in the look of the last region holding it."""
    def albedo(points: np.ndarray) -> np.ndarray:
        s, t, _ = face.to_wall(points)
        colour = np.zeros((len(points), 3))
        for region in regions:
            u0, v0, u1, v1 = region.rect
            inside = (s >= u0) & (s <= u1) & (t >= v0) & (t <= v1)
            if inside.any():
                colour[inside] = look(region, s[inside], t[inside])
        return colour

    return albedo


def look(region: FinishRegion, s: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(n, 3) colour of `region` at face coordinates s, t (metres)."""
    base = np.array(region.colour)
    finish = region.finish
    if finish == "plaster":
        return base + (2.0 * np.sin(s * 37.0) * np.sin(t * 23.0))[:, None]
    if finish == "wallpaper":
        pitch = region.scale_m
        if region.pattern == 0:
            on = np.mod(s, pitch) < pitch * 0.45
        else:
            on = (np.abs(np.mod(s, pitch) - pitch / 2) + np.abs(np.mod(t, 1.4 * pitch) - 0.7 * pitch)) < pitch * 0.3
        return np.where(on[:, None], np.array(region.accent), base)
    if finish == "wood":
        board = np.floor(s / region.scale_m)
        tone = 14.0 * np.sin(board * 12.9898 + 3.1)
        grain = 9.0 * np.sin(t * 60.0 + 4.0 * np.sin(s * 31.0 + board)) * np.sin(s * 211.0)
        colour = base + (tone + grain)[:, None] * np.array([1.0, 0.8, 0.6])
        joint = np.mod(s, region.scale_m) < 0.004
        colour[joint] = base * 0.45
        return colour
    if finish == "glass":
        sheen = 10.0 * np.sin(s * 2.1 + t * 1.3)
        return base + sheen[:, None]
    if finish == "concrete":  # board-marked: a tone per formwork board, mottle, blowholes, tie holes
        board = np.floor(t / region.scale_m)
        tone = 9.0 * np.sin(board * 7.31 + 0.7) + 5.0 * np.sin(s * 3.1 + board * 1.9)
        mottle = 8.0 * np.sin(s * 5.3 + 1.7) * np.sin(t * 4.1) + 14.0 * (cell_hash(s, t, 0.003) - 0.5)
        colour = base + (tone + mottle)[:, None]
        cell_s, cell_t = np.floor(s / 0.04), np.floor(t / 0.04)
        hole_s = (cell_s + 0.2 + 0.6 * cell_hash(cell_s, cell_t, 1.0)) * 0.04
        hole_t = (cell_t + 0.2 + 0.6 * cell_hash(cell_t, cell_s, 1.0)) * 0.04
        blowhole = (cell_hash(cell_s + 0.5, cell_t, 1.0) < 0.35) & (np.hypot(s - hole_s, t - hole_t) < 0.004)
        ties = np.hypot(np.mod(s, 0.6) - 0.3, np.mod(t, 0.5) - 0.25) < 0.012
        colour[blowhole | ties] = base * 0.5
        return colour
    tint = 6.0 * np.sin(np.floor(s / 0.15) * 12.9898 + np.floor(t / 0.15) * 78.233)
    colour = base + tint[:, None]
    grout = (np.mod(s, 0.15) < 0.003) | (np.mod(t, 0.15) < 0.003)
    colour[grout] = (150.0, 150.0, 148.0)
    return colour


def cell_hash(s: np.ndarray, t: np.ndarray, cell: float) -> np.ndarray:
    """A repeatable pseudo-random value in [0, 1) per `cell` × `cell` square of the face (the concrete's grain)."""
    a, b = np.floor(s / cell), np.floor(t / cell)
    return np.mod(np.sin(a * 12.9898 + b * 78.233) * 43758.5453, 1.0)
