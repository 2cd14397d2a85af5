"""The scan fuzz cases: a small valid file of every scan format and its seeded mutations.

Shared by `test_scans.py` (which asserts each outcome) and `benchmarks/fuzz.py` (which tabulates them). Every
case knows the number of points really stored, so a read that succeeds can be checked for exactly that count.
"""

from __future__ import annotations

import os
import random
import struct
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import numpy as np

from tests.fuzz import mutate
from tests.fuzz.mutate import Mutator, Verdict

POINTS = 2000
"""Points of every base file: small enough for hundreds of cases, over the 1,024 of an E57 data page."""

FIRST_POINT = (0.5, 1.5, 2.5)
"""Exact in every text writer, so text mutations can find the first point's line."""


@dataclass(frozen=True)
class ScanCase(mutate.FuzzCase):
    """One mutated scan file, and the points it really stores."""

    dropped: int = 0
    """Points the mutation made non-finite, which a read must drop and count."""


@dataclass(frozen=True)
class Base:
    """A valid file of one format and where its parts are, for mutations that aim."""

    format: str
    suffix: str
    data: bytes
    header_end: int
    """Offset of the first byte of point data."""
    count_lies: dict[str, Mutator]
    """Header count lies, by class name; empty where the format has no count (XYZ)."""
    nonfinite: Mutator
    """Makes `NONFINITE` points NaN or infinite, keeping the file valid."""
    special: dict[str, Mutator]
    """Format-specific mutations from the issue (renamed PCD field, LAS VLR count, ...)."""
    seeded: dict[str, Mutator] = field(default_factory=dict)
    """Format-specific mutations worth several seeds (flips where a native library is fragile)."""


NONFINITE = 3
SEEDS = 4
"""Seeds of every seeded mutation."""


def _cloud() -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(7)
    xyz = rng.uniform(0, 3, (POINTS, 3)).round(3)
    xyz[0] = FIRST_POINT
    return xyz, rng.integers(0, 256, (POINTS, 3)).astype(np.uint8)


def _lies(text: Callable[[int], Mutator]) -> dict[str, Mutator]:
    return {
        "count-smaller": text(POINTS - 1),
        "count-larger": text(POINTS + 1),
        "count-2^31": text(2**31),
        "count-2^63": text(2**63),
        "count-negative": text(-5),
        "count-10^12": text(10**12),
    }


def _text_count(template: bytes) -> Callable[[int], Mutator]:
    return lambda n: mutate.replace(template % POINTS, template % n)


def _ply(folder: Path, text: bool) -> Base:
    from pipeline.io.ply import write_ply

    xyz, rgb = _cloud()
    path = folder / ("ascii.ply" if text else "binary.ply")
    write_ply(path, xyz.astype(np.float32), rgb, text=text)
    data = path.read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    nonfinite = _ascii_nonfinite(end) if text else _binary_nonfinite(end, 15, "<f")
    return Base(
        "ply-ascii" if text else "ply-binary", ".ply", data, end,
        _lies(_text_count(b"element vertex %d")), nonfinite,
        {"property-renamed": mutate.replace(b"property float z", b"property float q")},
    )


def _ascii_nonfinite(end: int) -> Mutator:
    """Rewrite the first coordinate of the first `NONFINITE` data lines as nan / inf / -inf."""

    def mutated(data: bytes, rng: random.Random) -> bytes:
        rows = data[end:].split(b"\n")
        for k, word in zip(range(NONFINITE), (b"nan", b"inf", b"-inf"), strict=True):
            rows[k] = b" ".join([word, *rows[k].split(b" ")[1:]])
        return data[:end] + b"\n".join(rows)

    return mutated


def _binary_nonfinite(end: int, record: int, fmt: str) -> Mutator:
    values = (float("nan"), float("inf"), float("-inf"))
    return mutate.chain(*(mutate.splice(end + k * record, struct.pack(fmt, v)) for k, v in enumerate(values)))


