"""Floor finishes: a planted floor of two finishes, scanned as points, imaged from above and classified per region;
the floor truth drawn into a floor image; no floor points, no floor map; the floor classified in pieces (serially
and on two workers) is the floor classified whole, and asks for no more than a piece's points at a time."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from examples.building.floors import FloorRegion, floor_look
from pipeline.distributed import Cluster, Connection
from pipeline.evaluate_finishes import FinishEvaluation, predicted_image, truth_floor_image
from pipeline.finishes import floor_pieces
from pipeline.finishes.classes import FLOOR_FINISHES, FloorFinish
from pipeline.finishes.features import (
    COLOUR_NAMES,
    FLOOR_NAMES,
    RELATIVE_NAMES,
    colour_medians,
    floor_cell_features,
    surface_pixels,
    with_medians,
)
from pipeline.finishes.floor_image import FloorImage, StoreyFloor, image_floor
from pipeline.finishes.floors import classify_floor, floor_record, storey_floor_map
from pipeline.finishes.model import FinishClassifier, fit_classifier
from pipeline.finishes.record import FinishMap
from pipeline.finishes.train import (
    augment,
    floor_cells,
    floor_image_cells,
    pure_cells,
    read_floor_images,
    write_floor_images,
)
from pipeline.models import FinishParams, OrthoParams, TruthFloorRegion, TruthRoom
from pipeline.progress import Progress
from pipeline.tiles import Points, in_box

WIDTH_M, DEPTH_M = 3.0, 2.0
LOOKS: dict[FloorFinish, tuple[tuple[float, float, float], float]] = {
    "floor_tiles": ((214.0, 206.0, 190.0), 0.4), "parquet": ((168.0, 120.0, 76.0), 0.1),
    "carpet": ((80.0, 90.0, 110.0), 0.0), "vinyl": ((180.0, 190.0, 184.0), 0.3),
    "polished_concrete": ((160.0, 158.0, 155.0), 0.15)}


def planted_floor(seed: int, left: FloorFinish, right: FloorFinish, *, floor_z: float = 0.0
                  ) -> tuple[FloorImage, np.ndarray]:
    """`planted_points` imaged, and its true class per pixel."""
    xyz, colour, floor = planted_points(seed, left, right, floor_z=floor_z)
    image = image_floor(xyz, colour, floor)
    truth = truth_floor_image((0.0, 0.0, floor_z), image.valid.shape, image.pixel_size_m,
                              [_room(left, right)])
    return image, truth


def planted_points(seed: int, left: FloorFinish, right: FloorFinish, *, floor_z: float = 0.0
                   ) -> tuple[np.ndarray, np.ndarray, StoreyFloor]:
    """Points on a 3 × 2 m floor, `left` finish on x < 1.4 m and `right` beyond, as a scanner leaves them (about
    one point per 5 mm pixel, colour noise, range noise), their colours and the storey's floor."""
    rng = np.random.default_rng(seed)
    regions = []
    for finish, rect in ((left, (0.0, 0.0, 1.4, DEPTH_M)), (right, (1.4, 0.0, WIDTH_M, DEPTH_M))):
        colour, scale = LOOKS[finish]
        tone = tuple(float(c) for c in np.array(colour) + rng.uniform(-10, 10, 3))
        regions.append(FloorRegion("R", "S1", finish, rect, tone, scale * float(rng.uniform(0.8, 1.2)) or 0.0,  # type: ignore[arg-type]
                                   bool(rng.random() < 0.5)))
    n = int(WIDTH_M * DEPTH_M / 0.005**2 * 0.8)
    xy = rng.uniform((0.0, 0.0), (WIDTH_M, DEPTH_M), (n, 2))
    colour = np.zeros((n, 3))
    for region in regions:
        x0, y0, x1, y1 = region.rect
        inside = (xy[:, 0] >= x0) & (xy[:, 0] < x1)
        colour[inside] = floor_look(region, xy[inside, 0], xy[inside, 1])
    colour = np.clip(colour * float(rng.uniform(0.7, 0.9)) + rng.normal(0, 3.0, colour.shape), 0, 255)
    xyz = np.column_stack([xy, floor_z + rng.normal(0, 0.001, n)]).astype(np.float32)
    return xyz, colour.astype(np.uint8), StoreyFloor("S1", floor_z, (0.0, 0.0, WIDTH_M, DEPTH_M))


