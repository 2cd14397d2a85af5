"""The document fuzz cases: IFC designs, project, library, truth and detections files and their mutations.

Shared by `test_documents.py` (which asserts each outcome) and `benchmarks/fuzz.py` (which tabulates them), like
`scans.py`. Each case writes one mutated file (truncated, bytes flipped in header or body, a field that lies,
NaN or infinity, huge numbers and arrays, missing keys, self and dangling IFC references, deep nesting, empty, a
folder instead of a file, a wrong extension) and reads it as asis does, in a forked child
(`mutate.run_isolated`). A read must be right (no non-finite IFC centre), a refusal exactly one `AsisError`
whose one-line message names the file; any other exception, a signal, a contained native crash (a reader that
does not validate first) or memory growth over twice the file's size plus 200 MB is "wrong". Case ids are
FORMAT-MUTATION-SEED.

The real IFC file is read from ../shared/data in place; only its mutations are written, to a scratch folder.
"""

from __future__ import annotations

import json
import math
import random
import re
import shutil
import struct
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

from tests.conftest import SHARED_DATA
from tests.fuzz import mutate
from tests.fuzz.mutate import DELETE, Mutator, Verdict

REAL_IFC = SHARED_DATA / "ifc" / "IfcOpenHouse_IFC4.ifc"


class DocumentCase(mutate.FuzzCase):
    """One mutated document. Its format is the family: "ifc" (a design asis wrote), "ifcreal", "project",
    "truth", "detections" or "library"; `make` returns the file (written with its siblings for a library)."""


@dataclass(frozen=True)
class Base:
    """A valid document of one family, as asis names it, and the folder of its siblings (a library's images)."""

    format: str
    name: str
    data: bytes
    tree: Path | None = None


# ---------------------------------------------------------------- IFC reference and text edits

_ENTITY = re.compile(r"^#(\d+)=(IFC\w+)\((.*)\);$", re.MULTILINE)
_REFERENCE = re.compile(r"#(\d+)")
_PLACEMENT = re.compile(r"^#(\d+)=IFCLOCALPLACEMENT\((\$|#\d+),(#\d+)\);$", re.MULTILINE)
_MISSING = "#987654321"
"""A reference to no entity of the file."""

TextEdit = Callable[[str, random.Random], str]


def _text(edit: TextEdit) -> Mutator:
    """An edit of an IFC file's STEP text as a bytes mutator."""
    return lambda data, rng: edit(data.decode(), rng).encode()


def _replace_line(text: str, match: re.Match[str], line: str) -> str:
    return text[: match.start()] + line + text[match.end():]


def _placement(text: str, rng: random.Random) -> re.Match[str]:
    return rng.choice(list(_PLACEMENT.finditer(text)))


def _referring(text: str, rng: random.Random) -> re.Match[str]:
    """A seeded entity with at least one reference among its arguments."""
    return rng.choice([m for m in _ENTITY.finditer(text) if _REFERENCE.search(m.group(3))])


def ifc_self_placement(text: str, rng: random.Random) -> str:
    """`#23=IFCLOCALPLACEMENT(#23,#22)`, the issue's SIGSEGV in `asis check`."""
    m = _placement(text, rng)
    return _replace_line(text, m, f"#{m.group(1)}=IFCLOCALPLACEMENT(#{m.group(1)},{m.group(3)});")


def ifc_placement_loop(text: str, rng: random.Random) -> str:
    first = _placement(text, rng)
    second = next(m for m in _PLACEMENT.finditer(text) if m.group(1) != first.group(1))
    text = _replace_line(text, first, f"#{first.group(1)}=IFCLOCALPLACEMENT(#{second.group(1)},{first.group(3)});")
    second = next(m for m in _PLACEMENT.finditer(text) if m.group(1) == second.group(1))
    return _replace_line(text, second, f"#{second.group(1)}=IFCLOCALPLACEMENT(#{first.group(1)},{second.group(3)});")


def _placement_position(position: str) -> TextEdit:
    """A placement whose relative position (second argument) is `position`: dangling, unset or a string."""

    def edit(text: str, rng: random.Random) -> str:
        m = _placement(text, rng)
        return _replace_line(text, m, f"#{m.group(1)}=IFCLOCALPLACEMENT({m.group(2)},{position});")

    return edit


def _first_reference(to: str | None) -> TextEdit:
    """A seeded entity's first reference pointed at `to`, or at the entity itself."""

    def edit(text: str, rng: random.Random) -> str:
        m = _referring(text, rng)
        arguments = _REFERENCE.sub(to or f"#{m.group(1)}", m.group(3), count=1)
        return _replace_line(text, m, f"#{m.group(1)}={m.group(2)}({arguments});")

    return edit


