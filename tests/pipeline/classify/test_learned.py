"""The learned classifier: trained from the library alone, cached as numbers by the library's hash, never
trusted when its file is damaged or made for another library."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from examples.building.components import NOMINAL, library_models
from examples.building.write import write_library
from pipeline.classify import learned
from pipeline.classify.augment import NOT_AN_OBJECT, training_places
from pipeline.classify.descriptor import SIZE, describe
from pipeline.classify.learned import (
    LEARNED_FILE,
    library_classifier,
    library_key,
    load_classifier,
    project_classifier,
    train_from_library,
)
from pipeline.library import Library, load_library

PIXEL_M = 0.005


def plates(folder: Path, socket_mm: float = 9.0, switch_mm: float = 12.0, *, recess_mm: float = 1.0,
           rocker_mm: float = 0.5, detail: float = 0.15) -> Library:
    """A library of a 1-gang socket and a 1-gang switch of one 86 mm outline, `switch_mm − socket_mm` apart,
    by default with shallow recesses, near-flush rockers and faint marks (as the example's seeds draw them)."""
    style = dataclasses.replace(NOMINAL, socket_mm=socket_mm, switch_mm=switch_mm, recess_mm=recess_mm,
                                rocker_mm=rocker_mm, detail=detail)
    models = tuple(m for m in library_models(style) if m.name in ("socket_1gang", "switch_1gang"))
    folder.mkdir(parents=True, exist_ok=True)
    write_library(folder, models)
    return load_library(folder)


def _never_trained(*args: object, **kwargs: object) -> None:
    raise AssertionError("trained again, where the cache should have been read")


def test_a_descriptor_has_its_stated_length_and_counts_what_leaves_the_image_as_unseen() -> None:
    rgb = np.full((40, 40, 3), 200, np.uint8)
    depth = np.zeros((40, 40), np.float32)
    inside = describe(rgb, depth, (20.0, 20.0), (17, 17), pixel_size_m=PIXEL_M)
    at_edge = describe(rgb, depth, (2.0, 20.0), (17, 17), pixel_size_m=PIXEL_M)
    assert inside.shape == at_edge.shape == (SIZE,)
    assert np.isfinite(inside).all() and np.isfinite(at_edge).all()


def test_trained_from_the_library_alone_it_tells_unseen_renderings_of_look_alikes_apart(tmp_path: Path) -> None:
    library = plates(tmp_path / "library")
    templates = library.templates(PIXEL_M)
    classifier = train_from_library(templates, library_key(library, PIXEL_M), pixel_size_m=PIXEL_M)
    x, labels = training_places(templates, per_type=60, pixel_size_m=PIXEL_M, seed=7)  # other augmentations
    predicted = np.array(classifier.classes)[classifier.probabilities(x).argmax(axis=1)]
    accuracy = {kind: float(np.mean(predicted[np.array(labels) == kind] == kind))
                for kind in ("socket_1gang", "switch_1gang", NOT_AN_OBJECT)}
    # half the renderings are sparse scans (0.1-0.8 points a pixel), where rockers and shutters barely show
    assert min(accuracy.values()) >= 0.85, accuracy


def test_the_ten_type_library_trains_a_class_per_type_and_not_an_object(tmp_path: Path) -> None:
    library = load_library()  # its training time is `benchmarks.typing.training_speed`'s (target 30 s)
    classifier, notes = library_classifier(library, PIXEL_M, cache=tmp_path)
    assert notes == [] and sorted(classifier.classes) == sorted([*library.names, NOT_AN_OBJECT])


def test_the_cache_is_reused_and_holds_numbers_only(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    library = plates(tmp_path / "library")
    first, _ = library_classifier(library, PIXEL_M, cache=tmp_path / "cache")
    (stored,) = (tmp_path / "cache").glob("*.npz")
    monkeypatch.setattr(learned, "train_from_library", _never_trained)
    again, notes = library_classifier(library, PIXEL_M, cache=tmp_path / "cache")
    assert notes == []
    with np.load(stored, allow_pickle=False) as arrays:  # raises if anything needed a pickle
        assert "train_x" in arrays
    x = first.train_x[:50]
    np.testing.assert_allclose(again.probabilities(x), first.probabilities(x), rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("damage", ["garbage", "truncated"])
def test_a_corrupt_cache_is_rebuilt_with_a_warning(tmp_path: Path, damage: str) -> None:
    library = plates(tmp_path / "library")
    library_classifier(library, PIXEL_M, cache=tmp_path / "cache")
    (stored,) = (tmp_path / "cache").glob("*.npz")
    content = stored.read_bytes()
    stored.write_bytes(b"not a classifier" if damage == "garbage" else content[: len(content) // 2])
    rebuilt, notes = library_classifier(library, PIXEL_M, cache=tmp_path / "cache")
    assert len(notes) == 1 and "rebuilt from the library" in notes[0] and "unreadable" in notes[0]
    assert load_classifier(stored, rebuilt.library_key).classes == rebuilt.classes  # sound again


def test_a_cache_made_for_another_library_is_rebuilt_with_a_warning(tmp_path: Path) -> None:
    ours = plates(tmp_path / "ours")
    other = plates(tmp_path / "other", socket_mm=8.0)
    assert library_key(ours, PIXEL_M) != library_key(other, PIXEL_M)
    library_classifier(other, PIXEL_M, cache=tmp_path / "cache")
    (made_for_other,) = (tmp_path / "cache").glob("*.npz")
    made_for_other.rename(tmp_path / "cache" / f"{library_key(ours, PIXEL_M)}.npz")  # as if copied over
    _, notes = library_classifier(ours, PIXEL_M, cache=tmp_path / "cache")
    assert len(notes) == 1 and "made for another library" in notes[0]


def test_a_damaged_learned_file_of_a_project_is_ignored_with_a_warning(tmp_path: Path) -> None:
    library = plates(tmp_path / "library")
    (tmp_path / "project").mkdir()
    (tmp_path / "project" / LEARNED_FILE).write_bytes(b"PK\x03\x04 half a zip")
    classifier, notes = project_classifier(tmp_path / "project", library, PIXEL_M, cache=tmp_path / "cache")
    assert classifier.reviewed == 0, "the library-trained classifier, not the damaged file"
    assert len(notes) == 1 and notes[0].startswith(f"{tmp_path / 'project' / LEARNED_FILE}: unreadable")
    assert "detecting with the library-trained classifier" in notes[0]