def _room(left: FloorFinish, right: FloorFinish) -> TruthRoom:
    return TruthRoom(id="S1-R1", storey="S1", name="Office", kind="office",
                     polygon=[(0, 0), (WIDTH_M, 0), (WIDTH_M, DEPTH_M)], finish={"paint": (230, 230, 230)},
                     floor=[TruthFloorRegion(finish=left, x0=0, y0=0, x1=1.4, y1=DEPTH_M),
                            TruthFloorRegion(finish=right, x0=1.4, y0=0, x1=WIDTH_M, y1=DEPTH_M)])


@pytest.fixture(scope="module")
def trained() -> FinishClassifier:
    """A floor forest taught on planted floors of other seeds (tones, tile and plank sizes) than the test's."""
    params, rng = FinishParams(), np.random.default_rng(0)
    features, labels = [], []
    pairs = [("parquet", "carpet"), ("floor_tiles", "vinyl"), ("polished_concrete", "parquet"),
             ("carpet", "floor_tiles"), ("vinyl", "polished_concrete")]
    for seed, (left, right) in enumerate(pairs, start=1):
        image, classes = planted_floor(seed, left, right)  # type: ignore[arg-type]
        surface = surface_pixels(image.valid, image.valid, image.depth_mm)
        found, known = pure_cells(image.rgb, surface, image.depth_mm, classes, np.zeros_like(image.valid), params,
                                  floor_cell_features)
        features += [found, augment(found, rng, FLOOR_NAMES)]
        labels += [known] * 2
    return fit_classifier(np.concatenate(features), np.concatenate(labels), palette=FLOOR_FINISHES)


@pytest.mark.parametrize(("left", "right"), [("parquet", "carpet"), ("floor_tiles", "polished_concrete")])
def test_a_planted_floor_is_classified_per_region(trained: FinishClassifier, left: FloorFinish,
                                                   right: FloorFinish) -> None:
    image, truth = planted_floor(20, left, right)
    finish_map = classify_floor(image, classifier=trained)
    assert finish_map is not None and finish_map.palette == FLOOR_FINISHES
    evaluation = FinishEvaluation(palette=FLOOR_FINISHES)
    evaluation.add(predicted_image(finish_map, truth.shape, FinishParams().cell_px), truth, image.valid)
    summary = evaluation.summary()
    assert summary["accuracy"] >= 0.9, summary
    assert summary["per_finish"][left]["recall"] >= 0.8 and summary["per_finish"][right]["recall"] >= 0.8
    stray = sum(r.area_m2 for r in finish_map.regions if r.finish not in (left, right))
    assert stray < 0.05 * WIDTH_M * DEPTH_M, finish_map.regions
    record = floor_record(finish_map, image.floor, np.array([100.0, 200.0, 10.0]))
    assert record.storey == "S1" and record.origin == (100.0, 200.0, 10.0)
    areas = {finish: sum(r.area_m2 for r in finish_map.regions if r.finish == finish) for finish in (left, right)}
    assert areas[left] == pytest.approx(1.4 * DEPTH_M, rel=0.15)
    assert areas[right] == pytest.approx(1.6 * DEPTH_M, rel=0.15)


def test_the_floor_band_leaves_out_what_stands_on_the_floor() -> None:
    xyz = np.array([[0.5, 0.5, 0.0], [1.0, 1.0, 0.5], [1.5, 1.5, -0.2]], np.float32)
    image = image_floor(xyz, np.full((3, 3), 128, np.uint8), StoreyFloor("S1", 0.0, (0.0, 0.0, 2.0, 2.0)))
    assert int(image.valid.sum()) == 1  # the table top and the floor below are not this floor
    assert image.valid[image.valid.shape[0] - 1 - 100, 100]  # y = 0.5 m is 100 rows above the bottom edge


