"""Unknown mounted objects: a box standing proud of a rasterised wall is measured to 1 cm, a poster is no
object, relief a library detection claims is not proposed again, and the stage runs in `detect`."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from pipeline.library import load_library
from pipeline.models import UNKNOWN, DetectParams, UnknownParams
from pipeline.ortho import rasterise
from pipeline.run import detect
from pipeline.unknowns import _ELONGATED, _TURN_PX, _roll_deg, find_unknowns, unknown_detections
from pipeline.wallimages import WallImage, WallSet
from pipeline.walls import Wall
from tests.pipeline.synthetic import planted_walls_and_truth

RES = 0.005
WALL_W, WALL_H = 2.0, 1.5
BOX = (0.12, 0.08, 0.04)
"""Width, height, depth of the planted box, metres."""


def _scanned_wall(boxes: list[tuple[float, float, tuple[float, float, float], tuple[int, int, int]]],
                  *, spacing_m: float = 0.0025, seed: int = 0, roll_deg: float = 0.0,
                  shadow: tuple[float, float] | None = None, grid: bool = False) -> WallImage:
    """A wall scanned as points (`spacing_m` apart, 1 mm noise) with boxes at (u, v) of (w, h, d) metres and a
    colour, each turned `roll_deg` in the wall plane (counter-clockwise as seen), so the rasteriser's front layer
    decides their edges as it does a scan's (the wall behind a box deeper than the layer is left in: the layer
    drops it, as it would be in the scanner's shadow). `shadow` (u0, u1) is an upright strip no point reaches
    (behind a leg in front of the wall). `grid` puts the points on a regular grid instead of at random, as a
    scanner's angular steps do on a wall far from it."""
    rng = np.random.default_rng(seed)
    wall = Wall(np.zeros(3), np.array([0.0, -1.0, 0.0]), WALL_W, WALL_H, 1000, 0.001, "W1")

    def spread(w: float, h: float) -> tuple[np.ndarray, np.ndarray]:
        """Points over a w × h rectangle centred on 0, `spacing_m` apart."""
        if grid:
            across, over = np.meshgrid(np.arange(-w / 2, w / 2, spacing_m), np.arange(-h / 2, h / 2, spacing_m))
            return across.ravel(), over.ravel()
        count = int(w * h / spacing_m**2)
        return rng.uniform(-w / 2, w / 2, count), rng.uniform(-h / 2, h / 2, count)

    along, up = spread(WALL_W, WALL_H)
    parts = [np.column_stack([along + WALL_W / 2, up + WALL_H / 2, rng.normal(0, 0.001, len(along))])]
    paints = [np.full((len(along), 3), 200, np.uint8)]
    for u, v, (w, h, d), colour in boxes:
        across, over = spread(w, h)
        cos, sin = np.cos(np.radians(roll_deg)), np.sin(np.radians(roll_deg))
        along, up = u + cos * across - sin * over, v + sin * across + cos * over
        parts.append(np.column_stack([along, up, d + rng.normal(0, 0.001, len(along))]))
        paints.append(np.tile(np.array(colour, np.uint8), (len(along), 1)))
    local = np.concatenate(parts)
    seen = np.ones(len(local), bool) if shadow is None else (local[:, 0] < shadow[0]) | (local[:, 0] > shadow[1])
    local, paint = local[seen], np.concatenate(paints)[seen]
    xyz = wall.frame.to_world(local[:, 0], local[:, 1], local[:, 2])
    raster = rasterise(xyz, paint, wall)
    record = wall.record(np.zeros(3))
    return WallImage(record, wall, raster.rgb, raster.rgb, raster.depth_mm, raster.count, raster.valid,
                     raster.valid.copy(), np.zeros(raster.valid.shape, bool))


@pytest.mark.parametrize("u, v", [(0.6, 0.9), (1.3137, 0.6213)])
def test_a_box_is_measured_to_a_centimetre(u: float, v: float) -> None:
    image = _scanned_wall([(u, v, BOX, (40, 90, 160))])
    found = unknown_detections(image, [], UnknownParams())
    assert len(found) == 1
    box = found[0]
    assert box.type == UNKNOWN
    assert abs(box.width - BOX[0]) <= 0.01 and abs(box.height - BOX[1]) <= 0.01 and abs(box.depth - BOX[2]) <= 0.01
    assert abs(box.u - u) <= 0.005 and abs(box.v - v) <= 0.005
    assert box.colour is not None and np.abs(np.subtract(box.colour, (40, 90, 160))).max() <= 10


