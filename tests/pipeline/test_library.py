"""Object libraries: the bundled one loads, malformed ones fail naming the object, real sign graphics can be added."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from pipeline.library import DEFAULT_LIBRARY, LibraryError, add_image, load_library


def _copy_default(tmp_path: Path) -> Path:
    folder = tmp_path / "library"
    shutil.copytree(DEFAULT_LIBRARY, folder)
    return folder


def _edit(folder: Path, change) -> None:
    document = json.loads((folder / "library.json").read_text())
    change(document["objects"])
    (folder / "library.json").write_text(json.dumps(document))


def test_default_library_covers_the_usual_components() -> None:
    library = load_library()
    assert {"socket_1gang", "socket_2gang", "socket_3gang", "switch_1gang", "switch_3gang", "extinguisher",
            "call_point", "exit_sign", "extinguisher_sign", "call_point_sign"} <= set(library.names)
    for template in library.templates(0.005):
        width, height = template.entry.size_mm[:2]
        assert template.shape == (round(height / 5), round(width / 5))
        assert template.colour is None or template.colour.shape[:2] == template.shape


def test_default_library_is_rendered_from_the_example_models(tmp_path: Path) -> None:
    from examples.building.components import LIBRARY_MODELS
    from examples.building.write import write_library

    write_library(tmp_path / "again", LIBRARY_MODELS)
    for name in (DEFAULT_LIBRARY / "library.json", *DEFAULT_LIBRARY.glob("*.png")):
        assert (tmp_path / "again" / name.name).read_bytes() == name.read_bytes(), name.name


def test_templates_at_another_scale_are_resampled_and_boxes_derived(tmp_path: Path) -> None:
    folder = tmp_path / "lib"
    folder.mkdir()
    fine = np.zeros((40, 80, 3), np.uint8)  # 80 × 40 mm at 1 mm/px
    fine[:, :40] = (255, 0, 0)
    cv2.imwrite(str(folder / "plate.png"), fine)
    (folder / "library.json").write_text(json.dumps({"objects": [
        {"name": "plate", "size_mm": [80, 40, 12], "mm_per_px": 1, "colour": "plate.png"}]}))
    (template,) = load_library(folder).templates(0.005)
    assert template.shape == (8, 16) and template.colour.shape == (8, 16, 3)
    assert template.depth_is_box and np.all(template.depth_mm == 12.0)


@pytest.mark.parametrize("change, message", [
    (lambda objects: objects[0].update(colour="absent.png"), "'socket_1gang': colour template absent.png: missing"),
    (lambda objects: objects[1].update(size_mm=[300, 86, 9]), "'socket_2gang': colour template"),
    (lambda objects: objects[2].update(colour_space="rgb"), "'socket_3gang': colour_space: unknown key"),
    (lambda objects: objects[3].pop("size_mm"), "'switch_1gang': size_mm: Field required"),
    (lambda objects: objects.append(dict(objects[0])), "repeated: socket_1gang"),
    (lambda objects: objects[4].update(colour=None, depth=None), "'switch_3gang': needs a colour or a depth"),
])
def test_malformed_libraries_name_the_object(tmp_path: Path, change, message: str) -> None:
    folder = _copy_default(tmp_path)
    _edit(folder, change)
    with pytest.raises(LibraryError, match=message.replace("(", r"\(").replace(")", r"\)")):
        load_library(folder)


def test_unreadable_and_empty_images(tmp_path: Path) -> None:
    folder = _copy_default(tmp_path)
    (folder / "exit_sign_colour.png").write_bytes(b"not a png")
    with pytest.raises(LibraryError, match="'exit_sign': colour template exit_sign_colour.png: missing or unreadable"):
        load_library(folder)
    folder = _copy_default(tmp_path / "b")
    np.save(folder / "extinguisher_depth.npy", np.zeros((0, 0), np.float32))
    with pytest.raises(LibraryError, match="'extinguisher': depth template"):
        load_library(folder)


def test_not_a_library(tmp_path: Path) -> None:
    with pytest.raises(LibraryError, match="not an object library"):
        load_library(tmp_path)
    (tmp_path / "library.json").write_text("{oops")
    with pytest.raises(LibraryError, match="not valid JSON"):
        load_library(tmp_path)


def test_add_real_iso_7010_svg(shared_data: Path, tmp_path: Path) -> None:
    svg = shared_data / "signs" / "ISO_7010_F001.svg"
    entry = add_image(tmp_path / "mine", "fire_extinguisher_iso", svg, (150.0, 150.0))
    library = load_library(tmp_path / "mine")
    assert library.names == ["fire_extinguisher_iso"] and entry.ifc_class == "IfcSign"
    (template,) = library.templates(0.005)
    red = (template.colour[..., 0] > 150) & (template.colour[..., 1] < 80)
    assert template.shape == (30, 30) and red.mean() > 0.4, "the sign is mostly safety red"
    assert not any(Path(__file__).resolve().parents[2].rglob("fire_extinguisher_iso*"))


def test_add_png_next_to_existing_objects(tmp_path: Path) -> None:
    folder = _copy_default(tmp_path)
    image = tmp_path / "green.jpg"
    cv2.imwrite(str(image), np.full((60, 120, 3), (60, 160, 30), np.uint8))
    add_image(folder, "green_sign", image, (240.0, 120.0))
    library = load_library(folder)
    assert "green_sign" in library.names and "socket_1gang" in library.names
    with pytest.raises(LibraryError, match="not a readable PNG, JPEG or SVG"):
        bad = tmp_path / "bad.png"
        bad.write_bytes(b"garbage")
        add_image(folder, "bad", bad, (100.0, 100.0))


def _png_declaring(width: int, height: int, *, decodable: bool = False) -> bytes:
    """A PNG whose header declares `width` × `height` px: black rows compressed ~1000:1 when `decodable`, else
    a few bytes of data (enough for a header check, not for a decoder)."""
    import struct
    import zlib

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    header = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    compressor = zlib.compressobj(9)
    rows = [compressor.compress(b"\0" * (1 + 3 * width)) for _ in range(height)] if decodable else [b"\0" * 1000]
    data = b"".join(rows) + compressor.flush() if decodable else zlib.compress(rows[0])
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", data) + chunk(b"IEND", b"")


def test_an_image_declaring_36_megapixels_is_refused_before_decoding(tmp_path: Path) -> None:
    """A 0.1 MB PNG of 6000 × 6000 px decodes to 108 MB (20000 × 20000 px: 1.2 MB to 2.3 GB, 9 s)."""
    import resource

    bomb = tmp_path / "bomb.png"
    bomb.write_bytes(_png_declaring(6000, 6000, decodable=True))
    assert bomb.stat().st_size < 200_000
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    with pytest.raises(LibraryError, match=r"^bomb.png: 6000 × 6000 px is more than the 25 megapixels"):
        add_image(tmp_path / "library", "bomb", bomb, (200.0, 200.0))
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before < 50_000  # kB: nothing was decoded
    assert not (tmp_path / "library").exists()


@pytest.mark.parametrize("name", ["../x", "a/b", "", ".hidden", "x" * 65, "sign.png"])
def test_object_names_cannot_leave_the_library(tmp_path: Path, name: str) -> None:
    image = tmp_path / "sign.png"
    cv2.imwrite(str(image), np.full((60, 120, 3), 200, np.uint8))
    with pytest.raises(LibraryError, match="an object name is a letter then letters, digits, _ or -"):
        add_image(tmp_path / "library", name, image, (240.0, 120.0))
    assert not (tmp_path / "library").exists() and not (tmp_path / "x_colour.png").exists()


def test_check_object_name_is_the_shared_rule() -> None:
    from pipeline.library import check_object_name

    assert check_object_name("exit_sign-2") == "exit_sign-2"
    with pytest.raises(LibraryError):
        check_object_name("../x")


@pytest.mark.parametrize("make, problem", [
    (lambda shape: np.zeros(shape, np.complex64), "a depth array must hold real numbers, this one is complex64"),
    (lambda shape: np.zeros((*shape, 2), np.float32), r"a depth array must be 2-D \(height × width\), this one has"),
    (lambda shape: np.full(shape, np.nan, np.float32), "holds NaN or infinite depths"),
    (lambda shape: np.full(shape, None, object),
     r"missing or unreadable \(not a numeric .npy array: Array can.t be memory-mapped: Python objects"),
])
def test_malformed_depth_arrays_name_the_object(tmp_path: Path, make, problem: str) -> None:
    folder = _copy_default(tmp_path)
    entry = next(e for e in load_library(folder).entries if e.depth is not None and e.depth.endswith(".npy"))
    shape = np.load(folder / entry.depth).shape
    np.save(folder / entry.depth, make(shape), allow_pickle=True)
    with pytest.raises(LibraryError, match=rf"object '{entry.name}': depth template {entry.depth}: {problem}"):
        load_library(folder)


def test_templates_outside_the_folder_and_oversized_ones_are_refused(tmp_path: Path) -> None:
    folder = _copy_default(tmp_path)
    (tmp_path / "elsewhere.png").write_bytes((folder / "exit_sign_colour.png").read_bytes())
    _edit(folder, lambda objects: next(o for o in objects if o["name"] == "exit_sign").update(
        colour="../elsewhere.png"))
    with pytest.raises(LibraryError, match="'exit_sign': colour template ../elsewhere.png: outside the library"):
        load_library(folder)
    folder = _copy_default(tmp_path / "b")
    (folder / "exit_sign_colour.png").write_bytes(_png_declaring(20000, 20000))
    with pytest.raises(LibraryError, match="'exit_sign': colour template exit_sign_colour.png: 20000 × 20000 px"):
        load_library(folder)


def test_non_finite_or_huge_sizes_are_refused(tmp_path: Path) -> None:
    folder = _copy_default(tmp_path)
    _edit(folder, lambda objects: objects[0].update(size_mm=[1e9, 86, 9]))
    with pytest.raises(LibraryError, match=r"'socket_1gang': size_mm.0: Input should be less than or equal to 5000"):
        load_library(folder)
    (folder / "library.json").write_text('{"objects": [{"name": "a", "size_mm": [NaN, 1, 1], "colour": "a.png"}]}')
    with pytest.raises(LibraryError, match=r"object 'a': size_mm.0: Input should be a finite number"):
        load_library(folder)
