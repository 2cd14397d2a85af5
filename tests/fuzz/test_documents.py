"""Seeded corruptions of every structured input: IFC designs, project, library, truth and detections files.

Each case writes one mutated file (truncated, bytes flipped in header or body, a field that lies, NaN or
infinity, huge numbers and arrays, negative sizes, missing keys, self and dangling references, deep
nesting, empty, a folder instead of a file, a wrong extension) and reads it as asis does. It must give either
a correct read or exactly one `AsisError` whose message is one line naming the file; never another exception
and never a signal. IFC is read by `read_design`, which contains IfcOpenShell itself; library images are
decoded by OpenCV and Pillow, so library cases run in a `run_contained` child. A few cases go through the real
CLI and expect exit 2 with one `asis: ...` line on stderr. Case ids are FAMILY-MUTATION-SEED.

The real IFC file is read from ../shared/data in place; its mutations are written to pytest's temp folder.
"""

from __future__ import annotations

import json
import math
import re
import shutil
import subprocess
import sys
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from pipeline.bim.design import read_design
from pipeline.bim.ifc import build_ifc, write_ifc
from pipeline.contained import NativeCrash, run_contained
from pipeline.errors import AsisError
from pipeline.evaluate import TruthFile
from pipeline.library import DEFAULT_LIBRARY, load_library
from pipeline.models import DetectionsFile, ProjectFile, ScanRecord, read_json_model
from pipeline.project import open_project
from tests.conftest import SHARED_DATA
from tests.pipeline.bim.test_ifc import WALLS, _detections

ROOT = Path(__file__).resolve().parents[2]
REAL_IFC = SHARED_DATA / "ifc" / "IfcOpenHouse_IFC4.ifc"
OUTCOMES: Counter[tuple[str, str]] = Counter()
DELETE = object()

# ---------------------------------------------------------------- small seeded mutations (bytes and text)


def truncate(data: bytes, rng: np.random.Generator) -> bytes:
    return data[: int(rng.integers(1, max(2, len(data) - 1)))]


def flip(data: bytes, rng: np.random.Generator, start: int, stop: int, count: int = 3) -> bytes:
    """`count` bytes in [start, stop) each with one bit flipped."""
    out = bytearray(data)
    for position in rng.integers(start, max(start + 1, stop), count):
        out[position] ^= 1 << int(rng.integers(0, 8))
    return bytes(out)


