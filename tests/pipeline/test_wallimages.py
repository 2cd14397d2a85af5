"""Steps 1–4 on the example building: openings where the truth says, colour spread halved, cache reused."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline.io import Scan
from pipeline.openings import opening_mask
from pipeline.survey import project_walls
from pipeline.wallimages import build_wall_images


@pytest.fixture(scope="module")
def example_walls(small_example):
    wall_set, reused = project_walls(small_example, force=True)
    assert not reused
    return wall_set


def _true_wall(small_example, record) -> dict:
    truth = json.loads((small_example.folder / "truth_walls.json").read_text())["walls"]
    return max(truth, key=lambda t: np.dot(t["normal"], record.normal)
               - abs(np.dot(np.subtract(record.origin, t["origin"]), t["normal"])))


def test_openings_within_3_cm(small_example, example_walls) -> None:
    for image in example_walls.images:
        truth = _true_wall(small_example, image.record)["openings"]
        found = image.record.openings
        assert [o.kind for o in found] == [o["kind"] for o in sorted(truth, key=lambda o: o["u0"])], image.record.id
        for mine, true in zip(found, sorted(truth, key=lambda o: o["u0"]), strict=True):
            assert np.allclose([mine.u0, mine.v0, mine.u1, mine.v1], [true[k] for k in ("u0", "v0", "u1", "v1")],
                               atol=0.03)
        mask = opening_mask(found, image.valid.shape, small_example.record.ortho.pixel_size_m)
        np.testing.assert_array_equal(image.visible, image.valid & ~mask)  # visible: seen and no opening
        if found:  # a door's recessed leaf is seen, yet it is not wall to recognise on
            assert (image.valid & mask).any(), image.record.id


def test_normalisation_halves_the_plain_wall_colour_spread(example_walls) -> None:
    assert set(example_walls.colour_spread) == {image.record.id for image in example_walls.images}
    for wall_id, (raw, normalised) in example_walls.colour_spread.items():
        print(f"{wall_id}: plain wall colour std {raw:.1f} → {normalised:.1f}")
        assert normalised <= 0.5 * raw, wall_id


def test_cache_is_reused_and_identical(small_example, example_walls) -> None:
    again, reused = project_walls(small_example)
    assert reused
    assert [i.record.id for i in again.images] == [i.record.id for i in example_walls.images]
    for first, second in zip(example_walls.images, again.images, strict=True):
        assert first.record == second.record
        np.testing.assert_array_equal(first.rgb, second.rgb)
        np.testing.assert_array_equal(first.visible, second.visible)
        np.testing.assert_allclose(first.depth_mm[first.valid], second.depth_mm[second.valid], atol=1e-4)


def test_detections_file_walls_follow_the_contract(example_walls) -> None:
    for image in example_walls.images:
        listed = image.record.contract()
        assert set(listed) == {"id", "origin", "u", "v", "normal", "width", "height"}
        assert np.allclose(np.cross(listed["u"], listed["v"]), listed["normal"])


def test_scans_without_colour_give_depth_only_images_with_a_warning(small_example) -> None:
    scans = [Scan(s.name, s.path, s.xyz, np.full_like(np.asarray(s.rgb), 128), False, s.origin)
             for s in small_example.load_scans()]
    wall_set = build_wall_images(scans, small_example.offset)
    assert wall_set.images and any("depth-only" in w for w in wall_set.warnings)
    assert all(np.isfinite(image.depth_mm[image.valid]).all() for image in wall_set.images)


def test_a_wall_seen_too_little_is_kept_with_a_warning_and_one_never_seen_is_skipped(example_walls) -> None:
    from dataclasses import replace

    from pipeline.wallimages import collect_wall_set
    from pipeline.walls import Segmentation

    whole = example_walls.images[0]
    glimpse = np.zeros_like(whole.valid)
    glimpse[:5, :5] = True  # 25 pixels seen of the whole wall
    sparse = replace(whole, record=whole.record.model_copy(update={"id": "W98"}), valid=glimpse,
                     visible=glimpse, count=np.where(glimpse, whole.count, 0).astype(whole.count.dtype))
    blind = replace(whole, record=whole.record.model_copy(update={"id": "W99"}), valid=np.zeros_like(glimpse),
                    visible=np.zeros_like(glimpse), count=np.zeros_like(whole.count))
    wall_set = collect_wall_set([whole, sparse, blind], Segmentation(None, None, []), any_colour=True)
    assert [image.record.id for image in wall_set.images] == [whole.record.id, "W98"]
    assert [w for w in wall_set.warnings if w.startswith("W98")] == [
        f"W98: only {glimpse.mean():.1%} of the wall seen ({int(sparse.count.sum()):,} points), too little to "
        "recognise objects on"]
    assert "W99: no point on the wall; skipped" in wall_set.warnings


def test_the_pixel_size_is_the_rasterisations_not_the_wall_height_over_its_rows(small_example, example_walls) -> None:
    """Rows and columns are rounded up, so the height over the rows is smaller than the pixel: a detection's
    `u = column · pixel` read with it fell short of the truth by up to 16 mm ten metres along a wall."""
    pixel = small_example.record.ortho.pixel_size_m
    cached, reused = project_walls(small_example)
    assert reused
    for image in [*example_walls.images, *cached.images]:
        assert image.pixel_size_m == pixel, image.record.id
    shrunk = [image.record.height / image.rgb.shape[0] for image in example_walls.images]
    assert min(shrunk) < pixel * (1 - 1e-4)  # a wall whose height is no whole number of pixels is among them
