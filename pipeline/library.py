"""Object libraries (DESIGN.md §4.3): colour and depth templates at known scale, validated on load.

A library is a folder with `library.json` and the images it names. Templates are resampled to the
orthoimage pixel size; an object without a depth image gets the box of its `size_mm` as depth template.
Every problem is reported with the library file and the object it concerns.
"""

from __future__ import annotations

import functools
import io
import json
import re
import struct
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import PIL.JpegImagePlugin
import PIL.PngImagePlugin
from pydantic import ValidationError

from pipeline import atomic
from pipeline.errors import AsisError, describe
from pipeline.models import LibraryEntry, LibraryFile, read_json_model

LIBRARY_FILE = "library.json"
DEFAULT_LIBRARY = Path(__file__).resolve().parents[1] / "static" / "library"
MAX_IMAGE_PIXELS = 25_000_000
"""Template images beyond this (5000 × 5000 px, ~100 MB decoded) are refused from their header, before
decoding: a 1 MB PNG can declare 20000 × 20000 px and take 2.5 GB to decode."""
_SIZE_TOLERANCE = 0.15
"""A template image may differ from `size_mm` by this share (or 2 px) before it is taken as inconsistent."""
_OBJECT_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_\-]{0,63}")


class LibraryError(AsisError):
    """A malformed library; the message names the file and the object."""


class _Unreadable(Exception):
    """A template image that cannot be used, and why (turned into a LibraryError naming the object)."""


class _TooLarge(_Unreadable):
    """An image whose header declares more pixels than a template may have."""


def check_object_name(name: str) -> str:
    """`name` when it can name a library object (and its `NAME_colour.png`): a letter, then up to 63 letters,
    digits, `_` or `-`; no path separators or dots, so the files it names stay inside the library.

    The one rule for `asis library add-image` and the review server's image upload; raises `LibraryError`.
    """
    if not _OBJECT_NAME.fullmatch(name):
        shown = name[:65] + ("…" if len(name) > 65 else "")
        raise LibraryError(f"{shown!r}: an object name is a letter then letters, digits, _ or - (64 at most)")
    return name


@dataclass(frozen=True)
class Template:
    """One library object resampled to the working pixel size."""

    entry: LibraryEntry
    colour: np.ndarray | None
    """(h, w, 3) uint8 front, or None when the object has no colour image."""
    depth_mm: np.ndarray
    """(h, w) float32 protrusion in mm (the box of `size_mm` when the library has no depth image)."""
    depth_is_box: bool

    @property
    def name(self) -> str:
        return self.entry.name

    @property
    def protrusion_mm(self) -> float:
        return float(self.entry.size_mm[2])

    @property
    def shape(self) -> tuple[int, int]:
        return self.depth_mm.shape


@dataclass(frozen=True)
class Library:
    folder: Path
    entries: tuple[LibraryEntry, ...]

    @property
    def names(self) -> list[str]:
        return [e.name for e in self.entries]

    def entry(self, name: str) -> LibraryEntry | None:
        return next((e for e in self.entries if e.name == name), None)

    def templates(self, pixel_size_m: float) -> list[Template]:
        """Every wall object resampled to `pixel_size_m` (metres per orthoimage pixel, as `OrthoParams`): colour
        (h, w, 3) uint8 and depth (h, w) float32 mm, h × w from `size_mm`; cached per pixel size.
        Free-standing objects have none: they are never looked for on a wall image."""
        return list(_templates(self, pixel_size_m))

    @property
    def free_standing(self) -> list[LibraryEntry]:
        """The objects that stand on the floor (`pipeline.freestanding`)."""
        return [e for e in self.entries if e.free_standing]

    def views(self, entry: LibraryEntry) -> list[np.ndarray]:
        """A free-standing object's colour images, (h, w, 3) uint8 each: its front and its other views."""
        names = [entry.colour] if entry.colour is not None else []
        return [_read(self.folder / name, True) for name in names + list(entry.views)]


def load_library(folder: Path | None = None) -> Library:
    """Read and validate a library folder (DESIGN.md §4.3); every template is checked now.

    Args:
        folder: the folder holding `library.json` and its images, or None for the bundled library.

    Returns the library. Raises `LibraryError` naming the file and the object for a missing or invalid
    `library.json`, a template missing, outside the folder, undecodable, too large, of the wrong type or shape,
    or inconsistent with the object's `size_mm`.
    """
    folder = Path(folder) if folder is not None else DEFAULT_LIBRARY
    path = folder / LIBRARY_FILE
    if not path.exists():
        raise LibraryError(f"{folder}: not an object library (no {LIBRARY_FILE})")
    parsed = read_json_model(path, LibraryFile, "library file", error=LibraryError)
    if not parsed.objects:
        raise LibraryError(f"{path}: the library lists no objects")
    names = [e.name for e in parsed.objects]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise LibraryError(f"{path}: object names must be unique; repeated: {', '.join(duplicates)}")
    library = Library(folder, tuple(parsed.objects))
    for entry in library.entries:
        _check(library, entry)
    return library