def flip_header(data: bytes, rng: np.random.Generator) -> bytes:
    return flip(data, rng, 0, max(16, len(data) // 10))


def flip_body(data: bytes, rng: np.random.Generator) -> bytes:
    return flip(data, rng, len(data) // 10, len(data))


def nested(depth: int = 100_000) -> bytes:
    return b"[" * depth + b"]" * depth


# ---------------------------------------------------------------- IFC text edits

_ENTITY = re.compile(r"^#(\d+)=(IFC\w+)\((.*)\);$", re.MULTILINE)
_REFERENCE = re.compile(r"#(\d+)")
_PLACEMENT = re.compile(r"^#(\d+)=IFCLOCALPLACEMENT\((\$|#\d+),(#\d+)\);$", re.MULTILINE)


def _entities_with_references(text: str) -> list[re.Match[str]]:
    return [m for m in _ENTITY.finditer(text) if _REFERENCE.search(m.group(3))]


def _replace_line(text: str, match: re.Match[str], line: str) -> str:
    return text[: match.start()] + line + text[match.end():]


def _placement(text: str, rng: np.random.Generator) -> re.Match[str]:
    found = list(_PLACEMENT.finditer(text))
    return found[int(rng.integers(0, len(found)))]


def ifc_self_placement(text: str, rng: np.random.Generator) -> str:
    m = _placement(text, rng)
    return _replace_line(text, m, f"#{m.group(1)}=IFCLOCALPLACEMENT(#{m.group(1)},{m.group(3)});")


def ifc_placement_loop(text: str, rng: np.random.Generator) -> str:
    first = _placement(text, rng)
    second = next(m for m in _PLACEMENT.finditer(text) if m.group(1) != first.group(1))
    text = _replace_line(text, first, f"#{first.group(1)}=IFCLOCALPLACEMENT(#{second.group(1)},{first.group(3)});")
    second = next(m for m in _PLACEMENT.finditer(text) if m.group(1) == second.group(1))
    return _replace_line(text, second, f"#{second.group(1)}=IFCLOCALPLACEMENT(#{first.group(1)},{second.group(3)});")


def ifc_dangling_placement(text: str, rng: np.random.Generator) -> str:
    m = _placement(text, rng)
    return _replace_line(text, m, f"#{m.group(1)}=IFCLOCALPLACEMENT({m.group(2)},#987654321);")


def ifc_positionless(text: str, rng: np.random.Generator) -> str:
    m = _placement(text, rng)
    return _replace_line(text, m, f"#{m.group(1)}=IFCLOCALPLACEMENT({m.group(2)},$);")


def ifc_string_for_reference(text: str, rng: np.random.Generator) -> str:
    m = _placement(text, rng)
    return _replace_line(text, m, f"#{m.group(1)}=IFCLOCALPLACEMENT({m.group(2)},'oops');")


def ifc_random_self_reference(text: str, rng: np.random.Generator) -> str:
    candidates = _entities_with_references(text)
    m = candidates[int(rng.integers(0, len(candidates)))]
    arguments = _REFERENCE.sub(f"#{m.group(1)}", m.group(3), count=1)
    return _replace_line(text, m, f"#{m.group(1)}={m.group(2)}({arguments});")


def ifc_random_dangling(text: str, rng: np.random.Generator) -> str:
    candidates = _entities_with_references(text)
    m = candidates[int(rng.integers(0, len(candidates)))]
    arguments = _REFERENCE.sub("#987654321", m.group(3), count=1)
    return _replace_line(text, m, f"#{m.group(1)}={m.group(2)}({arguments});")


def ifc_huge_coordinates(text: str, rng: np.random.Generator) -> str:
    points = [m for m in _ENTITY.finditer(text) if m.group(2) == "IFCCARTESIANPOINT"]
    m = points[int(rng.integers(0, len(points)))]
    return _replace_line(text, m, f"#{m.group(1)}=IFCCARTESIANPOINT((1.E308,-1.E308,1.E308));")


def ifc_deep_nesting(text: str, rng: np.random.Generator) -> str:
    depth = int(rng.integers(20_000, 60_000))
    line = f"#987654320=IFCPROPERTYSINGLEVALUE('x',$,{'(' * depth}{')' * depth},$);\n"
    return text.replace("ENDSEC;\nEND-ISO", line + "ENDSEC;\nEND-ISO", 1) if "ENDSEC;\nEND-ISO" in text else (
        text.replace("ENDSEC;", line + "ENDSEC;", 2))


def ifc_no_end(text: str, rng: np.random.Generator) -> str:
    return text.replace("END-ISO-10303-21;", "")


def ifc_no_header(text: str, rng: np.random.Generator) -> str:
    return text.split("\n", 1)[1]


def ifc_unknown_schema(text: str, rng: np.random.Generator) -> str:
    return re.sub(r"FILE_SCHEMA\(\('[^']*'\)\)", "FILE_SCHEMA(('IFC9'))", text)


TEXT_EDITS: dict[str, Callable[[str, np.random.Generator], str]] = {
    "self-placement": ifc_self_placement, "placement-loop": ifc_placement_loop,
    "dangling-placement": ifc_dangling_placement, "positionless": ifc_positionless,
    "string-for-reference": ifc_string_for_reference, "self-reference": ifc_random_self_reference,
    "dangling": ifc_random_dangling, "huge-coordinates": ifc_huge_coordinates, "deep-nesting": ifc_deep_nesting,
    "no-end": ifc_no_end, "no-header": ifc_no_header, "unknown-schema": ifc_unknown_schema,
}
BYTE_EDITS: dict[str, Callable[[bytes, np.random.Generator], bytes]] = {
    "truncate": truncate, "flip-header": flip_header, "flip-body": flip_body,
}

# ---------------------------------------------------------------- JSON documents and their lies


def project_document() -> dict:
    scan = ScanRecord(name="a.ply", path="a.ply", points=10, has_colour=True, source_size=100, source_mtime_ns=1)
    return ProjectFile(name="fuzz", offset=(1000.0, 2000.0, 0.0), scans=[scan]).model_dump(mode="json")


def truth_document() -> dict:
    return {"objects": [{"id": "t1", "type": "socket_1gang", "center": [1.0, 0.0, 0.3], "wall": "W1",
                         "size": [0.08, 0.08, 0.02]},
                        {"id": "t2", "type": "exit_sign", "center": [0.0, 2.0, 2.2]}]}


def detections_document() -> dict:
    return DetectionsFile(walls=WALLS, detections=_detections()).model_dump(mode="json")


NAN, INF = math.nan, math.inf
LIES: dict[str, list[tuple[str, tuple, object]]] = {
    "project": [
        ("pixel-zero", ("ortho", "pixel_size_m"), 0), ("pixel-negative", ("ortho", "pixel_size_m"), -0.005),
        ("pixel-nan", ("ortho", "pixel_size_m"), NAN), ("pixel-inf", ("ortho", "pixel_size_m"), INF),
        ("pixel-huge", ("ortho", "pixel_size_m"), 1e308), ("pixel-string", ("ortho", "pixel_size_m"), "5mm"),
        ("samples-negative", ("walls", "sample_points"), -5), ("iterations-huge", ("walls", "ransac_iterations"),
                                                               10**30),
        ("name-missing", ("name",), DELETE), ("points-missing", ("scans", 0, "points"), DELETE),
        ("scans-dict", ("scans",), {"a": 1}), ("offset-huge-array", ("offset",), [0.0] * 1_000_000),
        ("offset-nan", ("offset", 1), NAN), ("unknown-key", ("colour",), "red"), ("schema-7", ("schema_version",), 7),
        ("points-negative", ("scans", 0, "points"), -1), ("root-null", (), None),
    ],
    "truth": [
        ("center-nan", ("objects", 0, "center", 0), NAN), ("center-short", ("objects", 0, "center"), [1.0, 2.0]),
        ("center-huge-array", ("objects", 0, "center"), [0.0] * 1_000_000), ("id-missing", ("objects", 1, "id"),
                                                                              DELETE),
        ("objects-dict", ("objects",), {"id": "t1"}), ("size-negative", ("objects", 0, "size", 0), -0.08),
        ("type-number", ("objects", 0, "type"), 7), ("center-inf", ("objects", 1, "center", 2), INF),
        ("root-list", (), []),
    ],
    "detections": [
        ("wall-without-id", ("walls", 0, "id"), DELETE), ("wall-width-negative", ("walls", 1, "width"), -4.0),
        ("wall-origin-nan", ("walls", 0, "origin", 0), NAN), ("wall-u-short", ("walls", 0, "u"), [1.0]),
        ("status-bogus", ("detections", 0, "status"), "maybe"), ("center-inf", ("detections", 2, "center", 1), INF),
        ("detections-missing", ("detections",), DELETE), ("width-negative", ("detections", 1, "width"), -0.1),
        ("score-string", ("detections", 3, "score"), "high"), ("walls-huge", ("walls",), [WALLS[0]] * 30_000),
        ("center-huge-number", ("detections", 0, "center", 0), 1e308), ("wall-not-dict", ("walls", 1), "W2"),
    ],
    "library": [
        ("size-zero", ("objects", 0, "size_mm", 0), 0), ("size-nan", ("objects", 1, "size_mm", 1), NAN),
        ("size-huge", ("objects", 2, "size_mm", 0), 1e308), ("mm-per-px-zero", ("objects", 3, "mm_per_px"), 0),
        ("name-missing", ("objects", 4, "name"), DELETE), ("colour-outside", ("objects", 7, "colour"),
                                                           "../../etc/passwd"),
        ("depth-missing-file", ("objects", 0, "depth"), "absent.npy"), ("objects-empty", ("objects",), []),
        ("templates-none", ("objects", 8, "colour"), None), ("colour-number", ("objects", 9, "colour"), 12),
    ],
}


def lie(document: dict, where: tuple, value: object) -> object:
    if not where:
        return value
    *parents, last = where
    node = document
    for step in parents:
        node = node[step]
    if value is DELETE:
        del node[last]
    else:
        node[last] = value
    return document


# ---------------------------------------------------------------- cases


@dataclass(frozen=True)
class Case:
    family: str
    mutation: str
    seed: int

    @property
    def id(self) -> str:
        return f"{self.family}-{self.mutation}-{self.seed}"


def _cases() -> list[Case]:
    cases = []
    for family, seeds in (("ifc", 3), ("ifcreal", 2)):
        for mutation in BYTE_EDITS:
            cases += [Case(family, mutation, seed) for seed in range(seeds + (2 if mutation == "flip-body" else 0))]
        for mutation in TEXT_EDITS:
            repeat = 2 if family == "ifc" and mutation in ("self-reference", "dangling", "huge-coordinates") else 1
            cases += [Case(family, mutation, seed) for seed in range(repeat)]
        cases += [Case(family, mutation, 0) for mutation in ("empty", "folder", "wrong-extension",
                                                             "truncated-stp", "truncated-step")]
    for family in ("project", "truth", "detections", "library"):
        cases += [Case(family, "truncate", seed) for seed in range(3)]
        cases += [Case(family, "flip-header", seed) for seed in range(2)]
        cases += [Case(family, "flip-body", seed) for seed in range(3)]
        cases += [Case(family, mutation, 0) for mutation in ("empty", "folder", "garbage", "nesting", "bom")]
        cases += [Case(family, name, 0) for name, _, _ in LIES[family]]
    cases += [Case("library", mutation, seed) for mutation, seeds in (
        ("png-garbage", 1), ("png-truncate", 2), ("png-flip", 3), ("png-20000px", 1), ("png-folder", 1),
        ("npy-complex", 1), ("npy-3d", 1), ("npy-nan", 1), ("npy-object", 1), ("npy-truncate", 2),
        ("npy-huge-shape", 1)) for seed in range(seeds)]
    cases += [Case("truth", "wrong-extension", 0), Case("detections", "wrong-extension", 0)]
    return cases


CASES = _cases()

# ---------------------------------------------------------------- writing one mutated input


@pytest.fixture(scope="module")
def small_ifc(tmp_path_factory: pytest.TempPathFactory) -> bytes:
    path = tmp_path_factory.mktemp("design") / "design.ifc"
    write_ifc(path, build_ifc(WALLS, _detections(), load_library(), project_name="fuzz design"))
    return path.read_bytes()


def _ifc_input(case: Case, source: bytes, folder: Path) -> Path:
    rng = np.random.default_rng(case.seed)
    path = folder / "design.ifc"
    if case.mutation in BYTE_EDITS:
        path.write_bytes(BYTE_EDITS[case.mutation](source, rng))
    elif case.mutation in TEXT_EDITS:
        path.write_text(TEXT_EDITS[case.mutation](source.decode(), rng))
    elif case.mutation == "empty":
        path.write_bytes(b"")
    elif case.mutation == "folder":
        path.mkdir()
    elif case.mutation == "wrong-extension":
        path = folder / "design.txt"
        path.write_bytes(source)
    else:  # a truncated file under the other STEP suffixes
        path = folder / f"design.{case.mutation.removeprefix('truncated-')}"
        path.write_bytes(source[: len(source) * 3 // 4])
    return path


_DOCUMENTS = {"project": ("project.json", project_document), "truth": ("truth.json", truth_document),
              "detections": ("detections.json", detections_document), "library": ("library.json", None)}


def _document_input(case: Case, folder: Path) -> Path:
    """The mutated document (and for a library, its folder of images) under `folder`; returns the file."""
    name, make = _DOCUMENTS[case.family]
    if case.family == "library":
        shutil.copytree(DEFAULT_LIBRARY, folder, dirs_exist_ok=True)
        document = json.loads((folder / name).read_text())
    else:
        document = make()
    path = folder / ("truth.txt" if case.mutation == "wrong-extension" and case.family == "truth" else
                     "detections.dat" if case.mutation == "wrong-extension" else name)
    data = json.dumps(document, indent=1).encode()
    rng = np.random.default_rng(case.seed)
    lies = {lie_name: (where, value) for lie_name, where, value in LIES[case.family]}
    if case.mutation in BYTE_EDITS:
        data = BYTE_EDITS[case.mutation](data, rng)
    elif case.mutation == "empty":
        data = b""
    elif case.mutation == "garbage":
        data = rng.integers(0, 256, 4096, dtype=np.uint8).tobytes()
    elif case.mutation == "nesting":
        data = b'{"objects": ' + nested() + b"}"
    elif case.mutation == "bom":
        data = b"\xef\xbb\xbf" + data
    elif case.mutation in lies:
        data = json.dumps(lie(document, *lies[case.mutation])).encode()
    elif case.mutation.startswith(("png-", "npy-")):
        _library_file_lie(case, folder, rng)
    path.unlink(missing_ok=True)
    if case.mutation == "folder":
        path.mkdir()
    else:
        path.write_bytes(data)
    return path


def _library_file_lie(case: Case, folder: Path, rng: np.random.Generator) -> None:
    png, npy = folder / "exit_sign_colour.png", folder / "socket_1gang_depth.npy"
    shape = np.load(npy).shape
    kind = case.mutation
    if kind == "png-garbage":
        png.write_bytes(rng.integers(0, 256, 2048, dtype=np.uint8).tobytes())
    elif kind == "png-truncate":
        png.write_bytes(truncate(png.read_bytes(), rng))
    elif kind == "png-flip":
        png.write_bytes(flip_body(png.read_bytes(), rng))
    elif kind == "png-20000px":
        png.write_bytes(png_declaring(20000, 20000))
    elif kind == "png-folder":
        png.unlink()
        png.mkdir()
    elif kind == "npy-complex":
        np.save(npy, np.zeros(shape, np.complex64))
    elif kind == "npy-3d":
        np.save(npy, np.zeros((*shape, 3), np.float32))
    elif kind == "npy-nan":
        np.save(npy, np.full(shape, np.nan, np.float32))
    elif kind == "npy-object":
        np.save(npy, np.full(shape, None, object), allow_pickle=True)
    elif kind == "npy-truncate":
        npy.write_bytes(truncate(npy.read_bytes(), rng))
    elif kind == "npy-huge-shape":
        header = npy.read_bytes()
        npy.write_bytes(header.replace(repr(shape).encode(), b"(100000, 100000)", 1))


def png_declaring(width: int, height: int) -> bytes:
    import struct
    import zlib

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(b"\0" * 1000)) + chunk(b"IEND", b""))


# ---------------------------------------------------------------- reading it as asis does


def _read_document(family: str, path: Path) -> str:
    """Read as the CLI does; returns "read" or raises (AsisError expected)."""
    if family == "project":
        open_project(path.parent)
    elif family == "library":
        load_library(path.parent)
    elif family == "truth":
        read_json_model(path, TruthFile, "truth file")
    else:
        read_json_model(path, DetectionsFile, "detections file")
    return "read"


def _read_design_checked(path: Path) -> str:
    design = read_design(path, load_library())
    for element in [*design.walls, *design.components]:
        assert np.isfinite(element.center).all(), f"{element.global_id}: a non-finite centre was accepted"
    return "read"


@pytest.fixture(scope="module", autouse=True)
def _table() -> None:
    yield
    families = sorted({family for family, _ in OUTCOMES})
    rows = [f"{family:12s} " + "  ".join(f"{outcome} {OUTCOMES[family, outcome]:3d}"
                                         for outcome in ("read", "refused")) for family in families]
    print("\nfuzz outcomes (documents):\n" + "\n".join(rows))


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_document_mutation(case: Case, tmp_path: Path, small_ifc: bytes) -> None:
    folder = tmp_path / "in"
    folder.mkdir()
    try:
        if case.family.startswith("ifc"):
            if case.family == "ifcreal" and not REAL_IFC.is_file():
                pytest.skip(f"{REAL_IFC} not found")
            source = REAL_IFC.read_bytes() if case.family == "ifcreal" else small_ifc
            path = _ifc_input(case, source, folder)
            outcome = _read_design_checked(path)
        else:
            path = _document_input(case, folder)
            if case.family == "library":  # OpenCV and Pillow decode the images: a crash must stay contained
                run_contained(load_library, path.parent, path=path, reader="library readers")
                outcome = "read"
            else:
                outcome = _read_document(case.family, path)
    except NativeCrash as crash:
        pytest.fail(f"a native reader crashed (contained, but not validated first): {crash}")
    except AsisError as error:
        message = str(error)
        assert "\n" not in message, message
        named = {path.name, path.parent.name} if case.family in ("project", "library") else {path.name}
        assert any(name in message for name in named), f"{message!r} names none of {named}"
        outcome = "refused"
    OUTCOMES[case.family, outcome] += 1


def test_every_family_has_refusals_and_reads() -> None:
    """The suite exercises both answers (a suite where everything is refused could hide a reader that refuses
    valid files). Runs after the cases in file order."""
    if sum(OUTCOMES.values()) < len(CASES):
        pytest.skip("run with all the cases")
    for family in ("ifc", "project", "truth", "detections", "library"):
        assert OUTCOMES[family, "refused"] > 0 and OUTCOMES[family, "read"] > 0, (family, dict(OUTCOMES))


# ---------------------------------------------------------------- through the real command line

CLI_CASES = ["check-self-placement", "check-truncated-stp", "info-garbage-project", "info-pixel-zero",
             "evaluate-truth-nan", "library-show-20000px", "library-show-truncated-png", "library-add-image-../x"]


@pytest.mark.parametrize("name", CLI_CASES)
def test_cli_refuses_with_exit_2_and_one_line(name: str, tmp_path: Path, small_ifc: bytes) -> None:
    detections = tmp_path / "detections.json"
    detections.write_text(json.dumps(detections_document()))
    rng = np.random.default_rng(0)
    if name.startswith("check"):
        if name == "check-self-placement":
            design = tmp_path / "design.ifc"
            design.write_text(ifc_self_placement(small_ifc.decode(), rng))
        else:
            design = tmp_path / "design.stp"
            design.write_bytes(small_ifc[: len(small_ifc) // 2])
        arguments = ["check", "--detections", str(detections), "--design", str(design),
                     "--out", str(tmp_path / "report.json")]
        named = design.name
    elif name.startswith("info"):
        project = tmp_path / "project"
        project.mkdir()
        document = project_document() | ({"ortho": {"pixel_size_m": 0}} if name == "info-pixel-zero" else {})
        data = rng.integers(0, 256, 512, dtype=np.uint8).tobytes() if "garbage" in name else json.dumps(document)
        (project / "project.json").write_bytes(data if isinstance(data, bytes) else data.encode())
        arguments, named = ["info", str(project)], "project.json"
    elif name == "evaluate-truth-nan":
        truth = tmp_path / "truth.json"
        truth.write_text(json.dumps(lie(truth_document(), ("objects", 0, "center", 1), NAN)))
        arguments, named = ["evaluate", str(detections), "--truth", str(truth)], "truth.json"
    elif name == "library-add-image-../x":
        arguments = ["library", "add-image", "../x", str(DEFAULT_LIBRARY / "exit_sign_colour.png"), "--size-mm",
                     "100", "100", "--library", str(tmp_path / "library")]
        named = "../x"
    else:
        library = tmp_path / "library"
        shutil.copytree(DEFAULT_LIBRARY, library)
        png = library / "exit_sign_colour.png"
        png.write_bytes(png_declaring(20000, 20000) if "20000" in name else png.read_bytes()[:600])
        arguments, named = ["library", "show", str(library)], "exit_sign_colour.png"
    done = subprocess.run([sys.executable, "-m", "app.cli", *arguments], cwd=ROOT, capture_output=True, text=True,
                          timeout=120, check=False)
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2, done.stderr
    assert len(lines) == 1 and lines[0].startswith("asis: ") and named in lines[0], lines
    assert not (tmp_path / "report.json").exists() and not (tmp_path / "x_colour.png").exists()
