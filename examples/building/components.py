"""Object models of the small wall components and the distractors of the example building.

Each model draws its front in colour and its protrusion from the wall in depth, in millimetres, so the same
model gives both the scanned geometry (`scene.py` ray-casts it) and the library templates (`library.py`
renders it at 5 mm/px). Signs are drawn in the style of ISO 7010 (safe-condition green, fire red, white
pictograms) by us; no official graphic is used.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from examples.building.canvas import Canvas, bevel

WHITE = (238.0, 238.0, 232.0)
RED = (196.0, 28.0, 30.0)
SIGN_RED = (200.0, 30.0, 45.0)
SIGN_GREEN = (0.0, 140.0, 75.0)
PICTOGRAM = (250.0, 250.0, 250.0)
BLACK = (25.0, 25.0, 25.0)
UNKNOWN_MIN_DEPTH_MM = 5.0
UNKNOWN_MIN_SIZE_MM = 50.0


@dataclass(frozen=True)
class ComponentModel:
    """One kind of wall-mounted thing."""

    name: str
    size_mm: tuple[float, float, float]
    """Width (along the wall), height, protrusion from the wall."""
    draw_colour: Callable[[Canvas], None]
    draw_depth: Callable[[float], np.ndarray]
    """mm_per_px → (H, W) float32 protrusion in mm."""
    ifc_class: str = "IfcBuildingElementProxy"
    predefined_type: str = "USERDEFINED"
    in_library: bool = True
    """False for distractors: scanned, but not something the detector should report."""
    glossy: bool = False
    depth_in_library: bool = True
    """Flat signs carry no depth template: 2 mm is below the scanner's noise."""

    @property
    def unknown(self) -> bool:
        """A distractor the detector should propose as an unknown object: it stands proud of its wall by
        `UNKNOWN_MIN_DEPTH_MM` and is larger than `UNKNOWN_MIN_SIZE_MM` (a poster is neither)."""
        return (not self.in_library and self.size_mm[2] >= UNKNOWN_MIN_DEPTH_MM
                and max(self.size_mm[:2]) > UNKNOWN_MIN_SIZE_MM)

    def colour(self, mm_per_px: float) -> np.ndarray:
        canvas = Canvas(self.size_mm[:2], mm_per_px, 3, WHITE)
        self.draw_colour(canvas)
        return np.clip(np.rint(canvas.image), 0, 255).astype(np.uint8)

    def depth(self, mm_per_px: float) -> np.ndarray:
        return self.draw_depth(mm_per_px)


def _plate_depth(size: tuple[float, float, float], parts: Callable[[Canvas], None] | None = None):
    def depth(mm_per_px: float) -> np.ndarray:
        base = bevel(size[:2], mm_per_px, size[2], size[2] * 0.6, 4.0)
        if parts is not None:
            canvas = Canvas(size[:2], mm_per_px, 1, [np.nan])
            parts(canvas)
            base = np.where(np.isnan(canvas.image), base, canvas.image).astype(np.float32)
        return base

    return depth


@dataclass(frozen=True)
class PlateStyle:
    """A product line of sockets and switches: how far their plates stand proud and how their faces look.

    Sockets and switches share one 86 mm outline, so what tells them apart is here: a few mm of relief, the
    socket's recess and pin holes, the switch's rockers, and faint face markings on near-white plastic.
    """

    socket_mm: float
    """Protrusion of a socket's plate from the wall."""
    switch_mm: float
    recess_mm: float
    """How far a socket's round recess sinks below its plate."""
    hole_mm: float
    """Radius of a socket's pin holes."""
    rocker_mm: float
    """Height of a switch's rockers above its plate (negative: sunk into it)."""
    rocker_margin_mm: float
    """Plate left between a rocker and the plate's rim, at the top and bottom."""
    plate: tuple[float, float, float]
    """RGB of the plates' plastic."""
    detail: float
    """Contrast of the faces' recesses, holes, rockers and marks against the plate (1: the nominal line's)."""


NOMINAL = PlateStyle(socket_mm=9.0, switch_mm=9.0, recess_mm=6.0, hole_mm=2.6, rocker_mm=5.0,
                     rocker_margin_mm=15.0, plate=WHITE, detail=1.0)
"""The default library's product line."""


