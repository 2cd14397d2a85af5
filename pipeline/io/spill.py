"""Points a contained reader hands back through a scratch file instead of the pipe.

The native readers (Open3D, lazrs, libE57) run in a child process (`pipeline.contained`). Pickling a 20 M-point
scan through the pipe would cost seconds and a whole copy in each process; instead the child appends records
to a file chunk by chunk and the parent reads them back a chunk at a time, so memory stays at one chunk on each
side (plus the page cache) and the builder allocates only for points that really exist.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType

import numpy as np

from pipeline.errors import ScratchError, os_cause
from pipeline.io.cloud import CHUNK_POINTS, Chunk

_COLOURS = ("red", "green", "blue")


@dataclass(frozen=True)
class Spilled:
    """Records a child wrote: x, y, z (the reader's float type) and, with colour, uint8 red, green, blue."""

    file: Path
    dtype: np.dtype
    count: int

    @property
    def has_colour(self) -> bool:
        return "red" in (self.dtype.names or ())


class Spill:
    """Appends chunks of columns to `file` as records; `close()` says what was written."""

    def __init__(self, file: Path) -> None:
        self._file = file
        try:
            self._stream = open(file, "wb")  # noqa: SIM115 - closed by close() or __exit__
        except OSError as error:
            raise ScratchError(file.parent, f"cannot create {file.name}: {os_cause(error)}") from None
        self._dtype: np.dtype | None = None
        self._count = 0

    def append(self, chunk: Chunk) -> None:
        if self._dtype is None:
            coordinate = np.result_type(chunk.x.dtype, np.float32)
            fields = [(name, coordinate) for name in ("x", "y", "z")]
            self._dtype = np.dtype(fields + ([(c, np.uint8) for c in _COLOURS] if chunk.colour else []))
        records = np.empty(len(chunk.x), self._dtype)
        records["x"], records["y"], records["z"] = chunk.x, chunk.y, chunk.z
        if chunk.colour is not None:
            for name, column in zip(_COLOURS, chunk.colour, strict=True):
                records[name] = column
        try:
            records.tofile(self._stream)
        except OSError as error:  # a full temporary disk is not the scan's fault: say where it happened
            raise ScratchError(self._file.parent, f"no room for the points ({os_cause(error)})") from None
        self._count += len(records)

    @property
    def count(self) -> int:
        return self._count

    def close(self) -> Spilled:
        self._stream.close()
        dtype = self._dtype if self._dtype is not None else np.dtype([(c, np.float64) for c in "xyz"])
        return Spilled(self._file, dtype, self._count)

    def __enter__(self) -> Spill:
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None,
                 trace: TracebackType | None) -> None:
        self._stream.close()


def spilled_chunks(spilled: Spilled) -> Iterator[Chunk]:
    """The records back, `CHUNK_POINTS` at a time; the file is removed once read."""
    try:
        with open(spilled.file, "rb") as stream:
            for start in range(0, spilled.count, CHUNK_POINTS):
                records = np.fromfile(stream, spilled.dtype, count=min(CHUNK_POINTS, spilled.count - start))
                colour = tuple(records[c] for c in _COLOURS) if spilled.has_colour else None
                yield Chunk(records["x"], records["y"], records["z"], colour)
    finally:
        spilled.file.unlink(missing_ok=True)