def ifc_huge_coordinates(text: str, rng: random.Random) -> str:
    m = rng.choice([m for m in _ENTITY.finditer(text) if m.group(2) == "IFCCARTESIANPOINT"])
    return _replace_line(text, m, f"#{m.group(1)}=IFCCARTESIANPOINT((1.E308,-1.E308,1.E308));")


def ifc_deep_nesting(text: str, rng: random.Random) -> str:
    depth = rng.randrange(20_000, 60_000)
    line = f"#987654320=IFCPROPERTYSINGLEVALUE('x',$,{'(' * depth}{')' * depth},$);\n"
    if "ENDSEC;\nEND-ISO" in text:
        return text.replace("ENDSEC;\nEND-ISO", line + "ENDSEC;\nEND-ISO", 1)
    return text.replace("ENDSEC;", line + "ENDSEC;", 2)


IFC_EDITS: dict[str, Mutator] = {
    "self-placement": _text(ifc_self_placement), "placement-loop": _text(ifc_placement_loop),
    "dangling-placement": _text(_placement_position(_MISSING)), "positionless": _text(_placement_position("$")),
    "string-for-reference": _text(_placement_position("'oops'")), "self-reference": _text(_first_reference(None)),
    "dangling": _text(_first_reference(_MISSING)), "huge-coordinates": _text(ifc_huge_coordinates),
    "deep-nesting": _text(ifc_deep_nesting),
    "no-end": mutate.replace(b"END-ISO-10303-21;", b""),
    "no-header": _text(lambda text, rng: text.split("\n", 1)[1]),
    "unknown-schema": _text(lambda text, rng: re.sub(r"FILE_SCHEMA\(\('[^']*'\)\)", "FILE_SCHEMA(('IFC9'))", text)),
}
IFC_REPEATED = ("self-reference", "dangling", "huge-coordinates")
"""Edits of a seeded entity worth a second seed on the small design."""

# ---------------------------------------------------------------- JSON documents and their lies


def project_document() -> dict[str, Any]:
    from pipeline.models import ProjectFile, ScanRecord

    scan = ScanRecord(name="a.ply", path="a.ply", points=10, has_colour=True, source_size=100, source_mtime_ns=1)
    return ProjectFile(name="fuzz", offset=(1000.0, 2000.0, 0.0), scans=[scan]).model_dump(mode="json")


def truth_document() -> dict[str, Any]:
    return {"objects": [{"id": "t1", "type": "socket_1gang", "center": [1.0, 0.0, 0.3], "wall": "W1",
                         "size": [0.08, 0.08, 0.02]},
                        {"id": "t2", "type": "exit_sign", "center": [0.0, 2.0, 2.2]}]}


def detections_document() -> dict[str, Any]:
    from pipeline.models import DetectionsFile
    from tests.pipeline.bim.test_ifc import WALLS, _detections

    return DetectionsFile(walls=WALLS, detections=_detections()).model_dump(mode="json")


def _huge_walls() -> list[Any]:
    from tests.pipeline.bim.test_ifc import WALLS

    return [WALLS[0]] * 30_000