def seed_style(rng: np.random.Generator) -> PlateStyle:
    """A building's product line: plates 7–14 mm proud, a socket and a switch 2–4 mm apart, either higher, with
    shallow recesses and near-flush rockers, so that their depth gradients (the paper's ρ_D) look alike."""
    socket_mm = float(rng.uniform(7.0, 14.0))
    gap = float(rng.uniform(2.0, 4.0)) * (1 if rng.random() < 0.5 else -1)
    if not 7.0 <= socket_mm + gap <= 14.0:
        gap = -gap
    white = float(rng.uniform(226.0, 248.0))
    return PlateStyle(
        socket_mm=socket_mm, switch_mm=socket_mm + gap, recess_mm=float(rng.uniform(0.8, 2.0)),
        hole_mm=float(rng.uniform(2.0, 3.0)), rocker_mm=float(rng.uniform(-0.8, 1.2)),
        rocker_margin_mm=float(rng.uniform(12.0, 20.0)),
        plate=(white, white - float(rng.uniform(0, 4)), white - float(rng.uniform(2, 8))),
        detail=float(rng.uniform(0.1, 0.4)))


def jittered(style: PlateStyle, rng: np.random.Generator) -> PlateStyle:
    """One installed product of a line: the catalogue's drawing within a manufacturing tolerance."""
    return PlateStyle(
        socket_mm=style.socket_mm + float(rng.normal(0, 0.3)), switch_mm=style.switch_mm + float(rng.normal(0, 0.3)),
        recess_mm=style.recess_mm + float(rng.normal(0, 0.3)), hole_mm=style.hole_mm + float(rng.normal(0, 0.2)),
        rocker_mm=style.rocker_mm + float(rng.normal(0, 0.3)),
        rocker_margin_mm=style.rocker_margin_mm + float(rng.normal(0, 0.7)),
        plate=tuple(float(np.clip(c + rng.normal(0, 3.0), 0, 255)) for c in style.plate),  # type: ignore[arg-type]
        detail=float(np.clip(style.detail * rng.uniform(0.8, 1.2), 0.05, 1.0)))


def _shade(style: PlateStyle, nominal: tuple[float, float, float]) -> tuple[float, float, float]:
    """A face detail drawn `nominal` on the nominal line: as far below the plate's colour, times the contrast."""
    return tuple(p - style.detail * (w - n) for p, w, n in zip(style.plate, WHITE, nominal))  # type: ignore[return-value]


# Sockets: European (Schuko) outlets on an 86 mm module, one module per gang.
def _socket(gangs: int, style: PlateStyle = NOMINAL) -> ComponentModel:
    width = 86.0 + 71.0 * (gangs - 1)
    size = (width, 86.0, style.socket_mm)

    def centres() -> list[float]:
        return [43.0 + 71.0 * k for k in range(gangs)]

    def colour(c: Canvas) -> None:
        c.rect(0, 0, width, 86, _shade(style, (226, 226, 220)))
        c.rect(2, 2, width - 2, 84, style.plate)
        for x in centres():
            c.circle(x, 43, 21, _shade(style, (205, 205, 200)))
            c.circle(x, 43, 18, _shade(style, (190, 190, 186)))
            c.circle(x - 9.5, 43, style.hole_mm, _shade(style, (60, 60, 60)))
            c.circle(x + 9.5, 43, style.hole_mm, _shade(style, (60, 60, 60)))
            c.rect(x - 2, 23, x + 2, 27, _shade(style, (170, 170, 165)))
            c.rect(x - 2, 59, x + 2, 63, _shade(style, (170, 170, 165)))

    def recesses(c: Canvas) -> None:
        for x in centres():
            c.circle(x, 43, 19, style.socket_mm - style.recess_mm)
            c.circle(x - 9.5, 43, style.hole_mm, 0.5)
            c.circle(x + 9.5, 43, style.hole_mm, 0.5)

    return ComponentModel(f"socket_{gangs}gang", size, colour, _plate_depth(size, recesses),
                          "IfcOutlet", "POWEROUTLET")


