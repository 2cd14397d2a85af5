"""Object libraries (DESIGN.md §4.3): colour and depth templates at known scale, validated on load.

A library is a folder with `library.json` and the images it names. Templates are resampled to the
orthoimage pixel size; an object without a depth image gets the box of its `size_mm` as depth template.
Every problem is reported with the library file and the object it concerns.
"""

from __future__ import annotations

import functools
import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from pydantic import ValidationError

from pipeline import atomic
from pipeline.errors import AsisError
from pipeline.models import LibraryEntry, LibraryFile

LIBRARY_FILE = "library.json"
DEFAULT_LIBRARY = Path(__file__).resolve().parents[1] / "static" / "library"
_SIZE_TOLERANCE = 0.15
"""A template image may differ from `size_mm` by this share (or 2 px) before it is taken as inconsistent."""


class LibraryError(AsisError):
    """A malformed library; the message names the file and the object."""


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
        return list(_templates(self, pixel_size_m))


def load_library(folder: Path | None = None) -> Library:
    """Read and validate a library folder (the default library when None); every image is checked now."""
    folder = Path(folder) if folder is not None else DEFAULT_LIBRARY
    path = folder / LIBRARY_FILE
    if not path.is_file():
        raise LibraryError(f"{folder}: not an object library (no {LIBRARY_FILE})")
    try:
        raw = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise LibraryError(f"{path}: not valid JSON ({error})") from None
    try:
        parsed = LibraryFile.model_validate(raw)
    except ValidationError as error:
        raise LibraryError(f"{path}: {_describe(error, raw)}") from None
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


def _describe(error: ValidationError, raw: object) -> str:
    first = error.errors()[0]
    location = list(first["loc"])
    where = ".".join(str(p) for p in location)
    if len(location) >= 2 and location[0] == "objects" and isinstance(location[1], int):
        try:
            name = raw["objects"][location[1]].get("name", f"#{location[1]}")  # type: ignore[index]
        except (KeyError, TypeError, AttributeError, IndexError):
            name = f"#{location[1]}"
        field = ".".join(str(p) for p in location[2:]) or "entry"
        message = "unknown key" if first["type"] == "extra_forbidden" else first["msg"]
        return f"object {name!r}: {field}: {message}"
    return f"{where}: {first['msg']}"


def _check(library: Library, entry: LibraryEntry) -> None:
    def fail(problem: str) -> None:
        raise LibraryError(f"{library.folder / LIBRARY_FILE}: object {entry.name!r}: {problem}")

    if min(entry.size_mm[:2]) <= 0 or entry.size_mm[2] < 0:
        fail(f"size_mm must be positive, got {list(entry.size_mm)}")
    if entry.colour is None and entry.depth is None:
        fail("needs a colour or a depth template (or both)")
    for kind, name in (("colour", entry.colour), ("depth", entry.depth)):
        if name is None:
            continue
        image = _read(library.folder / name, kind == "colour")
        if image is None:
            fail(f"{kind} template {name}: missing or unreadable")
        if image.size == 0 or min(image.shape[:2]) < 2:
            fail(f"{kind} template {name}: empty image")
        expected = (entry.size_mm[1] / entry.mm_per_px, entry.size_mm[0] / entry.mm_per_px)
        for actual, wanted, axis in zip(image.shape[:2], expected, ("height", "width")):
            if abs(actual - wanted) > max(2.0, _SIZE_TOLERANCE * wanted):
                fail(f"{kind} template {name}: {axis} {actual} px is {actual * entry.mm_per_px:.0f} mm at "
                     f"{entry.mm_per_px:g} mm/px, but size_mm says {wanted * entry.mm_per_px:.0f} mm")


def _read(path: Path, colour: bool) -> np.ndarray | None:
    """A colour template as RGB uint8, or a depth template as float32 mm; None when missing or unreadable."""
    if not path.is_file():
        return None
    return _read_colour(path) if colour else _read_depth(path)


def _read_colour(path: Path) -> np.ndarray | None:
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        return None
    if image.dtype != np.uint8:
        image = (image / 257).astype(np.uint8)
    if image.ndim == 2:
        return cv2.cvtColor(image, cv2.COLOR_GRAY2RGB)
    if image.shape[2] == 4:  # transparent background: composite onto white, as printed signs are
        alpha = image[..., 3:4].astype(np.float32) / 255.0
        image = (image[..., :3] * alpha + 255.0 * (1 - alpha)).astype(np.uint8)
    return cv2.cvtColor(image[..., :3], cv2.COLOR_BGR2RGB)


def _read_depth(path: Path) -> np.ndarray | None:
    """float32 mm from a .npy, or from a 16-bit PNG in 0.1 mm units."""
    if path.suffix.lower() == ".npy":
        try:
            depth = np.load(path, allow_pickle=False)
        except (ValueError, OSError):
            return None
        if depth.ndim != 2 or not np.issubdtype(depth.dtype, np.number):
            return None
        return np.nan_to_num(depth.astype(np.float32))
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None or image.ndim != 2:
        return None
    return image.astype(np.float32) / 10.0


@functools.lru_cache(maxsize=16)
def _templates(library: Library, pixel_size_m: float) -> tuple[Template, ...]:
    templates = []
    for entry in library.entries:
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


def add_image(folder: Path, name: str, image_path: Path, size_mm: tuple[float, float], *, depth_mm: float = 2.0,
              ifc_class: str = "IfcSign", predefined_type: str = "PICTORAL", mm_per_px: float = 1.0) -> LibraryEntry:
    """Add (or replace) an object whose front is `image_path` (PNG, JPEG or SVG), written at `mm_per_px`."""
    folder = Path(folder)
    if not image_path.is_file():
        raise LibraryError(f"{image_path}: no such image")
    width_px, height_px = round(size_mm[0] / mm_per_px), round(size_mm[1] / mm_per_px)
    if image_path.suffix.lower() == ".svg":
        import cairosvg

        try:
            png = cairosvg.svg2png(url=str(image_path), output_width=width_px, output_height=height_px)
        except Exception as error:  # cairosvg raises parser errors of several libraries
            raise LibraryError(f"{image_path.name}: not a readable SVG ({error})") from None
        decoded = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED)
    else:
        decoded = cv2.imread(str(image_path), cv2.IMREAD_UNCHANGED)
    if decoded is None or decoded.size == 0:
        raise LibraryError(f"{image_path.name}: not a readable PNG, JPEG or SVG image")
    decoded = cv2.resize(decoded, (width_px, height_px), interpolation=cv2.INTER_AREA)
    folder.mkdir(parents=True, exist_ok=True)
    colour_name = f"{name}_colour.png"
    ok, encoded = cv2.imencode(".png", decoded)
    if not ok:
        raise LibraryError(f"{image_path.name}: could not be encoded as PNG")
    entry = LibraryEntry(name=name, ifc_class=ifc_class, predefined_type=predefined_type,
                         size_mm=(size_mm[0], size_mm[1], depth_mm), mm_per_px=mm_per_px, colour=colour_name)
    path = folder / LIBRARY_FILE
    objects = []
    if path.is_file():
        objects = [e for e in load_library(folder).entries if e.name != name]
    atomic.write_bytes(folder / colour_name, encoded.tobytes())
    document = LibraryFile(objects=[*objects, entry]).model_dump(exclude_none=True)
    atomic.write_text(path, json.dumps(document, indent=1) + "\n")
    load_library(folder)  # what we wrote must load
    return entry