@pytest.mark.parametrize("roll", [-25.0, 10.0, 30.0])
@pytest.mark.parametrize("size", [BOX, (0.4, 0.1, 0.03), (0.085, 0.085, 0.025)])
def test_a_box_hung_turned_is_measured_in_its_own_frame(roll: float, size: tuple[float, float, float]) -> None:
    (box,) = unknown_detections(_scanned_wall([(0.9, 0.8, size, (40, 90, 160))], roll_deg=roll), [], UnknownParams())
    errors_mm = np.subtract((box.width, box.height, box.depth), size) * 1000
    assert np.abs(errors_mm).max() <= 3.0, errors_mm  # an axis-aligned box of a 12 × 8 cm one at 10° is 20 mm taller
    assert abs(box.u - 0.9) <= 0.002 and abs(box.v - 0.8) <= 0.002
    square = size[0] == size[1]  # its least-area rectangle's turn, to a pixel over its side
    assert abs(box.roll_deg - roll) <= (4.0 if square else 1.5)


def test_a_box_behind_a_legs_shadow_is_one_object_of_its_whole_width() -> None:
    radiator = (1.0, 0.6, (0.8, 0.5, 0.1), (240, 240, 238))
    image = _scanned_wall([radiator], shadow=(0.9, 0.95))  # a 5 cm strip across it no point reaches
    (box,) = unknown_detections(image, [], UnknownParams())
    assert abs(box.width - 0.8) <= 0.01 and abs(box.u - 1.0) <= 0.005
    assert len(unknown_detections(image, [], UnknownParams(hidden_gap_m=0.0))) == 2, "unbridged: two pieces"


def test_pixels_a_sparse_scan_fills_are_seen_and_bridge_no_pieces() -> None:
    """Far from the scanner most pixels hold no point and are filled from their neighbours: they are seen, so two
    boxes 5 cm apart stay two (bridged over the empty pixels they were one box of both; on building 1 a switch so
    joined to a stray relief beside it was too wide to be a switch, and was proposed as unknown)."""
    pair = [(0.6, 0.8, (0.06, 0.06, 0.02), (40, 90, 160)), (0.71, 0.8, (0.06, 0.06, 0.02), (40, 90, 160))]
    image = _scanned_wall(pair, spacing_m=0.011, grid=True)
    assert (image.count == 0).mean() > 0.7 and image.valid.all()  # sparse, and every pixel seen or filled
    found = sorted(unknown_detections(image, [], UnknownParams()), key=lambda d: d.u)
    assert len(found) == 2, [round(d.width, 3) for d in found]
    assert all(d.width <= 0.08 for d in found)  # each box alone (both together are 17 cm)
    assert abs(found[0].u - 0.6) <= 0.01 and abs(found[1].u - 0.71) <= 0.01


def test_relief_whose_fitted_box_is_below_the_smallest_side_is_not_proposed() -> None:
    """The size thresholds hold for the box fitted to the relief's edges, not only for the relief's ragged
    outline: a 2.5 cm strip's outline reaches 3 cm (on building 1 crumbs of a sparsely scanned switch, joined,
    were proposed as an 86 × 29 mm box)."""
    strip = (0.8, 0.8, (0.12, 0.025, 0.02), (90, 90, 90))
    assert unknown_detections(_scanned_wall([strip]), [], UnknownParams()) == []
    (box,) = unknown_detections(_scanned_wall([strip]), [], UnknownParams(min_side_mm=20.0))
    assert abs(box.height - 0.025) <= 0.005  # it is there, and measured below 3 cm


def test_a_level_box_has_no_turn() -> None:
    (box,) = unknown_detections(_scanned_wall([(0.9, 0.8, (0.4, 0.1, 0.03), (40, 90, 160))]), [], UnknownParams())
    assert box.roll_deg == 0.0 and "roll_deg" not in box.model_dump()


def test_a_poster_is_not_an_object() -> None:
    image = _scanned_wall([(1.0, 0.8, (0.5, 0.7, 0.001), (200, 40, 40))])
    assert unknown_detections(image, [], UnknownParams()) == []


def test_small_and_floor_standing_relief_is_not_proposed() -> None:
    screw = (0.6, 0.9, (0.02, 0.02, 0.01), (90, 90, 90))
    cabinet_foot = (1.4, 0.1, (0.3, 0.2, 0.1), (90, 90, 90))  # reaches down to the wall's foot
    assert unknown_detections(_scanned_wall([screw, cabinet_foot]), [], UnknownParams()) == []


def test_relief_a_library_detection_claims_is_not_proposed_again() -> None:
    library = load_library()
    wall_set, planted = planted_walls_and_truth(1, library, width_m=2.0, height_m=1.2, per_wall=3, seed=3)
    deep = {t.name for t in library.templates(RES) if t.protrusion_mm >= 8}
    assert any(p.type in deep for p in planted)  # the relief is there to be claimed
    run = detect(wall_set, library, params=DetectParams(), unknowns=UnknownParams())
    found = [d for d in run.detections if d.type != UNKNOWN]
    assert {d.type for d in found} >= {p.type for p in planted if p.type in deep}
    assert [d for d in run.detections if d.type == UNKNOWN] == []
    unclaimed = unknown_detections(wall_set.images[0], [], UnknownParams())
    assert len(unclaimed) >= 1  # the same relief with no detection to claim it is proposed