def _switch(gangs: int, style: PlateStyle = NOMINAL) -> ComponentModel:
    size = (86.0, 86.0, style.switch_mm + 0.4 * max(style.rocker_mm, 0.0))  # catalogues give a depth under the rocker's
    rocker_width = 56.0 / gangs
    top, bottom = style.rocker_margin_mm, 86.0 - style.rocker_margin_mm

    def colour(c: Canvas) -> None:
        c.rect(0, 0, 86, 86, _shade(style, (226, 226, 220)))
        c.rect(2, 2, 84, 84, style.plate)
        for k in range(gangs):
            x0 = 15 + k * rocker_width
            c.rect(x0 + 1.5, top, x0 + rocker_width - 1.5, bottom, _shade(style, (214, 214, 208)))
            toggle = _shade(style, (120, 120, 120))
            c.rect(x0 + rocker_width / 2 - 1.5, top + 5, x0 + rocker_width / 2 + 1.5, top + 11, toggle)

    def rockers(c: Canvas) -> None:
        for k in range(gangs):
            x0 = 15 + k * rocker_width
            c.rect(x0 + 1.5, top, x0 + rocker_width - 1.5, bottom, style.switch_mm + style.rocker_mm)

    return ComponentModel(f"switch_{gangs}gang", size, colour,
                          _plate_depth((86.0, 86.0, style.switch_mm), rockers), "IfcSwitchingDevice", "TOGGLESWITCH")


def _extinguisher() -> ComponentModel:
    width, height, radius, stand_off = 170.0, 560.0, 80.0, 30.0
    size = (width, height, stand_off + 2 * radius)
    body_top = 130.0

    def colour(c: Canvas) -> None:
        c.rect(0, 0, width, height, (0, 0, 0))
        c.rect(5, body_top, width - 5, height - 4, RED)
        c.rect(55, 30, 115, body_top, BLACK)  # valve and head
        c.rect(30, 40, 140, 60, (40, 40, 40))  # handle
        c.rect(112, 90, 135, 420, (20, 20, 20))  # hose
        c.rect(28, 230, 142, 400, (235, 235, 230))  # label
        for k in range(6):
            c.rect(40, 250 + 22 * k, 130 - 12 * (k % 2), 258 + 22 * k, (40, 40, 40))
        c.rect(40, 380, 100, 392, RED)

    def depth(mm_per_px: float) -> np.ndarray:
        canvas = Canvas((width, height), mm_per_px, 1, [0.0])
        x = (np.arange(canvas.image.shape[1]) + 0.5) * mm_per_px
        y = (np.arange(canvas.image.shape[0]) + 0.5) * mm_per_px
        body = stand_off + radius + np.sqrt(np.clip(radius**2 - (x - width / 2) ** 2, 0, None))
        valve = stand_off + radius + np.sqrt(np.clip(30.0**2 - (x - width / 2) ** 2, 0, None))
        image = np.where((y[:, None] >= body_top) & (y[:, None] <= height - 4), body[None, :], 0.0)
        valve = valve * (valve > stand_off + radius)
        image = np.where((y[:, None] >= 30) & (y[:, None] < body_top), valve[None, :], image)
        image[(y[:, None] >= 40) & (y[:, None] < 60) & (np.abs(x[None, :] - width / 2) < 55)] = stand_off + radius + 35
        return np.where(image > 0, image, 0.0).astype(np.float32)

    return ComponentModel("extinguisher", size, colour, depth, "IfcFireSuppressionTerminal", "USERDEFINED")


def _call_point() -> ComponentModel:
    size = (89.0, 93.0, 55.0)

    def colour(c: Canvas) -> None:
        c.rect(0, 0, 89, 93, RED)
        c.rect(17, 19, 72, 74, (246, 246, 244))
        c.rect(20, 22, 69, 71, (232, 232, 228))
        # the house-and-hand symbol of a manual call point, in black
        c.poly([(32, 50), (44.5, 38), (57, 50)], BLACK)
        c.rect(35, 50, 54, 62, BLACK)
        c.rect(42, 54, 47, 62, (232, 232, 228))
        for k in range(4):  # "FIRE" lettering as white bars
            c.rect(27 + 10 * k, 79, 33 + 10 * k, 87, (245, 245, 245))

    def window(c: Canvas) -> None:
        c.rect(17, 19, 72, 74, 50.0)

    return ComponentModel("call_point", size, colour, _plate_depth(size, window), "IfcAlarm", "BREAKGLASSBUTTON")


def _running_figure(c: Canvas, x: float, y: float, scale: float) -> None:
    """A white running person facing right, in the manner of ISO 7010 E001."""
    s = scale
    c.circle(x + 22 * s, y + 8 * s, 7 * s, PICTOGRAM)
    c.line([(x + 18 * s, y + 18 * s), (x + 10 * s, y + 44 * s)], 8 * s, PICTOGRAM)
    c.line([(x + 10 * s, y + 44 * s), (x + 24 * s, y + 58 * s), (x + 22 * s, y + 74 * s)], 7 * s, PICTOGRAM)
    c.line([(x + 10 * s, y + 44 * s), (x - 2 * s, y + 60 * s), (x - 14 * s, y + 60 * s)], 7 * s, PICTOGRAM)
    c.line([(x + 17 * s, y + 22 * s), (x + 30 * s, y + 30 * s), (x + 38 * s, y + 24 * s)], 6 * s, PICTOGRAM)
    c.line([(x + 16 * s, y + 22 * s), (x + 4 * s, y + 26 * s), (x - 4 * s, y + 36 * s)], 6 * s, PICTOGRAM)