def test_no_floor_points_give_no_floor_map(trained: FinishClassifier) -> None:
    image = image_floor(np.zeros((0, 3), np.float32), np.zeros((0, 3), np.uint8),
                        StoreyFloor("S2", 3.0, (0.0, 0.0, 1.0, 1.0)))
    assert classify_floor(image, classifier=trained) is None


def test_floor_truth_is_drawn_in_painting_order_off_the_edges() -> None:
    room = _room("vinyl", "carpet")
    room = room.model_copy(update={"floor": [*room.floor, TruthFloorRegion(finish="floor_tiles", x0=0.5, y0=0.5,
                                                                            x1=1.0, y1=1.0)]})
    classes = truth_floor_image((0.0, 0.0, 0.0), (400, 600), 0.005, [room])
    at = {name: FLOOR_FINISHES.index(name) + 1 for name in FLOOR_FINISHES}
    assert classes[400 - 1 - 150, 150] == at["floor_tiles"]  # (0.75, 0.75): the later region
    assert classes[400 - 1 - 50, 50] == at["vinyl"]
    assert classes[400 - 1 - 50, 500] == at["carpet"]
    assert classes[400 - 1 - 50, 280] == 0  # x = 1.4025 m: on the boundary between the two
    assert classes[2, 300] == 0  # y = 1.99 m: at the room's edge


def test_a_truth_room_without_floor_still_loads() -> None:
    old = {"id": "S1-R1", "storey": "S1", "name": "Office", "kind": "office", "polygon": [(0, 0), (1, 0), (1, 1)],
           "finish": {"paint": (230, 230, 230)}}
    assert TruthRoom.model_validate(old).floor == []
    room = _room("parquet", "carpet")
    assert TruthRoom.model_validate_json(room.model_dump_json()) == room


def test_a_storey_with_no_floor_points_is_a_warning_not_a_crash(trained: FinishClassifier) -> None:
    from pipeline.finishes.floor_image import storey_floors
    from pipeline.finishes.floors import detect_floors
    from pipeline.wallimages import WallSet
    from tests.pipeline.finishes.planted import planted_wall

    image, _ = planted_wall(10)
    wall_set = WallSet([image], 0.0, 2.5)
    floors = storey_floors(wall_set)
    assert [f.storey for f in floors] == ["S1"] and floors[0].floor_z == pytest.approx(0.0)
    x0, y0, x1, y1 = floors[0].bounds
    assert x0 == pytest.approx(-0.05) and x1 == pytest.approx(4.05) and y1 - y0 == pytest.approx(0.1)

    def nothing(lo: np.ndarray, hi: np.ndarray) -> Points:
        return Points.concatenate([])

    run = detect_floors(nothing, wall_set, world_offset=np.zeros(3), classifier=trained)
    assert run.records == [] and run.maps == []
    assert run.warnings == ["S1: no point on its floor at 0.00 m; no floor finishes"]


def test_the_stored_floor_training_cells_fit_this_code() -> None:
    from pipeline.finishes.model import FLOOR_TRAINING_FILE, load_floor_classifier, read_training

    features, labels = read_training(FLOOR_TRAINING_FILE, FLOOR_FINISHES, FLOOR_NAMES)
    assert features.shape[1] == len(FLOOR_NAMES)
    assert set(np.unique(labels).tolist()) == set(range(len(FLOOR_FINISHES)))
    assert FLOOR_TRAINING_FILE.stat().st_size < 4_500_000
    classifier = load_floor_classifier()
    assert classifier.classes == FLOOR_FINISHES and classifier.palette == FLOOR_FINISHES


