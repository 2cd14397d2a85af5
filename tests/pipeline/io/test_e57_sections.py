"""The E57 record bound from packet sizes must stay a lower bound for every bit-packed width libE57 writes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pye57
import pytest

from pipeline.io.e57_sections import stored_records

WIDTHS = (1, 7, 8, 9, 16, 17, 20, 24, 31, 32, 33, 48, 63, 64)
COUNTS = (*range(1, 41), 1021, 4099, 100_005)


def _write(path: Path, width: int, n: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """Float coordinates plus a `rowIndex` integer field spanning exactly `width` bits (held as int64)."""
    monkeypatch.setitem(pye57.e57.SUPPORTED_POINT_FIELDS, "rowIndex", "q")
    rows = np.full(n, -(1 << (width - 1)), np.int64)  # minimum and maximum set the field's width
    rows[-1] = (1 << (width - 1)) - 1
    xyz = np.arange(3 * n, dtype=np.float32).reshape(n, 3)
    data = {"cartesianX": xyz[:, 0], "cartesianY": xyz[:, 1], "cartesianZ": xyz[:, 2],
            "rowIndex": rows, "columnIndex": np.zeros(n, np.int64)}
    with pye57.E57(str(path), mode="w") as e57:
        e57.write_scan_raw(data)


@pytest.mark.parametrize("width", WIDTHS)
def test_bound_never_exceeds_the_records_written(tmp_path: Path, width: int,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    over = {}
    for n in COUNTS:
        path = tmp_path / f"w{width}-n{n}.e57"
        _write(path, width, n, monkeypatch)
        with pye57.E57(str(path)) as e57:
            assert int(e57.get_header(0).point_count) == n
        bound = stored_records(path, 0)
        if bound is None or bound > n:
            over[n] = bound
    assert not over, f"{width}-bit field: bound above the records written for {over}"


def test_twenty_bit_integer_file_reads_every_point(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The reviewer's repro: a 20-bit field and 13 points was refused as 'stores at least 14'."""
    from pipeline.io import read_scans

    path = tmp_path / "row13.e57"
    _write(path, 20, 13, monkeypatch)
    assert sum(scan.n_points for scan in read_scans([path]).scans) == 13