def _exit_sign() -> ComponentModel:
    size = (300.0, 150.0, 2.0)

    def colour(c: Canvas) -> None:
        c.rect(0, 0, 300, 150, SIGN_GREEN)
        c.rect(8, 8, 292, 142, SIGN_GREEN)
        c.rect(170, 18, 240, 132, PICTOGRAM)  # door
        c.rect(178, 26, 232, 132, SIGN_GREEN)
        _running_figure(c, 110, 30, 1.3)
        c.poly([(30, 75), (60, 50), (60, 65), (95, 65), (95, 85), (60, 85), (60, 100)], PICTOGRAM)  # arrow

    return ComponentModel("exit_sign", size, colour, _flat(size), "IfcSign", "PICTORAL", depth_in_library=False)


def _extinguisher_sign() -> ComponentModel:
    size = (150.0, 150.0, 2.0)

    def colour(c: Canvas) -> None:
        c.rect(0, 0, 150, 150, SIGN_RED)
        c.rect(58, 48, 92, 130, PICTOGRAM)  # cylinder
        c.circle(75, 48, 17, PICTOGRAM)
        c.rect(68, 22, 82, 34, PICTOGRAM)  # valve
        c.line([(82, 28), (108, 20), (118, 34)], 6, PICTOGRAM)  # hose
        c.rect(40, 24, 70, 30, PICTOGRAM)  # handle
        c.poly([(112, 92), (124, 70), (136, 92), (130, 92), (124, 80), (118, 92)], PICTOGRAM)  # flame

    return ComponentModel("extinguisher_sign", size, colour, _flat(size), "IfcSign", "PICTORAL",
                          depth_in_library=False)


def _call_point_sign() -> ComponentModel:
    size = (150.0, 150.0, 2.0)

    def colour(c: Canvas) -> None:
        c.rect(0, 0, 150, 150, SIGN_RED)
        c.rect(30, 30, 96, 96, PICTOGRAM)
        c.rect(40, 40, 86, 86, SIGN_RED)
        c.poly([(50, 70), (63, 54), (76, 70)], PICTOGRAM)
        c.rect(54, 70, 72, 82, PICTOGRAM)
        c.line([(98, 100), (118, 122)], 9, PICTOGRAM)  # pressing finger
        c.circle(122, 126, 9, PICTOGRAM)
        c.poly([(100, 40), (126, 40), (116, 56), (130, 56), (104, 84), (110, 62), (98, 62)], PICTOGRAM)

    return ComponentModel("call_point_sign", size, colour, _flat(size), "IfcSign", "PICTORAL",
                          depth_in_library=False)


def _flat(size: tuple[float, float, float]):
    def depth(mm_per_px: float) -> np.ndarray:
        return Canvas(size[:2], mm_per_px, 1, [size[2]]).image

    return depth


# Distractors: scanned like everything else, absent from the library; the truth lists the protruding ones as
# `unknown` (`ComponentModel.unknown`).
def _thermostat() -> ComponentModel:
    size = (85.0, 85.0, 25.0)

    def colour(c: Canvas) -> None:
        c.rect(0, 0, 85, 85, WHITE)
        c.rect(18, 16, 67, 40, (70, 80, 75))
        c.circle(42.5, 60, 10, (215, 215, 210))

    return ComponentModel("thermostat", size, colour, _plate_depth(size), in_library=False)


def radiator(width: float) -> ComponentModel:
    size = (width, 600.0, 100.0)

    def colour(c: Canvas) -> None:
        c.rect(0, 0, width, 600, (242, 242, 240))
        for x in np.arange(25.0, width, 50.0):
            c.rect(x - 3, 10, x + 3, 590, (224, 224, 222))

    def depth(mm_per_px: float) -> np.ndarray:
        canvas = Canvas((width, 600.0), mm_per_px, 1, [0.0])
        x = (np.arange(canvas.image.shape[1]) + 0.5) * mm_per_px
        fins = 70.0 + 30.0 * np.abs(np.cos(np.pi * x / 50.0))
        return np.repeat(fins[None, :], canvas.image.shape[0], axis=0).astype(np.float32)

    return ComponentModel("radiator", size, colour, depth, in_library=False, glossy=True)