def test_detect_proposes_unknowns_only_when_asked() -> None:
    image = _scanned_wall([(0.6, 0.9, BOX, (40, 90, 160))])
    library = load_library()
    wall_set = WallSet([image], 0.0, WALL_H)
    assert not [d for d in detect(wall_set, library).detections if d.type == UNKNOWN]
    run = detect(wall_set, library, unknowns=UnknownParams())
    assert [d.type for d in run.detections].count(UNKNOWN) == 1
    assert "unknowns" in run.stage_seconds
    assert run.document(DetectParams(), library).model_extra["unknown_parameters"] == UnknownParams().model_dump()


def test_images_of_different_shapes_are_refused() -> None:
    with pytest.raises(ValueError, match="must be one"):
        find_unknowns(np.zeros((10, 10), np.float32), np.zeros((10, 12, 3), np.uint8), np.zeros((10, 10)),
                      np.ones((10, 10), bool), [],
                      pixel_size_m=RES, params=UnknownParams())


def test_a_panel_seen_edge_on_is_not_a_mounted_object() -> None:
    door_leaf = (1.0, 0.8, (0.04, 1.0, 0.25), (120, 80, 50))  # an open leaf against the wall, seen edge on
    assert unknown_detections(_scanned_wall([door_leaf]), [], UnknownParams()) == []


def test_a_missed_library_object_is_retrieved_by_its_size_not_proposed_as_unknown() -> None:
    """The crane seed's retrieval by size: a box of a socket's size the recognisers missed is the socket."""
    image = _scanned_wall([(0.6, 0.9, (0.086, 0.086, 0.011), (235, 235, 230))])
    assert len(unknown_detections(image, [], UnknownParams())) == 1
    sizes = [t.entry.size_mm for t in load_library().templates(RES)]
    assert unknown_detections(image, [], UnknownParams(), library_sizes_mm=sizes) == []
    thermostat = _scanned_wall([(0.6, 0.9, (0.085, 0.085, 0.025), (235, 235, 230))])  # a socket's outline, deeper
    assert len(unknown_detections(thermostat, [], UnknownParams(), library_sizes_mm=sizes)) == 1


def _turn_of_every_pixel(mask: np.ndarray) -> float:
    """`_roll_deg` as first written: the least-area rectangle and the covariance of every pixel of the relief."""
    rows, columns = np.nonzero(mask)
    points = np.column_stack([columns, -rows]).astype(np.float32)
    corners = cv2.boxPoints(cv2.minAreaRect(points))
    side = corners[1] - corners[0]
    angle = float(np.degrees(np.arctan2(side[1], side[0])))
    spread, axes = np.linalg.eigh(np.cov(points.T.astype(np.float64)))
    if spread[1] >= _ELONGATED * spread[0]:
        angle = float(np.degrees(np.arctan2(axes[1, 1], axes[0, 1])))
    roll = (angle + 45.0) % 90.0 - 45.0
    roll = 45.0 if roll == -45.0 else roll
    longer = float(max(np.linalg.norm(corners[1] - corners[0]), np.linalg.norm(corners[2] - corners[1])))
    return roll if abs(np.sin(np.radians(roll))) * longer >= _TURN_PX else 0.0


@pytest.mark.parametrize("seed", range(4))
def test_a_reliefs_turn_from_its_rows_ends_and_moments_is_the_turn_of_every_pixel(seed: int) -> None:
    rng = np.random.default_rng(seed)
    turned = 0
    for _ in range(50):
        drawn = np.zeros((160, 160), np.uint8)
        for _ in range(int(rng.integers(1, 3))):  # one box or two overlapping: concave outlines too
            size = (float(rng.uniform(6, 110)), float(rng.uniform(6, 110)))
            corners = cv2.boxPoints(((float(rng.uniform(60, 100)), float(rng.uniform(60, 100))), size,
                                     float(rng.uniform(-60, 60))))
            cv2.fillPoly(drawn, [corners.astype(np.int32)], 1)
        mask = (drawn > 0) & (rng.random(drawn.shape) > rng.choice([0.0, 0.15]))  # holes: sparse scans
        expected = _turn_of_every_pixel(mask)
        assert _roll_deg(mask) == pytest.approx(expected, abs=1e-9)
        turned += expected != 0.0
    assert turned >= 30, "most reliefs are turned"