def _check(library: Library, entry: LibraryEntry) -> None:
    def fail(problem: str) -> None:
        raise LibraryError(f"{library.folder / LIBRARY_FILE}: object {entry.name!r}: {problem}")

    if entry.colour is None and entry.depth is None and not entry.free_standing:
        fail("needs a colour or a depth template (or both)")
    if entry.views and not entry.free_standing:
        fail("only a free-standing object has views (set \"free_standing\": true)")
    base = library.folder.resolve()
    named = [("colour", entry.colour), ("depth", entry.depth)] + [("view", view) for view in entry.views]
    for kind, name in named:
        if name is None:
            continue
        path = library.folder / name
        if not path.resolve().is_relative_to(base):
            fail(f"{kind} template {name}: outside the library folder")
        if not path.is_file():
            fail(f"{kind} template {name}: missing or unreadable (no such file)")
        try:
            shape = _image_shape(path, kind != "depth")
            if min(shape) < 2:
                raise _Unreadable(f"empty image ({shape[1]} × {shape[0]} px)")
            if kind == "view":  # a side or the top: not the front's width × height
                _read(path, True)
                continue
            expected = (entry.size_mm[1] / entry.mm_per_px, entry.size_mm[0] / entry.mm_per_px)
            for actual, wanted, axis in zip(shape, expected, ("height", "width")):
                if abs(actual - wanted) > max(2.0, _SIZE_TOLERANCE * wanted):
                    raise _Unreadable(f"{axis} {actual} px is {actual * entry.mm_per_px:.0f} mm at "
                                      f"{entry.mm_per_px:g} mm/px, but size_mm says {wanted * entry.mm_per_px:.0f} mm")
            _read(path, kind == "colour")
        except _Unreadable as problem:
            fail(f"{kind} template {name}: {problem}")


def _image_shape(path: Path, colour: bool) -> tuple[int, int]:
    """(height, width) in px from the file's header, without decoding it; refuses what is too large."""
    if not colour and path.suffix.lower() == ".npy":
        try:
            array = np.load(path, mmap_mode="r", allow_pickle=False)
        except (ValueError, OSError, EOFError) as error:
            raise _Unreadable(f"missing or unreadable (not a numeric .npy array: {error})") from None
        if array.ndim != 2:
            raise _Unreadable(f"a depth array must be 2-D (height × width), this one has shape {array.shape}")
        if array.dtype.kind not in "fiu":
            raise _Unreadable(f"a depth array must hold real numbers, this one is {array.dtype}")
        height, width = array.shape
    else:
        width, height, _ = _image_header(path)
    if width * height > MAX_IMAGE_PIXELS:
        raise _TooLarge(f"{width} × {height} px is more than the {MAX_IMAGE_PIXELS / 1e6:.0f} megapixels a "
                          "template may have")
    return height, width


def _image_header(path: Path) -> tuple[int, int, str]:
    """(width, height, format) of a PNG or JPEG from its header. Pillow's format classes read the header only
    and, unlike `PIL.Image.open`, leave the size to us (its own bomb check would hide it)."""
    for reader in (PIL.PngImagePlugin.PngImageFile, PIL.JpegImagePlugin.JpegImageFile):
        try:
            with reader(path) as image:
                size = image.width, image.height, str(image.format)
                if reader is PIL.PngImagePlugin.PngImageFile:
                    image.verify()  # every chunk's checksum, without decompressing: a flipped byte is refused
                return size
        except (OSError, SyntaxError, ValueError, struct.error, IndexError):
            continue
    raise _Unreadable("missing or unreadable (not a PNG or JPEG image, or a corrupt one)")


def _read(path: Path, colour: bool) -> np.ndarray:
    """A colour template as RGB uint8, or a depth template as float32 mm; `_Unreadable` when it cannot be.
    The caller has checked the header (`_image_shape`) first."""
    return _read_colour(path) if colour else _read_depth(path)