def _notice_board(rng: np.random.Generator) -> ComponentModel:
    size = (1200.0, 900.0, 15.0)
    papers = [(rng.uniform(40, 1000), rng.uniform(40, 650), rng.uniform(150, 297), rng.uniform(180, 297),
               rng.integers(0, 3)) for _ in range(7)]
    tints = [(250, 250, 245), (250, 240, 150), (200, 225, 250)]

    def colour(c: Canvas) -> None:
        c.rect(0, 0, 1200, 900, (150, 110, 70))
        c.rect(20, 20, 1180, 880, (185, 140, 95))
        for x, y, w, h, tint in papers:
            c.rect(x, y, x + w, y + h, tints[tint])
            for k in range(int(h // 20) - 1):
                c.rect(x + 15, y + 18 + 20 * k, x + w - 15 - (k % 3) * 20, y + 22 + 20 * k, (60, 60, 70))

    return ComponentModel("notice_board", size, colour, _plate_depth(size), in_library=False)


def junction_box(rng: np.random.Generator) -> ComponentModel:
    """A grey surface-mounted box of the seed's size (12–22 × 9–16 cm, 4–7 cm deep): the distractor hung askew."""
    size = (float(rng.uniform(120, 220)), float(rng.uniform(90, 160)), float(rng.uniform(40, 70)))

    def colour(c: Canvas) -> None:
        c.rect(0, 0, size[0], size[1], (196, 198, 194))
        c.rect(10, 10, size[0] - 10, 24, (120, 124, 130))

    return ComponentModel("junction_box", size, colour, _plate_depth(size), in_library=False)


def _poster(rng: np.random.Generator) -> ComponentModel:
    size = (500.0, 700.0, 1.0)
    background = tuple(float(v) for v in rng.integers(40, 230, 3))
    shapes = [(rng.uniform(0, 500), rng.uniform(0, 700), rng.uniform(30, 160),
               tuple(float(v) for v in rng.integers(0, 255, 3))) for _ in range(9)]

    def colour(c: Canvas) -> None:
        c.rect(0, 0, 500, 700, background)
        for x, y, r, tint in shapes:
            c.circle(x, y, r, tint)
        c.rect(40, 560, 460, 640, (250, 250, 250))
        for k in range(7):  # a line of lettering
            c.rect(60 + 56 * k, 580, 100 + 56 * k, 625, (20, 20, 20))

    return ComponentModel("poster", size, colour, _flat(size), in_library=False)


def _trunking(length: float) -> ComponentModel:
    size = (length, 60.0, 40.0)

    def colour(c: Canvas) -> None:
        c.rect(0, 0, length, 60, (236, 236, 232))
        c.rect(0, 28, length, 31, (215, 215, 210))

    return ComponentModel("trunking", size, colour, _plate_depth(size), in_library=False)


def library_models(style: PlateStyle = NOMINAL) -> tuple[ComponentModel, ...]:
    """The component types of the example's library, in library order, with sockets and switches of `style`."""
    return (
        _socket(1, style), _socket(2, style), _socket(3, style), _switch(1, style), _switch(3, style),
        _extinguisher(), _call_point(), _exit_sign(), _extinguisher_sign(), _call_point_sign(),
    )


LIBRARY_MODELS: tuple[ComponentModel, ...] = library_models()
"""The default library's component types (the nominal product line), in library order."""


class Catalogue:
    """A seed's products: the library draws each type from its catalogue model, the building installs
    jittered ones (each socket and switch its own), so templates are never pixel copies of the scene."""

    def __init__(self, seed: int) -> None:
        self._rng = np.random.default_rng(seed + 2000)
        self.style = seed_style(self._rng)
        self.library = library_models(self.style)

    def installed(self, name: str) -> ComponentModel:
        """A fresh instance of the library type `name` as fitted in the building."""
        if name.startswith(("socket_", "switch_")):
            return next(m for m in library_models(jittered(self.style, self._rng)) if m.name == name)
        return next(m for m in self.library if m.name == name)


def distractors(rng: np.random.Generator, radiator_width: float, trunking_length: float) -> dict[str, ComponentModel]:
    return {
        "thermostat": _thermostat(),
        "radiator": radiator(radiator_width),
        "notice_board": _notice_board(rng),
        "poster": _poster(rng),
        "trunking": _trunking(trunking_length),
    }
