"""A library entry from one scanned unknown object: its templates cropped from the wall, written atomically,
and the next run types the others like it; a crop that cannot make a template is refused in words."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from pipeline.library import DEFAULT_LIBRARY, LibraryError, add_template, load_library
from pipeline.library_crop import entry_from_crop
from pipeline.models import UNKNOWN, UnknownParams
from pipeline.run import detect
from pipeline.wallimages import WallSet
from tests.pipeline.test_unknowns import BOX, WALL_H, _scanned_wall

PLACES = ((0.5, 0.9), (1.4, 0.6))


def test_one_instance_taught_finds_the_others(tmp_path: Path) -> None:
    image = _scanned_wall([(u, v, BOX, (40, 90, 160)) for u, v in PLACES])
    wall_set = WallSet([image], 0.0, WALL_H)
    before = detect(wall_set, load_library(), unknowns=UnknownParams()).detections
    assert [d.type for d in before] == [UNKNOWN, UNKNOWN]
    folder = tmp_path / "library"
    shutil.copytree(DEFAULT_LIBRARY, folder)
    entry, colour, depth = entry_from_crop(image, before[0], "junction_box")
    assert entry.size_mm == pytest.approx((BOX[0] * 1000, BOX[1] * 1000, BOX[2] * 1000), abs=10)
    add_template(folder, entry, colour, depth)
    library = load_library(folder)
    assert library.entry("junction_box") == entry and (folder / "junction_box_depth.npy").is_file()
    after = detect(wall_set, library, unknowns=UnknownParams()).detections
    assert sorted((d.type, round(d.u, 1), round(d.v, 1)) for d in after) == sorted(
        ("junction_box", u, v) for u, v in PLACES)


def test_a_crop_that_makes_no_template_is_refused() -> None:
    image = _scanned_wall([(0.5, 0.9, BOX, (40, 90, 160))])
    found = [d for d in detect(WallSet([image], 0.0, WALL_H), load_library(), unknowns=UnknownParams()).detections]
    box = found[0]
    with pytest.raises(LibraryError, match="an object name is a letter"):
        entry_from_crop(image, box, "../box")
    with pytest.raises(LibraryError, match="smaller than 2 × 2 pixels"):
        entry_from_crop(image, box.model_copy(update={"width": 0.004}), "box")
    with pytest.raises(LibraryError, match="reaches past its wall's scan"):
        entry_from_crop(image, box.model_copy(update={"u": 0.02}), "box")
    image.valid[:] = False
    with pytest.raises(LibraryError, match="only 0% of the element's box was scanned"):
        entry_from_crop(image, box, "box")