def _wide_column(image: FloorImage, name: str) -> float:
    """The median over the floor's seen cells of one floor descriptor."""
    features, count = floor_cell_features(image.rgb, surface_pixels(image.valid, image.valid, image.depth_mm),
                                          image.depth_mm)
    return float(np.median(features[count >= 4][:, FLOOR_NAMES.index(name)]))


def test_planks_are_one_way_at_any_contrast_and_a_tile_grid_is_not() -> None:
    parquet, _ = planted_floor(3, "parquet", "parquet")
    tiles, _ = planted_floor(3, "floor_tiles", "floor_tiles")
    # the same planks at 60 % of their contrast about the floor's mean colour, as a pale wood's faint planks
    mean = parquet.rgb[parquet.valid].astype(float).mean(axis=0)
    faint_rgb = np.where(parquet.valid[..., None], np.rint(mean + 0.6 * (parquet.rgb - mean)), 0).astype(np.uint8)
    faint = dataclasses.replace(parquet, rgb=faint_rgb)
    oneway = "pattern_oneway_10cm_15"
    assert _wide_column(parquet, oneway) > 2 * _wide_column(tiles, oneway)
    # the planks' pattern energy falls with their contrast; how one-way it is does not
    assert _wide_column(faint, "pattern_strong_10cm_15") < 0.8 * _wide_column(parquet, "pattern_strong_10cm_15")
    assert _wide_column(faint, oneway) == pytest.approx(_wide_column(parquet, oneway), abs=0.08)


def _one_finish_cells(seed: int, region: FloorRegion) -> np.ndarray:
    """The floor descriptors of the inner cells (a 62 cm window from the edges) of a floor in one region's look."""
    rng = np.random.default_rng(seed)
    n = int(WIDTH_M * DEPTH_M / 0.005**2 * 0.8)
    xy = rng.uniform((0.0, 0.0), (WIDTH_M, DEPTH_M), (n, 2))
    colour = np.clip(floor_look(region, xy[:, 0], xy[:, 1]) * 0.8 + rng.normal(0, 3.0, (n, 3)), 0, 255)
    xyz = np.column_stack([xy, rng.normal(0, 0.001, n)]).astype(np.float32)
    image = image_floor(xyz, colour.astype(np.uint8), StoreyFloor("S1", 0.0, (0.0, 0.0, WIDTH_M, DEPTH_M)))
    features, count = floor_cell_features(image.rgb, surface_pixels(image.valid, image.valid, image.depth_mm),
                                          image.depth_mm)
    inner = (slice(16, -16), slice(16, -16))
    return features[inner][count[inner] >= 4]


def test_large_tiles_are_one_way_in_30_cm_but_not_in_62_cm() -> None:
    tiles = _one_finish_cells(4, FloorRegion("R", "S1", "floor_tiles", (0.0, 0.0, WIDTH_M, DEPTH_M),
                                             (193.0, 112.0, 85.0), 0.58))
    planks = _one_finish_cells(4, FloorRegion("R", "S1", "parquet", (0.0, 0.0, WIDTH_M, DEPTH_M),
                                              (205.0, 165.0, 118.0), 0.14, True))
    for size, share in ((15, (0.3, 1.0)), (31, (0.0, 0.02))):
        oneway = FLOOR_NAMES.index(f"pattern_oneway_10cm_{size}")
        # 30 cm of 58 cm tiles often hold one grout line, as one-way as wide planks; 62 cm hold the grid
        as_planks = float((tiles[:, oneway] > np.percentile(planks[:, oneway], 10)).mean())
        assert share[0] <= as_planks <= share[1], (size, as_planks)