NAN, INF = math.nan, math.inf
LIES: dict[str, list[tuple[str, tuple[str | int, ...], object]]] = {
    "project": [
        ("pixel-zero", ("ortho", "pixel_size_m"), 0), ("pixel-negative", ("ortho", "pixel_size_m"), -0.005),
        ("pixel-nan", ("ortho", "pixel_size_m"), NAN), ("pixel-inf", ("ortho", "pixel_size_m"), INF),
        ("pixel-huge", ("ortho", "pixel_size_m"), 1e308), ("pixel-string", ("ortho", "pixel_size_m"), "5mm"),
        ("samples-negative", ("walls", "sample_points"), -5),
        ("iterations-huge", ("walls", "ransac_iterations"), 10**30),
        ("name-missing", ("name",), DELETE), ("points-missing", ("scans", 0, "points"), DELETE),
        ("scans-dict", ("scans",), {"a": 1}), ("offset-huge-array", ("offset",), [0.0] * 1_000_000),
        ("offset-nan", ("offset", 1), NAN), ("unknown-key", ("colour",), "red"), ("schema-7", ("schema_version",), 7),
        ("points-negative", ("scans", 0, "points"), -1), ("root-null", (), None),
    ],
    "truth": [
        ("center-nan", ("objects", 0, "center", 0), NAN), ("center-short", ("objects", 0, "center"), [1.0, 2.0]),
        ("center-huge-array", ("objects", 0, "center"), [0.0] * 1_000_000),
        ("id-missing", ("objects", 1, "id"), DELETE),
        ("objects-dict", ("objects",), {"id": "t1"}), ("size-negative", ("objects", 0, "size", 0), -0.08),
        ("type-number", ("objects", 0, "type"), 7), ("center-inf", ("objects", 1, "center", 2), INF),
        ("root-list", (), []),
    ],
    "detections": [
        ("wall-without-id", ("walls", 0, "id"), DELETE), ("wall-width-negative", ("walls", 1, "width"), -4.0),
        ("wall-origin-nan", ("walls", 0, "origin", 0), NAN), ("wall-u-short", ("walls", 0, "u"), [1.0]),
        ("status-bogus", ("detections", 0, "status"), "maybe"), ("center-inf", ("detections", 2, "center", 1), INF),
        ("detections-missing", ("detections",), DELETE), ("width-negative", ("detections", 1, "width"), -0.1),
        ("score-string", ("detections", 3, "score"), "high"), ("walls-huge", ("walls",), _huge_walls()),
        ("center-huge-number", ("detections", 0, "center", 0), 1e308), ("wall-not-dict", ("walls", 1), "W2"),
    ],
    "library": [
        ("size-zero", ("objects", 0, "size_mm", 0), 0), ("size-nan", ("objects", 1, "size_mm", 1), NAN),
        ("size-huge", ("objects", 2, "size_mm", 0), 1e308), ("mm-per-px-zero", ("objects", 3, "mm_per_px"), 0),
        ("name-missing", ("objects", 4, "name"), DELETE),
        ("colour-outside", ("objects", 7, "colour"), "../../etc/passwd"),
        ("depth-missing-file", ("objects", 0, "depth"), "absent.npy"), ("objects-empty", ("objects",), []),
        ("templates-none", ("objects", 8, "colour"), None), ("colour-number", ("objects", 9, "colour"), 12),
    ],
}
"""Field lies by family: (mutation, where in the document, value or `DELETE`)."""


def nesting(depth: int = 100_000) -> Mutator:
    """A document whose `objects` nests `depth` arrays (the issue's RecursionError)."""
    return lambda data, rng: b'{"objects": ' + b"[" * depth + b"]" * depth + b"}"


# ---------------------------------------------------------------- library images and depth maps

PNG = "exit_sign_colour.png"
NPY = "socket_1gang_depth.npy"


