"""The evidence sheet and profiles: the scan's relief measured from the wall around the object, beside the
templates of its type and runner-up at the same scale."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.evidence import evidence
from pipeline.library import load_library
from pipeline.models import Alternative, Detection, WallRecord
from pipeline.wallimages import WallImage
from pipeline.walls import Wall

PIXEL_M = 0.005


def _wall_with_plate(relief_mm: float) -> tuple[WallImage, Detection]:
    """A 1 × 0.5 m wall at depth −3 mm (noisy) carrying an 80 mm plate `relief_mm` proud, centred at (0.4, 0.25)."""
    shape = (100, 200)
    rng = np.random.default_rng(0)
    depth = (-3.0 + rng.normal(0, 0.3, shape)).astype(np.float32)
    depth[42:58, 72:88] += relief_mm
    depth[0:3] = np.nan  # unseen rows do not count
    rgb = np.full((*shape, 3), 200, np.uint8)
    valid = np.isfinite(depth)
    record = WallRecord(id="W1", origin=(0.0, 0.0, 0.0), u=(1.0, 0.0, 0.0), normal=(0.0, -1.0, 0.0), width=1.0,
                        height=0.5)
    wall = Wall(np.zeros(3), np.array([0.0, -1.0, 0.0]), 1.0, 0.5, 10, 0.001, "W1")
    image = WallImage(record, wall, rgb, rgb, depth, np.ones(shape, np.uint16), valid, valid, np.zeros(shape, bool))
    detection = Detection(id="d1", type="socket_1gang", wall="W1", center=(0.4, 0.0, 0.25), u=0.4, v=0.25, width=0.08,
                          height=0.08, score=0.6, alpha=0.5, source="depth",
                          alternatives=[Alternative(type="switch_1gang", score=0.3)])
    return image, detection


def test_the_relief_is_measured_from_the_wall_around_the_object() -> None:
    image, detection = _wall_with_plate(11.0)
    templates = {t.name: t for t in load_library().templates(PIXEL_M)}
    found = evidence(detection, image, templates, PIXEL_M)
    scan = found.profiles_mm["scan"]
    middle = np.abs(found.offsets_mm) < 25
    assert np.median(scan[middle]) == pytest.approx(11.0, abs=0.5), "the plate's relief over the wall's level"
    assert np.median(scan[np.abs(found.offsets_mm) > 60]) == pytest.approx(0.0, abs=0.5), "the wall at zero"
    assert set(found.profiles_mm) == {"scan", "socket_1gang", "switch_1gang"}
    for kind in ("socket_1gang", "switch_1gang"):
        assert found.profiles_mm[kind][middle].max() == pytest.approx(templates[kind].depth_mm.max(), abs=1.0)
    assert found.sheet.shape[0] == 3 * 168 and found.sheet.dtype == np.uint8, "scan, its type, its runner-up"


def test_a_type_the_library_lost_is_left_out() -> None:
    image, detection = _wall_with_plate(9.0)
    templates = {t.name: t for t in load_library().templates(PIXEL_M) if t.name != "switch_1gang"}
    found = evidence(detection, image, templates, PIXEL_M)
    assert set(found.profiles_mm) == {"scan", "socket_1gang"} and found.sheet.shape[0] == 2 * 168