def test_kept_floor_images_give_the_training_the_cells_of_the_images(tmp_path: Path) -> None:
    image, truth = planted_floor(5, "parquet", "floor_tiles")
    write_floor_images(tmp_path / "images.npz", [(image, truth)])
    [(kept, kept_truth)] = read_floor_images(tmp_path / "images.npz")
    assert kept.floor == image.floor and kept.pixel_size_m == image.pixel_size_m
    for name in ("rgb", "depth_mm", "count", "valid"):
        assert np.array_equal(getattr(kept, name), getattr(image, name), equal_nan=name == "depth_mm"), name
    assert np.array_equal(kept_truth, truth)
    features, labels = floor_cells(tmp_path / "images.npz", per_class=100_000)
    found, known = floor_image_cells(image, truth, FinishParams(), np.random.default_rng([0, 2]))
    assert np.array_equal(np.sort(labels), np.sort(np.concatenate(known)))
    assert set(labels.tolist()) == {FLOOR_FINISHES.index("parquet"), FLOOR_FINISHES.index("floor_tiles")}
    assert np.allclose(np.sort(features, axis=0), np.sort(np.concatenate(found), axis=0), equal_nan=True)


def test_any_direction_swaps_the_u_and_v_descriptors_of_about_half_the_cells() -> None:
    rng = np.random.default_rng(2)
    features = rng.uniform(0.0, 1.0, (400, len(FLOOR_NAMES))).astype(np.float32)
    turned = augment(features, rng, FLOOR_NAMES, 0.0, any_direction=True)
    u, v = FLOOR_NAMES.index("pattern_u_10cm_15"), FLOOR_NAMES.index("pattern_v_10cm_15")
    swapped = np.isclose(turned[:, u], features[:, v]) & np.isclose(turned[:, v], features[:, u])
    kept = np.isclose(turned[:, u], features[:, u]) & np.isclose(turned[:, v], features[:, v])
    assert np.all(swapped | kept) and 120 < swapped.sum() < 280
    edge_u, edge_v = FLOOR_NAMES.index("edge_u_31"), FLOOR_NAMES.index("edge_v_31")
    assert np.allclose(turned[swapped, edge_u], features[swapped, edge_v])  # every direction's pair turns together
    strong = FLOOR_NAMES.index("pattern_strong_10cm_15")
    assert np.allclose(turned[:, strong], features[:, strong])


def test_any_tone_scales_each_cell_s_brightness_but_not_its_texture() -> None:
    rng = np.random.default_rng(3)
    features = rng.uniform(0.2, 1.0, (400, len(FLOOR_NAMES))).astype(np.float32)
    toned = augment(features, rng, FLOOR_NAMES, 0.0, any_tone=True)
    column = {name: FLOOR_NAMES.index(name) for name in ("value", "value_31", "value_rel", "value_std_15",
                                                          "pattern_oneway_10cm_15")}
    gain = toned[:, column["value_rel"]] / features[:, column["value_rel"]]
    assert gain.min() < 0.8 and gain.max() > 1.25, "a pale and a dark copy of cells"
    # one gain per cell on every brightness mean, the global light's on top of it on the absolute ones
    ratio = toned[:, column["value_31"]] / features[:, column["value_31"]] / gain
    assert np.allclose(ratio, ratio[0], rtol=1e-4)
    assert np.allclose(toned[:, column["value"]] / features[:, column["value"]] / gain, ratio[0], rtol=1e-4)
    for name in ("value_std_15", "pattern_oneway_10cm_15"):
        assert np.allclose(toned[:, column[name]], features[:, column[name]])


@dataclasses.dataclass(frozen=True)
class _Recorded:
    """The points of a box from points in memory (all of station 0), every box asked for kept in `asked`
    (in this process: a cluster's workers record in their own)."""

    xyz: np.ndarray
    rgb: np.ndarray
    asked: list[tuple[np.ndarray, np.ndarray]] = dataclasses.field(default_factory=list, compare=False)

    def __call__(self, lo: np.ndarray, hi: np.ndarray) -> Points:
        self.asked.append((lo, hi))
        inside = np.flatnonzero(in_box(self.xyz, lo, hi))
        return Points(self.xyz[inside], self.rgb[inside], np.zeros(len(inside), np.uint16), inside.astype(np.uint64))


SMALL_PIECE_CELLS = 40
"""Pieces of at most 0.8 m: the 3 × 2 m floor in 4 × 3 of them."""


