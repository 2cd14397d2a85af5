"""Text point formats: XYZ, XYZRGB, TXT, CSV and PTS, parsed in chunks by pandas' C reader.

Columns: `x y z`, `x y z intensity`, `x y z r g b` or `x y z intensity r g b` (PTS, Leica's export); PTS files
start with a line holding the point count. Colours 0–255 or 0–1, decided once from the first chunk.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.errors import ScanError
from pipeline.io.cloud import CHUNK_POINTS, Chunk, ReadContext, ScanSource, colour_to_uint8, count_lines

_COLOUR_COLUMNS = {3: None, 4: None, 6: slice(3, 6), 7: slice(4, 7)}
NAN_WORDS = ["nan", "NaN", "NAN", "-nan", "-NaN"]
"""Only these are NaN: pandas' default also takes an empty field as NaN, which would hide a short line."""


def open_text(path: Path, context: ReadContext) -> list[ScanSource]:
    first, second = _first_lines(path)
    declared: int | None = None
    skip = 0
    if len(first.split()) == 1 and first.strip().isascii() and first.strip().isdigit():
        declared, skip, first = int(first), 1, second
    separator = "," if "," in first else r"\s+"
    columns = len([c for c in (first.split(",") if separator == "," else first.split()) if c])
    if columns not in _COLOUR_COLUMNS:
        raise ScanError(path, f"expected 3, 4, 6 or 7 columns (x y z [intensity] [r g b]), found {columns}")
    exact = declared is not None
    if declared is None:
        declared = count_lines(path)
    elif declared > (rows := count_lines(path) - 1):
        # before allocating for the count line's points: a cut file, or a count of 10^12
        raise ScanError(path, f"file ends after {rows:,} of {declared:,} points")
    return [
        ScanSource(
            name=path.name,
            path=path,
            expected_points=declared,
            has_colour=_COLOUR_COLUMNS[columns] is not None,
            chunks=_chunks(path, skip, separator, columns),
            exact_count=exact,
        )
    ]


def _first_lines(path: Path) -> tuple[str, str]:
    try:
        with open(path, encoding="utf-8", errors="strict") as stream:
            return stream.readline(), stream.readline()
    except UnicodeDecodeError:
        raise ScanError(path, "not a text point file (binary content)") from None


def _chunks(path: Path, skip: int, separator: str, columns: int) -> Iterator[Chunk]:
    colour = _COLOUR_COLUMNS[columns]
    full_scale: float | None = None
    rows_read = 0
    try:
        reader = pd.read_csv(
            path, sep=separator, header=None, skiprows=skip, chunksize=CHUNK_POINTS, dtype=np.float64,
            engine="c", skip_blank_lines=True, na_values=NAN_WORDS, keep_default_na=False,
        )
        for frame in reader:
            values = frame.to_numpy()
            if values.shape[1] != columns:
                raise ScanError(path, f"line {skip + rows_read + 1}: expected {columns} columns")
            channels = None
            if colour is not None:
                if full_scale is None:
                    full_scale = 1.0 if np.nanmax(values[:, colour], initial=0.0) <= 1.0 else 255.0
                channels = tuple(colour_to_uint8(values[:, k], full_scale) for k in range(colour.start, colour.stop))
            rows_read += len(values)
            yield Chunk(values[:, 0], values[:, 1], values[:, 2], channels)
    except (ValueError, pd.errors.ParserError) as error:
        raise ScanError(path, f"after {rows_read:,} points: {str(error).splitlines()[0]}") from None