def _pcd(folder: Path, kind: str) -> Base:
    import open3d as o3d

    xyz, rgb = _cloud()
    cloud = o3d.t.geometry.PointCloud(o3d.core.Tensor(xyz.astype(np.float32)))
    cloud.point.normals = o3d.core.Tensor(np.tile([[0.0, 0.0, 1.0]], (POINTS, 1)).astype(np.float32))
    cloud.point.colors = o3d.core.Tensor(rgb.astype(np.float32) / 255)
    path = folder / f"{kind}.pcd"
    o3d.t.io.write_point_cloud(str(path), cloud, write_ascii=kind == "ascii",
                               compressed=kind == "binary_compressed")
    data = path.read_bytes()
    end = data.index(b"\n", data.index(b"\nDATA ") + 1) + 1
    nonfinite = {"ascii": _ascii_nonfinite(end), "binary": _binary_nonfinite(end, 28, "<f")}.get(kind, _valid)
    lies = {name: mutate.chain(_text_count(b"POINTS %d")(n), _text_count(b"WIDTH %d")(n))
            for name, n in (("count-smaller", POINTS - 1), ("count-larger", POINTS + 1), ("count-2^31", 2**31),
                            ("count-2^63", 2**63), ("count-negative", -5), ("count-10^12", 10**12))}
    lies["count-points-only"] = _text_count(b"POINTS %d")(POINTS + 7)
    special = {
        "field-renamed": mutate.replace(b"normal_z", b"normal_q"),
        "data-zip": mutate.replace(b"DATA " + kind.encode(), b"DATA zip"),
        "size-missing": mutate.replace(b"SIZE 4 4 4 4 4 4 4\n", b""),
        "size-short": mutate.replace(b"SIZE 4 4 4 4 4 4 4", b"SIZE 4 4 4 4 4 4"),
        "size-bad": mutate.replace(b"SIZE 4 4 4", b"SIZE 4 x 4"),
        "type-bad": mutate.replace(b"TYPE F F F", b"TYPE F Q F"),
    }
    if kind == "binary_compressed":
        special["compressed-size-lie"] = mutate.pack(end, "<I", 10**9)
        special["uncompressed-size-lie"] = mutate.pack(end + 4, "<I", 12345)
    return Base(f"pcd-{kind.replace('_', '-')}", ".pcd", data, end, lies, nonfinite, special)


def _las(folder: Path, compressed: bool) -> Base:
    import laspy

    xyz, rgb = _cloud()
    header = laspy.LasHeader(point_format=3, version="1.2")
    header.scales, header.offsets = [0.001] * 3, [0.0] * 3
    las = laspy.LasData(header)
    las.x, las.y, las.z = xyz.T
    las.red, las.green, las.blue = (rgb.astype(np.uint16) * 257).T
    las.return_number[:], las.number_of_returns[:] = 1, 1  # as a scanner writes: the header counts returns
    path = folder / ("points.laz" if compressed else "points.las")
    las.write(str(path))
    data = path.read_bytes()
    end = struct.unpack_from("<I", data, 96)[0]

    def count(n: int) -> Mutator:
        return mutate.pack(107, "<I", n & 0xFFFFFFFF) if n >= 0 else mutate.pack(107, "<i", n)

    lies = _lies(count)
    lies["count-2^63"] = lies["count-2^31"]  # LAS 1.2 counts are 32 bit; the 2^63 lie is 1.4's below
    special = {
        "vlr-count-2^31": mutate.pack(100, "<I", 2**31),
        "version-9": mutate.pack(25, "<B", 9),
        "point-offset-lie": mutate.pack(96, "<I", len(data) * 4),
        "record-length-lie": mutate.pack(105, "<H", 1),
        # a count one short with no per-return counts to betray it: only the data can
        "count-smaller-unreturned": mutate.chain(mutate.splice(111, bytes(20)), count(POINTS - 1)),
    }
    # where lazrs aborts (SIGABRT): the offset to the chunk table, and the table itself
    seeded = {"flip-chunk-offset": mutate.flip(end, end + 8), "flip-chunk-table": mutate.flip(-24)}
    # LAS coordinates are scaled integers: always finite
    return Base("laz" if compressed else "las", path.suffix, data, end, lies, _valid, special,
                seeded if compressed else {})


def _valid(data: bytes, rng: random.Random) -> bytes:
    """No change: the case must read every point."""
    return data


def _e57(folder: Path) -> Base:
    from pipeline.io.e57 import write_e57

    xyz, rgb = _cloud()
    path = folder / "scan.e57"
    write_e57(path, [(xyz, rgb, None)])
    data = path.read_bytes()

    def count(n: int) -> Mutator:
        return lambda data, rng: _e57_edit_xml(data, b'recordCount="%d"' % POINTS, b'recordCount="%d"' % n)

    seeded = {  # flips with the page checksums redone, so libE57 parses what they broke
        "flip-xml-crc": lambda data, rng: _e57_flip(data, rng, xml=True),
        "flip-body-crc": lambda data, rng: _e57_flip(data, rng, xml=False),
    }
    return Base("e57", ".e57", data, 48, _lies(count), _valid, {}, seeded)


