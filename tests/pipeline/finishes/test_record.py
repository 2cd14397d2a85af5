"""Finish maps: region rectangles cover exactly their cells, the overlay shows them, corrections keep ids, the
cache reads back what it wrote and refuses what does not fit."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pipeline.finishes.cache import finish_paths, load_finish_map, save_finish_map
from pipeline.finishes.classes import FINISHES, FLOOR_FINISHES, FLOOR_LEGEND, LEGEND
from pipeline.finishes.overlay import finish_overlay
from pipeline.finishes.record import FinishMap, FinishRegion, FloorFinishes, region_rectangles
from pipeline.finishes.review import (
    Correction,
    FloorCorrection,
    apply_corrections,
    correct_at,
    correct_region,
    on_floor,
)

CELL_M = 0.02


def _map() -> FinishMap:
    """A 2 m × 1.2 m wall: wood dado (region 1), plaster above it (2), a glass pane in the plaster (3)."""
    labels = np.full((60, 100), 2, np.int32)
    labels[40:, :] = 1
    labels[10:25, 30:60] = 3
    labels[:, 95:] = 0  # an opening
    regions = (FinishRegion(id=1, finish="wood", confidence=0.9, area_m2=0.76),
               FinishRegion(id=2, finish="plaster", confidence=0.8, area_m2=1.0),
               FinishRegion(id=3, finish="glass", confidence=0.7, area_m2=0.18))
    return FinishMap("W1", CELL_M, 1.2, labels, regions)


def _rasterise(rects: dict[int, list], shape: tuple[int, int]) -> np.ndarray:
    out = np.zeros(shape, np.int32)
    for region_id, boxes in rects.items():
        for u0, v0, u1, v1 in boxes:
            c0, c1 = round(u0 / CELL_M), round(u1 / CELL_M)
            r0, r1 = round((1.2 - v1) / CELL_M), round((1.2 - v0) / CELL_M)
            assert not out[r0:r1, c0:c1].any(), "rectangles overlap"
            out[r0:r1, c0:c1] = region_id
    return out


def test_rectangles_cover_each_region_exactly() -> None:
    finish_map = _map()
    rects = region_rectangles(finish_map.labels, CELL_M, 1.2, 2.0, 1.2)
    np.testing.assert_array_equal(_rasterise(rects, finish_map.labels.shape), finish_map.labels)
    assert len(rects[1]) == 1 and len(rects[3]) == 1, "a rectangle stays one rectangle"


def test_random_labels_round_trip_through_rectangles() -> None:
    labels = np.random.default_rng(3).integers(0, 4, (30, 40)).astype(np.int32)
    rects = region_rectangles(labels, CELL_M, 30 * CELL_M, 40 * CELL_M, 30 * CELL_M)
    top = 30 * CELL_M
    out = np.zeros_like(labels)
    for region_id, boxes in rects.items():
        for u0, v0, u1, v1 in boxes:
            rows = slice(round((top - v1) / CELL_M), round((top - v0) / CELL_M))
            out[rows, round(u0 / CELL_M):round(u1 / CELL_M)] = region_id
    np.testing.assert_array_equal(out, labels)


def test_record_and_region_at() -> None:
    finish_map = _map()
    assert finish_map.region_at(0.9, 0.1) == 1 and finish_map.region_at(0.9, 0.9) == 3
    assert finish_map.region_at(1.95, 0.5) == 0 and finish_map.region_at(5.0, 0.5) == 0
    record = finish_map.record(2.0, 1.2)
    assert [r.finish for r in record.regions] == ["wood", "plaster", "glass"]
    area = sum((u1 - u0) * (v1 - v0) for u0, v0, u1, v1 in record.regions[2].rects)
    assert area == pytest.approx(15 * 30 * CELL_M**2)
    assert finish_map.classes()[50, 10] == FINISHES.index("wood") + 1


def test_overlay_colours_regions_and_leaves_the_rest_clear() -> None:
    finish_map = _map()
    rgba, legend = finish_overlay(finish_map, shape=(240, 400), opacity=0.5, outline_px=0)
    assert rgba.shape == (240, 400, 4) and rgba.dtype == np.uint8
    assert legend == {name: LEGEND[name] for name in ("plaster", "wood", "glass")}
    assert tuple(rgba[230, 40, :3]) == LEGEND["wood"] and rgba[230, 40, 3] == 128
    assert tuple(rgba[70, 170, :3]) == LEGEND["glass"]
    assert rgba[100, 395, 3] == 0, "no finish over the opening"
    outlined, _ = finish_overlay(finish_map, shape=(240, 400), outline_px=2)
    assert outlined[160, 40, 3] == 255 and outlined[230, 40, 3] < 255, "borders opaque, insides translucent"
    with pytest.raises(ValueError, match="opacity"):
        finish_overlay(finish_map, opacity=2.0)


def test_a_floor_map_is_drawn_in_the_floor_legend() -> None:
    """A floor's regions are of `FLOOR_FINISHES`: their colours and legend are the floors', whatever index a
    floor finish has among the walls' (parquet is second on floors, tiles second on walls)."""
    labels = np.ones((20, 30), np.int32)
    labels[:, 20:] = 2
    regions = (FinishRegion(id=1, finish="parquet", confidence=0.9, area_m2=0.24),
               FinishRegion(id=2, finish="floor_tiles", confidence=0.8, area_m2=0.12))
    rgba, legend = finish_overlay(FinishMap("floor-S1", CELL_M, 0.4, labels, regions, FLOOR_FINISHES),
                                  outline_px=0)
    assert legend == {"floor_tiles": FLOOR_LEGEND["floor_tiles"], "parquet": FLOOR_LEGEND["parquet"]}
    assert tuple(rgba[5, 5, :3]) == FLOOR_LEGEND["parquet"] and tuple(rgba[5, 25, :3]) == FLOOR_LEGEND["floor_tiles"]