def _decoded(path: Path) -> np.ndarray:
    """The pixels as Pillow decodes them: (h, w) grey (uint8, or uint16 for 16-bit), (h, w, 3) RGB or
    (h, w, 4) RGBA uint8. Pillow rather than OpenCV: a corrupt PNG or JPEG is an exception here, where libpng
    and libjpeg under OpenCV also print their complaints to stderr."""
    try:
        with PIL.Image.open(path) as image:
            image.load()
            if image.mode in ("L", "I", "I;16", "I;16B", "I;16L"):
                array = np.asarray(image)
                return array if array.dtype == np.uint8 else np.clip(array, 0, 65535).astype(np.uint16)
            transparent = "A" in image.mode or "transparency" in image.info
            return np.asarray(image.convert("RGBA" if transparent else "RGB"))
    except (OSError, ValueError, SyntaxError, PIL.Image.DecompressionBombError):
        raise _Unreadable("missing or unreadable (the image does not decode)") from None


def _read_colour(path: Path) -> np.ndarray:
    image = _decoded(path)
    if image.dtype != np.uint8:
        image = (image / 257).astype(np.uint8)
    if image.ndim == 2:
        return np.repeat(image[..., None], 3, axis=2)
    if image.shape[2] == 4:  # transparent background: composite onto white, as printed signs are
        alpha = image[..., 3:4].astype(np.float32) / 255.0
        return (image[..., :3] * alpha + 255.0 * (1 - alpha)).astype(np.uint8)
    return image


def _read_depth(path: Path) -> np.ndarray:
    """float32 mm from a .npy (finite numbers only), or from a 16-bit PNG in 0.1 mm units."""
    if path.suffix.lower() == ".npy":
        try:
            depth = np.load(path, allow_pickle=False).astype(np.float32)
        except (ValueError, OSError, EOFError) as error:
            raise _Unreadable(f"missing or unreadable ({error})") from None
        if not np.isfinite(depth).all():
            raise _Unreadable("holds NaN or infinite depths; a depth template gives every pixel a protrusion")
        return depth
    image = _decoded(path)
    if image.ndim != 2:
        raise _Unreadable("missing or unreadable (a depth image is a one-channel 16-bit PNG)")
    return image.astype(np.float32) / 10.0


@functools.lru_cache(maxsize=16)
def _templates(library: Library, pixel_size_m: float) -> tuple[Template, ...]:
    templates = []
    for entry in library.entries:
        if entry.free_standing:
            continue
        size = (max(2, round(entry.size_mm[0] / (pixel_size_m * 1000))),
                max(2, round(entry.size_mm[1] / (pixel_size_m * 1000))))
        colour = None
        if entry.colour is not None:
            colour = cv2.resize(_read(library.folder / entry.colour, True), size, interpolation=cv2.INTER_AREA)
        if entry.depth is not None:
            depth = cv2.resize(_read(library.folder / entry.depth, False), size, interpolation=cv2.INTER_AREA)
        else:
            depth = np.full(size[::-1], float(entry.size_mm[2]), np.float32)
        templates.append(Template(entry, colour, depth.astype(np.float32), entry.depth is None))
    return tuple(templates)


def add_image(
    folder: Path,
    name: str,
    image_path: Path,
    size_mm: tuple[float, float],
    *,
    depth_mm: float = 2.0,
    ifc_class: str = "IfcSign",
    predefined_type: str = "PICTORAL",
    mm_per_px: float = 1.0,
) -> LibraryEntry:
    """Add (or replace) an object whose front is an image, resampled to `mm_per_px`.

    Args:
        folder: the library folder (created with its `library.json` when missing).
        name: the object's name (`check_object_name`); its image is written as `NAME_colour.png`.
        image_path: a PNG, JPEG or SVG of the object's front.
        size_mm: (width, height) of the object on the wall, mm.
        depth_mm: its protrusion from the wall, mm (a sign: 2).
        ifc_class, predefined_type: how `asis export --ifc` writes it.
        mm_per_px: scale of the stored template.

    Returns the new entry. Raises `LibraryError` (nothing written) for a bad name or size, an image that does
    not decode or declares more than `MAX_IMAGE_PIXELS`, or a library that would not load afterwards.
    """
    folder = Path(folder)
    check_object_name(name)
    colour_name = f"{name}_colour.png"
    try:
        entry = LibraryEntry(name=name, ifc_class=ifc_class, predefined_type=predefined_type,
                             size_mm=(size_mm[0], size_mm[1], depth_mm), mm_per_px=mm_per_px, colour=colour_name)
    except ValidationError as error:
        raise LibraryError(f"{name}: {describe(error)}") from None
    width_px, height_px = round(size_mm[0] / mm_per_px), round(size_mm[1] / mm_per_px)
    if min(width_px, height_px) < 2 or width_px * height_px > MAX_IMAGE_PIXELS:
        raise LibraryError(f"{name}: {size_mm[0]:g} × {size_mm[1]:g} mm at {mm_per_px:g} mm/px is a "
                           f"{width_px} × {height_px} px template; it must be 2 px to "
                           f"{MAX_IMAGE_PIXELS / 1e6:.0f} megapixels")
    decoded = _decode_front(image_path, width_px, height_px)
    decoded = cv2.resize(decoded, (width_px, height_px), interpolation=cv2.INTER_AREA)
    ok, encoded = cv2.imencode(".png", decoded)
    if not ok:
        raise LibraryError(f"{image_path.name}: could not be encoded as PNG")
    _store(folder, entry, {colour_name: encoded.tobytes()})
    return entry