def _e57_pages(data: bytes) -> tuple[bytearray, int, int]:
    """The logical bytes (CRCs stripped) and the logical offset and length of the XML section."""
    _, _, _, _, xml_physical, xml_length, page = struct.unpack_from("<8sIIQQQQ", data)
    logical = bytearray(b"".join(data[at : at + page - 4] for at in range(0, len(data), page)))
    return logical, (xml_physical // page) * (page - 4) + xml_physical % page, xml_length


def _e57_physical(logical: bytearray, page: int = 1024) -> bytes:
    pages = (bytes(logical[at : at + page - 4]) for at in range(0, len(logical), page - 4))
    return b"".join(chunk + struct.pack(">I", _crc32c(chunk)) for chunk in pages)


def _e57_edit_xml(data: bytes, old: bytes, new: bytes) -> bytes:
    """Replace text in the XML section, keeping its length (indentation absorbs the difference), CRCs redone."""
    logical, start, length = _e57_pages(data)
    xml = bytes(logical[start : start + length])
    xml = xml.replace(old, new, 1)
    grow = len(new) - len(old)
    for _ in range(max(0, grow)):  # one space less in each of the first indentations
        at = xml.index(b"\n  ", xml.index(new))
        xml = xml[: at + 1] + xml[at + 2 :]
    if grow < 0:
        xml = xml.replace(b"\n  ", b"\n" + b" " * (2 - grow), 1)
    assert len(xml) == length
    logical[start : start + length] = xml
    return _e57_physical(logical)


def _e57_flip(data: bytes, rng: random.Random, *, xml: bool) -> bytes:
    logical, start, length = _e57_pages(data)
    low, high = (start, start + length) if xml else (48, start)
    logical[rng.randrange(low, high)] ^= rng.randrange(1, 256)
    return _e57_physical(logical)


@cache
def _crc_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = (crc >> 1) ^ 0x82F63B78 if crc & 1 else crc >> 1
        table.append(crc)
    return tuple(table)


def _crc32c(chunk: bytes) -> int:
    table, crc = _crc_table(), 0xFFFFFFFF
    for byte in chunk:
        crc = table[(crc ^ byte) & 0xFF] ^ (crc >> 8)
    return crc ^ 0xFFFFFFFF


def _text(folder: Path, pts: bool) -> Base:
    xyz, rgb = _cloud()
    lines = [f"{x:g} {y:g} {z:g}" + (" 0.5" if pts else "") + f" {r} {g} {b}"
             for (x, y, z), (r, g, b) in zip(xyz, rgb, strict=True)]
    head = f"{POINTS}\n" if pts else ""
    data = (head + "\n".join(lines) + "\n").encode()
    end = len(head)
    lies = _lies(lambda n: mutate.replace(b"%d\n" % POINTS, b"%d\n" % n)) if pts else {}
    return Base("pts" if pts else "xyz", ".pts" if pts else ".xyz", data, end, lies,
                _ascii_nonfinite(end), {})


def bases(folder: Path) -> list[Base]:
    """A valid base file of every format (written once under `folder`)."""
    folder.mkdir(parents=True, exist_ok=True)
    return [
        _ply(folder, text=False), _ply(folder, text=True),
        _pcd(folder, "ascii"), _pcd(folder, "binary"), _pcd(folder, "binary_compressed"),
        _las(folder, compressed=False), _las(folder, compressed=True), _e57(folder),
        _text(folder, pts=False), _text(folder, pts=True),
    ]


_WRONG_SUFFIX = {".ply": ".las", ".pcd": ".ply", ".las": ".e57", ".laz": ".pcd", ".e57": ".xyz",
                 ".xyz": ".ply", ".pts": ".laz"}


def cases(folder: Path) -> Iterator[ScanCase]:
    """Every case, in a fixed order with fixed seeds: the same list on every machine."""
    for base in bases(folder):
        yield from _cases(base)


def _cases(base: Base) -> Iterator[ScanCase]:
    def case(mutation: str, mutator: Mutator, seed: int = 0, **options) -> ScanCase:
        return ScanCase(base.format, mutation, seed, _writer(base, mutator, seed), **options)

    yield case("valid", _valid, must_read=True)
    yield case("nonfinite", base.nonfinite, must_read=True, dropped=0 if base.nonfinite is _valid
               else NONFINITE)
    size, end = len(base.data), base.header_end
    for seed in range(SEEDS):
        if end > 8:
            yield case("truncate-header", mutate.truncate(0.0, end / size), seed)
        yield case("truncate-body", mutate.truncate(end / size, 1.0), seed)
        if end > 8:
            yield case("flip-header", mutate.flip(0, end), seed)
        yield case("flip-body", mutate.flip(end), seed)
    yield case("flip-body-x4", mutate.flip(end, count=4), 0)
    for name, mutator in {**base.count_lies, **base.special}.items():
        yield case(name, mutator)
    for name, mutator in base.seeded.items():
        for seed in range(SEEDS):
            yield case(name, mutator, seed)
    yield case("empty", mutate.empty())
    yield ScanCase(base.format, "wrong-extension", 0, _renamed(base, _WRONG_SUFFIX[base.suffix]))
    yield ScanCase(base.format, "directory", 0, _directory(base))
    yield ScanCase(base.format, "odd-name", 0, _renamed(base, base.suffix, "scän 東 'x'"), must_read=True)
    yield ScanCase(base.format, "non-utf8-name", 0, _renamed(base, base.suffix, os.fsdecode(b"scan\xff\xfe")),
                   must_read=True)


def _writer(base: Base, mutator: Mutator, seed: int) -> Callable[[Path], Path]:
    def write(folder: Path) -> Path:
        path = folder / f"case{base.suffix}"
        path.write_bytes(mutate.mutate(base.data, mutator, seed))
        return path

    return write


def _renamed(base: Base, suffix: str, stem: str = "case") -> Callable[[Path], Path]:
    def write(folder: Path) -> Path:
        path = folder / f"{stem}{suffix}"
        path.write_bytes(base.data)
        return path

    return write


def _directory(base: Base) -> Callable[[Path], Path]:
    def write(folder: Path) -> Path:
        path = folder / f"case{base.suffix}"
        path.mkdir()
        return path

    return write


def read_counts(path: Path) -> tuple[int, int]:
    """Points kept and points dropped (non-finite or far-off), over every scan of the file (run in the isolated
    child)."""
    from pipeline.io import read_scans

    scan_set = read_scans([path])
    return sum(s.n_points for s in scan_set.scans), sum(s.dropped_nonfinite + s.dropped_far for s in scan_set.scans)


def run_case(case: ScanCase, folder: Path) -> Verdict:
    """Write the case's file, read it in a forked child and judge how that ended."""
    path = case.make(folder)
    size_mb = (path.stat().st_size if path.is_file() else 0) / 2**20
    return mutate.judged(lambda: read_counts(path), size_mb, lambda ended: _judge(case, path, ended))


def _judge(case: ScanCase, path: Path, ended: mutate.Ended) -> tuple[str, str]:
    if ended.kind == "raised":
        return _judge_error(case, path, ended)
    kept, dropped = ended.value
    if kept + dropped != POINTS or (case.must_read and dropped != case.dropped):
        return "wrong", f"read {kept:,} points (+{dropped:,} dropped) of {POINTS:,}"
    return "read", f"{kept:,} points, {dropped:,} dropped"


def _judge_error(case: ScanCase, path: Path, ended: mutate.Ended) -> tuple[str, str]:
    if ended.value not in _CLEAN_ERRORS:
        return "wrong", f"{ended.value}: {ended.message}"
    if "\n" in ended.message or not ended.message.startswith(f"{path.name}: "):
        return "wrong", f"message not one line naming the file: {ended.message!r}"
    if case.must_read:
        return "wrong", f"refused a valid file: {ended.message}"
    return "refused", ended.message


_CLEAN_ERRORS = {"ScanError", "NativeCrash", "AsisError"}


def run_all(only: set[str] | None = None) -> Iterator[tuple[ScanCase, Verdict]]:
    """Every case (or those of `only`), each in its own scratch folder, sharing one warm forkserver.

    Meant for a fresh process (`python -m tests.fuzz.scans`): forking a clean, single-threaded parent, with
    the readers' imports preloaded in a forkserver of its own, whatever the calling test session has started.
    """
    from pipeline import contained

    contained.preload("pipeline.io", "open3d")
    contained.run_contained(len, "", path=Path("warm-up"), reader="none")
    yield from mutate.run_cases(cases, run_case, only)


if __name__ == "__main__":
    import sys

    mutate.print_verdicts(run_all(set(sys.argv[1:]) or None))