def png_declaring(width: int, height: int) -> bytes:
    """A tiny PNG whose header declares `width` × `height` pixels (the issue's 2.5 GB decode)."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(b"\0" * 1000)) + chunk(b"IEND", b""))


def _npy(make: Callable[[tuple[int, ...]], Any]) -> Mutator:
    """The depth map replaced by `make(its shape)`, saved as .npy (pickled when it holds objects)."""

    def replaced(data: bytes, rng: random.Random) -> bytes:
        import io

        import numpy as np

        shape = np.load(io.BytesIO(data)).shape
        out = io.BytesIO()
        np.save(out, make(shape), allow_pickle=True)
        return out.getvalue()

    return replaced


def _npy_huge_shape(data: bytes, rng: random.Random) -> bytes:
    import io

    import numpy as np

    shape = np.load(io.BytesIO(data)).shape
    return data.replace(repr(shape).encode(), b"(100000, 100000)", 1)


def _library_files() -> list[tuple[str, str, Mutator, int]]:
    """Mutations of one image or depth map of the library: (mutation, file, mutator, seeds)."""
    import numpy as np

    return [
        ("png-garbage", PNG, mutate.garbage(2048), 1), ("png-truncate", PNG, mutate.truncate(0.0, 1.0), 2),
        ("png-flip", PNG, _flip_body(3), 3), ("png-20000px", PNG, lambda data, rng: png_declaring(20000, 20000), 1),
        ("npy-complex", NPY, _npy(lambda shape: np.zeros(shape, np.complex64)), 1),
        ("npy-3d", NPY, _npy(lambda shape: np.zeros((*shape, 3), np.float32)), 1),
        ("npy-nan", NPY, _npy(lambda shape: np.full(shape, np.nan, np.float32)), 1),
        ("npy-object", NPY, _npy(lambda shape: np.full(shape, None, object)), 1),
        ("npy-truncate", NPY, mutate.truncate(0.0, 1.0), 2), ("npy-huge-shape", NPY, _npy_huge_shape, 1),
    ]


def _flip_body(count: int) -> Mutator:
    """`count` flips past the first tenth of the file, whatever its length."""
    return lambda data, rng: mutate.flip(len(data) // 10, count=count)(data, rng)


def _flip_header(count: int) -> Mutator:
    """`count` flips in the first tenth of the file (at least its first 16 bytes)."""
    return lambda data, rng: mutate.flip(0, max(16, len(data) // 10), count=count)(data, rng)


# ---------------------------------------------------------------- the cases


def bases(folder: Path) -> list[Base]:
    """A valid document of every family (the small design and the library written once under `folder`)."""
    from pipeline.bim.ifc import build_ifc, write_ifc
    from pipeline.library import DEFAULT_LIBRARY, load_library
    from tests.pipeline.bim.test_ifc import WALLS, _detections

    folder.mkdir(parents=True, exist_ok=True)
    design = folder / "design.ifc"
    write_ifc(design, build_ifc(WALLS, _detections(), load_library(), project_name="fuzz design"))
    library = folder / "library"
    shutil.copytree(DEFAULT_LIBRARY, library)
    found = [Base("ifc", "design.ifc", design.read_bytes())]
    if REAL_IFC.is_file():
        found.append(Base("ifcreal", "design.ifc", REAL_IFC.read_bytes()))
    return [*found, *(Base(family, f"{family}.json", json.dumps(make(), indent=1).encode())
                      for family, make in (("project", project_document), ("truth", truth_document),
                                           ("detections", detections_document))),
            Base("library", "library.json", (library / "library.json").read_bytes(), library)]


def cases(folder: Path) -> Iterator[DocumentCase]:
    """Every case, in a fixed order with fixed seeds: the same list on every machine."""
    for base in bases(folder):
        yield from (_ifc_cases(base) if base.format.startswith("ifc") else _json_cases(base))


def _ifc_cases(base: Base) -> Iterator[DocumentCase]:
    small = base.format == "ifc"
    seeds = 3 if small else 2
    yield _case(base, "valid", mutate.chain(), must_read=True)
    for mutation, mutator, repeat in (("truncate", mutate.truncate(0.0, 1.0), seeds),
                                      ("flip-header", _flip_header(3), seeds), ("flip-body", _flip_body(3), seeds + 2)):
        yield from (_case(base, mutation, mutator, seed) for seed in range(repeat))
    for mutation, mutator in IFC_EDITS.items():
        yield from (_case(base, mutation, mutator, seed)
                    for seed in range(2 if small and mutation in IFC_REPEATED else 1))
    yield _case(base, "empty", mutate.empty())
    yield DocumentCase(base.format, "folder", 0, _writer(base, mutate.empty(), 0, folder=True))
    yield _case(base, "wrong-extension", mutate.chain(), name="design.txt")
    three_quarters = mutate.truncate(0.75, 0.75)
    for suffix in ("stp", "step"):
        yield _case(base, f"truncated-{suffix}", three_quarters, name=f"design.{suffix}")


def _json_cases(base: Base) -> Iterator[DocumentCase]:
    yield _case(base, "valid", mutate.chain(), must_read=True)
    yield from (_case(base, "truncate", mutate.truncate(0.0, 1.0), seed) for seed in range(3))
    yield from (_case(base, "flip-header", _flip_header(3), seed) for seed in range(2))
    yield from (_case(base, "flip-body", _flip_body(3), seed) for seed in range(3))
    yield _case(base, "empty", mutate.empty())
    yield DocumentCase(base.format, "folder", 0, _writer(base, mutate.empty(), 0, folder=True))
    yield _case(base, "garbage", mutate.garbage(4096))
    yield _case(base, "nesting", nesting())
    yield _case(base, "bom", mutate.prepend(b"\xef\xbb\xbf"))
    yield from (_case(base, name, mutate.json_field(where, value)) for name, where, value in LIES[base.format])
    if base.format == "library":
        for mutation, target, mutator, seeds in _library_files():
            yield from (_case(base, mutation, mutator, seed, target=target) for seed in range(seeds))
        yield DocumentCase(base.format, "png-folder", 0, _writer(base, mutate.empty(), 0, target=PNG, folder=True))
    elif base.format != "project":  # a project is found by its folder: its file's name is fixed
        yield _case(base, "wrong-extension", mutate.chain(),
                    name="truth.txt" if base.format == "truth" else "detections.dat")


def _case(base: Base, mutation: str, mutator: Mutator, seed: int = 0, *, must_read: bool = False,
          **where: Any) -> DocumentCase:
    return DocumentCase(base.format, mutation, seed, _writer(base, mutator, seed, **where), must_read)


def _writer(base: Base, mutator: Mutator, seed: int, *, name: str | None = None, target: str | None = None,
            folder: bool = False) -> Callable[[Path], Path]:
    """Writes the document as `name` into a folder of its own (a copy of its siblings' folder, if any),
    mutated, or with its sibling `target` mutated; `folder` puts a directory in the mutated file's place."""

    def write(scratch: Path) -> Path:
        home = scratch / f"{base.format}-case"
        if base.tree is None:
            home.mkdir()
        else:
            shutil.copytree(base.tree, home)
        path = home / (name or base.name)
        changed = home / target if target else path
        data = changed.read_bytes() if target else base.data
        changed.unlink(missing_ok=True)
        if folder:
            changed.mkdir()
        else:
            changed.write_bytes(mutate.mutate(data, mutator, seed))
        return path

    return write


# ---------------------------------------------------------------- reading one case and judging it

def read_document(family: str, path: Path) -> tuple[str, Any]:
    """Read as the CLI does (run in the isolated child): ("read", what was read) or ("refused", the message).

    A contained native crash is raised on: a reader must validate before its native part can die.
    """
    from pipeline.contained import NativeCrash
    from pipeline.errors import AsisError

    try:
        return "read", _read(family, path)
    except NativeCrash:
        raise
    except AsisError as error:
        return "refused", str(error)


def _read(family: str, path: Path) -> str:
    from pipeline.evaluate import TruthFile
    from pipeline.library import load_library
    from pipeline.models import DetectionsFile, read_json_model
    from pipeline.project import open_project

    if family.startswith("ifc"):
        return _read_design(path)
    if family == "project":
        open_project(path.parent)
    elif family == "library":
        load_library(path.parent)
    elif family == "truth":
        read_json_model(path, TruthFile, "truth file")
    else:
        read_json_model(path, DetectionsFile, "detections file")
    return "valid"


def _read_design(path: Path) -> str:
    """The design's elements, or the first with a non-finite centre (a wrong read)."""
    import numpy as np

    from pipeline.bim.design import read_design

    design = read_design(path, _default_library())
    elements = [*design.walls, *design.components]
    for element in elements:
        if not np.isfinite(element.center).all():
            return f"non-finite centre: {element.global_id}"
    return f"{len(elements)} elements"


@cache
def _default_library() -> Any:
    """The shipped library, which every design is read against (loaded once, before the cases fork)."""
    from pipeline.library import load_library

    return load_library()


def run_case(case: DocumentCase, folder: Path) -> Verdict:
    """Write the case's file, read it in a forked child and judge how that ended."""
    path = case.make(folder)
    size_mb = sum(f.stat().st_size for f in path.parent.rglob("*") if f.is_file()) / 2**20
    return mutate.judged(lambda: read_document(case.format, path), size_mb, lambda ended: _judge(case, path, ended))


def _judge(case: DocumentCase, path: Path, ended: mutate.Ended) -> tuple[str, str]:
    if ended.kind == "raised":
        return "wrong", f"{ended.value}: {ended.message}"
    outcome, what = ended.value
    if outcome == "read":
        return ("wrong", f"accepted a {what}") if what.startswith("non-finite") else ("read", what)
    named = {path.name, path.parent.name}
    if "\n" in what or not any(name in what for name in named):
        return "wrong", f"message not one line naming {sorted(named)}: {what!r}"
    if case.must_read:
        return "wrong", f"refused a valid file: {what}"
    return "refused", what


def run_all(only: set[str] | None = None) -> Iterator[tuple[DocumentCase, Verdict]]:
    """Every case (or those of `only`), each in its own scratch folder, sharing one warm forkserver.

    Meant for a fresh process (`python -m tests.fuzz.documents`), as `scans.run_all`: a clean, single-threaded
    parent to fork from, with IfcOpenShell preloaded in a forkserver of its own.
    """
    # the readers' imports, once here instead of in every forked case
    import pipeline.evaluate
    import pipeline.project  # noqa: F401
    from pipeline import contained

    contained.preload("pipeline.bim.design", "ifcopenshell")
    _default_library()
    contained.run_contained(len, "", path=Path("warm-up"), reader="none")
    yield from mutate.run_cases(cases, run_case, only)


if __name__ == "__main__":
    import sys

    mutate.print_verdicts(run_all(set(sys.argv[1:]) or None))
