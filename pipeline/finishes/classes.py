"""The wall finishes asis tells apart, with the colour each is drawn in on an overlay and its IFC/USD naming.

One list, so the example's truth, the classifier, the overlay legend and the exports agree on the names.
"""

from __future__ import annotations

from typing import Literal, get_args

Finish = Literal["plaster", "tiles", "wood", "glass", "concrete", "wallpaper"]
FINISHES: tuple[Finish, ...] = get_args(Finish)
"""Class index k (1-based in label images, 0 = no finish seen) is FINISHES[k - 1]."""

LEGEND: dict[Finish, tuple[int, int, int]] = {
    "plaster": (236, 236, 220),
    "tiles": (64, 160, 255),
    "wood": (168, 96, 40),
    "glass": (40, 220, 200),
    "concrete": (128, 128, 128),
    "wallpaper": (220, 80, 200),
}
"""Overlay colour per finish, RGB 0–255 (distinct hues, so a wrong region stands out on the orthoimage)."""

MATERIAL_NAMES: dict[Finish, str] = {
    "plaster": "Painted plaster",
    "tiles": "Ceramic tiles",
    "wood": "Wood panelling",
    "glass": "Glass",
    "concrete": "Exposed concrete",
    "wallpaper": "Wallpaper",
}
"""The IfcMaterial / USD material name of each finish."""

FloorFinish = Literal["floor_tiles", "parquet", "carpet", "vinyl", "polished_concrete"]
FLOOR_FINISHES: tuple[FloorFinish, ...] = get_args(FloorFinish)
"""The floor finishes, told apart by a forest of their own (`pipeline.finishes.floors`); names differ from the
wall finishes' so a region's finish says which list it is of. Class index k is FLOOR_FINISHES[k − 1]."""

FLOOR_LEGEND: dict[FloorFinish, tuple[int, int, int]] = {
    "floor_tiles": (64, 160, 255),
    "parquet": (168, 96, 40),
    "carpet": (220, 80, 200),
    "vinyl": (120, 220, 80),
    "polished_concrete": (128, 128, 128),
}
"""Overlay colour per floor finish, RGB 0–255."""

FLOOR_MATERIAL_NAMES: dict[FloorFinish, str] = {
    "floor_tiles": "Ceramic floor tiles",
    "parquet": "Wood parquet",
    "carpet": "Carpet",
    "vinyl": "Vinyl flooring",
    "polished_concrete": "Polished concrete",
}
"""The IfcMaterial / USD material name of each floor finish."""


def material_name(finish: str) -> str:
    """The IfcMaterial / USD material name of a wall or floor finish."""
    if finish in MATERIAL_NAMES:
        return MATERIAL_NAMES[finish]
    return FLOOR_MATERIAL_NAMES[finish]  # type: ignore[index]