def add_template(folder: Path, entry: LibraryEntry, colour: np.ndarray, depth_mm: np.ndarray) -> LibraryEntry:
    """Add (or replace) an object with its colour and depth templates, as scanned (`pipeline.library_crop`).

    Args:
        folder: the library folder (created with its `library.json` when missing).
        entry: the object; its `colour` and `depth` name the files written (`NAME_colour.png`,
            `NAME_depth.npy`), its `size_mm` and `mm_per_px` must agree with the arrays' shape.
        colour: (h, w, 3) uint8 RGB front.
        depth_mm: (h, w) float32 protrusion, mm, finite.

    Returns the entry. Each file is written atomically, `library.json` last, and the library is read back;
    raises `LibraryError` (for a bad name, or templates that would not load).
    """
    folder = Path(folder)
    check_object_name(entry.name)
    if entry.colour is None or entry.depth is None:
        raise LibraryError(f"{entry.name}: a scanned object needs both its colour and its depth file named")
    ok, encoded = cv2.imencode(".png", cv2.cvtColor(colour, cv2.COLOR_RGB2BGR))
    if not ok:
        raise LibraryError(f"{entry.name}: its colour template could not be encoded as PNG")
    buffer = io.BytesIO()
    np.save(buffer, np.ascontiguousarray(depth_mm, np.float32), allow_pickle=False)
    _store(folder, entry, {entry.colour: encoded.tobytes(), entry.depth: buffer.getvalue()})
    return entry


def _store(folder: Path, entry: LibraryEntry, files: dict[str, bytes]) -> None:
    """The entry's template files, then `library.json` with it (replacing an object of its name), each written
    atomically; the library must load afterwards."""
    path = folder / LIBRARY_FILE
    objects = []
    if path.is_file():
        objects = [e for e in load_library(folder).entries if e.name != entry.name]
    folder.mkdir(parents=True, exist_ok=True)
    for name, data in files.items():
        atomic.write_bytes(folder / name, data)
    document = LibraryFile(objects=[*objects, entry]).model_dump(exclude_none=True)
    atomic.write_text(path, json.dumps(document, indent=1) + "\n")
    load_library(folder)  # what we wrote must load


def _decode_front(image_path: Path, width_px: int, height_px: int) -> np.ndarray:
    """The image as decoded by OpenCV (SVG rendered at the template's size), its size checked first."""
    if not image_path.is_file():
        raise LibraryError(f"{image_path}: no such image")
    if image_path.suffix.lower() == ".svg":
        import cairosvg

        try:
            png = cairosvg.svg2png(url=str(image_path), output_width=width_px, output_height=height_px)
        except Exception as error:  # cairosvg raises parser errors of several libraries
            raise LibraryError(f"{image_path.name}: not a readable SVG ({error})") from None
        decoded = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED)
    else:
        try:
            _image_shape(image_path, colour=True)
            decoded = _decoded(image_path)
        except _TooLarge as problem:
            raise LibraryError(f"{image_path.name}: {problem}") from None
        except _Unreadable:
            raise LibraryError(f"{image_path.name}: not a readable PNG, JPEG or SVG image") from None
        if decoded.ndim == 3:  # OpenCV order for resizing and encoding
            decoded = cv2.cvtColor(decoded, cv2.COLOR_RGBA2BGRA if decoded.shape[2] == 4 else cv2.COLOR_RGB2BGR)
    if decoded is None or decoded.size == 0:
        raise LibraryError(f"{image_path.name}: not a readable PNG, JPEG or SVG image")
    return decoded