def test_a_correction_changes_one_region_and_keeps_its_id() -> None:
    finish_map = _map()
    corrected = correct_region(finish_map, 3, "tiles")
    assert corrected.region(3).finish == "tiles" and corrected.region(3).reviewed
    assert corrected.region(3).confidence == 1.0 and corrected.region(2) == finish_map.region(2)
    assert finish_map.region(3).finish == "glass", "the original is untouched"
    np.testing.assert_array_equal(corrected.labels, finish_map.labels)
    assert correct_at(finish_map, 0.2, 0.2, "tiles").region(1).finish == "tiles"
    with pytest.raises(ValueError, match="no finish region 9"):
        correct_region(finish_map, 9, "wood")
    with pytest.raises(ValueError, match="unknown finish"):
        correct_region(finish_map, 1, "marble")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="no finish region at"):
        correct_at(finish_map, 1.95, 0.5, "wood")
    corrections = [Correction(0.2, 0.2, "tiles"), Correction(1.95, 0.5, "wood"), Correction(0.2, 0.2, "concrete")]
    replayed = apply_corrections(finish_map, corrections)
    assert replayed.region(1).finish == "concrete" and replayed.region(2).finish == "plaster"


def test_corrections_replayed_on_the_exported_regions_agree_with_the_map() -> None:
    """What a detections file carries (regions as rectangles) takes a journal's corrections as the map does:
    the export shows what the reviewer saw."""
    finish_map = _map()
    record = finish_map.record(2.0, 1.2)
    corrections = [Correction(0.2, 0.2, "wood"), Correction(1.5, 0.3, "tiles"), Correction(1.95, 0.5, "glass")]
    on_map, on_record = apply_corrections(finish_map, corrections), apply_corrections(record, corrections)
    assert [r.finish for r in on_record.regions] == [r.finish for r in on_map.regions]
    assert [r.reviewed for r in on_record.regions] == [r.reviewed for r in on_map.regions]
    assert on_record.regions[0].rects == record.regions[0].rects, "the shapes stay"
    for u, v in ((0.2, 0.2), (1.5, 0.3), (1.0, 1.0), (1.95, 0.5)):
        assert record.region_at(u, v) == finish_map.region_at(u, v)


def test_floor_corrections_are_world_points_replayed_on_the_floor_map_and_its_record() -> None:
    """A storey's floor corrections name world points: the floor's map and its detections-file form take them
    in its own metres (from its corner), and only floor finishes."""
    labels = np.full((20, 50), 1, np.int32)
    labels[:, 30:] = 2
    labels[15:, :5] = 0  # unseen
    regions = (FinishRegion(id=1, finish="parquet", confidence=0.9, area_m2=0.24),
               FinishRegion(id=2, finish="floor_tiles", confidence=0.8, area_m2=0.16))
    floor_map = FinishMap("floor-S1", CELL_M, 0.4, labels, regions, FLOOR_FINISHES)
    wall_form = floor_map.record(1.0, 0.4)
    record = FloorFinishes(storey="S1", origin=(100.0, 200.0, 3.0), cell_size_m=CELL_M, regions=wall_form.regions)
    stored = [FloorCorrection("S1", 100.7, 200.1, "carpet"), FloorCorrection("S2", 100.1, 200.1, "vinyl"),
              FloorCorrection("S1", 100.02, 200.02, "vinyl")]  # another storey; an unseen cell: skipped
    local = on_floor(record, stored)
    assert local == [Correction(pytest.approx(0.7), pytest.approx(0.1), "carpet"),
                     Correction(pytest.approx(0.02), pytest.approx(0.02), "vinyl")]
    on_map, on_record = apply_corrections(floor_map, local), apply_corrections(record, local)
    assert [r.finish for r in on_map.regions] == [r.finish for r in on_record.regions] == ["parquet", "carpet"]
    assert on_record.regions[1].reviewed and on_record.origin == record.origin
    with pytest.raises(ValueError, match="unknown finish 'wood'"):
        correct_region(record, 1, "wood")  # a wall finish is not a floor's
    with pytest.raises(ValueError, match="unknown finish 'carpet'"):
        correct_region(_map(), 1, "carpet")  # nor a floor's a wall's
    with pytest.raises(ValueError, match="the floor of S1 has no finish region at"):
        correct_at(record, 0.02, 0.02, "vinyl")


def test_cache_round_trip_and_refusals(tmp_path: Path) -> None:
    finish_map = _map()
    save_finish_map(tmp_path, finish_map, {"cell_px": 4})
    loaded = load_finish_map(tmp_path, "W1")
    assert loaded is not None and loaded.regions == finish_map.regions
    np.testing.assert_array_equal(loaded.labels, finish_map.labels)
    assert (loaded.cell_size_m, loaded.top_m) == (finish_map.cell_size_m, finish_map.top_m)
    assert load_finish_map(tmp_path, "W2") is None
    image_path, record_path = finish_paths(tmp_path, "W1")
    record = json.loads(record_path.read_text())
    record["regions"] = record["regions"][:2]  # region 3 still in the label image
    record_path.write_text(json.dumps(record))
    assert load_finish_map(tmp_path, "W1") is None
    record_path.write_text("{not json")
    assert load_finish_map(tmp_path, "W1") is None
    assert not list(tmp_path.glob("*.tmp*")) and image_path.is_file()