def _in_pieces(read: _Recorded, floor: StoreyFloor, trained: FinishClassifier, monkeypatch: pytest.MonkeyPatch,
               cluster: Connection | None = None) -> tuple[FinishMap, np.ndarray, float]:
    monkeypatch.setattr(floor_pieces, "PIECE_CELLS", SMALL_PIECE_CELLS)
    found = storey_floor_map(read, floor, ortho=OrthoParams(), params=FinishParams(), classifier=trained,
                             cluster=cluster)
    assert not isinstance(found, str), found
    return found


def test_a_floor_classified_in_pieces_is_the_floor_classified_whole(trained: FinishClassifier,
                                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    xyz, rgb, floor = planted_points(21, "parquet", "floor_tiles")
    whole = classify_floor(image_floor(xyz, rgb, floor), classifier=trained)
    assert whole is not None
    read = _Recorded(xyz, rgb)
    pieces, seen, _ = _in_pieces(read, floor, trained, monkeypatch)
    np.testing.assert_array_equal(pieces.labels, whole.labels)  # every cell, not a share of them
    assert pieces.regions == whole.regions and len(whole.regions) >= 2
    assert (pieces.cell_size_m, pieces.top_m, pieces.palette) == (whole.cell_size_m, whole.top_m, whole.palette)
    np.testing.assert_array_equal(seen, image_floor(xyz, rgb, floor).valid)
    # no box asked for holds more than one piece and its margin (the floor is 3 × 2 m, a piece 0.8 m)
    layout = floor_pieces.floor_pieces(floor, 0.005, 4)
    assert len(layout) == 12 and len(read.asked) == len(layout)  # each piece read and imaged once
    widest_m = (SMALL_PIECE_CELLS + 2 * floor_pieces.margin_cells(4, OrthoParams().pinhole_px)) * 0.02 + 0.01
    extents = np.array([hi - lo for lo, hi in read.asked])
    assert extents[:, :2].max() <= widest_m < 2.0, extents.max(axis=0)


def test_a_floor_in_pieces_on_two_workers_is_the_serial_floor(trained: FinishClassifier,
                                                              monkeypatch: pytest.MonkeyPatch) -> None:
    xyz, rgb, floor = planted_points(22, "carpet", "vinyl")
    serial = _in_pieces(_Recorded(xyz, rgb), floor, trained, monkeypatch)
    told: list[str] = []
    with Connection(Cluster(workers=2)) as connection:
        found = storey_floor_map(_Recorded(xyz, rgb), floor, ortho=OrthoParams(), params=FinishParams(),
                                 classifier=trained, cluster=connection,
                                 progress=Progress(lambda stage, _: told.append(stage)))
    assert not isinstance(found, str), found
    np.testing.assert_array_equal(found[0].labels, serial[0].labels)
    assert found[0].regions == serial[0].regions
    np.testing.assert_array_equal(found[1], serial[1])
    assert told[0] == "floor finishes: imaging S1: 0/12" and told[-1] == "floor finishes: classifying S1: 12/12"


def test_a_piece_described_against_the_whole_floors_medians_has_its_relative_descriptors() -> None:
    image, _ = planted_floor(23, "vinyl", "parquet")
    surface = surface_pixels(image.valid, image.valid, image.depth_mm)
    features, count = floor_cell_features(image.rgb, surface, image.depth_mm)
    means = features[..., [FLOOR_NAMES.index(name) for name in COLOUR_NAMES]]
    medians = colour_medians(*means[count > 0].T)
    piece = floor_cell_features(image.rgb[:200, :240], surface[:200, :240], image.depth_mm[:200, :240])[0]
    relative = [FLOOR_NAMES.index(name) for name in RELATIVE_NAMES]
    assert not np.array_equal(piece[..., relative], features[:50, :60, relative])  # its own medians differ
    np.testing.assert_array_equal(with_medians(piece, medians)[..., relative], features[:50, :60, relative])
